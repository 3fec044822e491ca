"""The numpy reference simulator: Featherstone's articulated-body algorithm over a batch of chains.

This module owns the reference dynamics that every other backend is tested against and
falls back to: ``forward_dynamics`` (ABA, O(L) per chain, vectorised over chains with loops
over links only, float64) and ``simulate_reference`` (the HC16 time stepping: semi-implicit
Euler with implicit joint damping; the ``_chain_model.Simulate`` signature). Spatial vectors
are (angular, linear) in each link's own frame at its joint (Featherstone's body coordinates);
the root frame is a prescribed moving base (the head), and gravity enters as the base
acceleration (a_0 = a_base - g).

Implicit damping, exactly as MuJoCo's Euler integrator: ``(M + dt C) vdot = f(q, v) - C v``
where f holds gravity, springs, external and velocity-product forces, i.e. the damping force
is evaluated at the new velocity ``v + dt vdot``. For ball joints C = c I per joint, so the
``dt c I`` term is added to each joint's 3x3 ``D_i = S^T I^A_i S`` inside the ABA.

Head collision (a model with colliders): each link's distal point gets the penalty force of
``_chain_model.contact_link_forces`` in pass 1, like the external forces but applied at
r = (0, -l, 0); the points are placed in head space by the joint rotations alone (the root
frame is the head's), so the colliders ride with the head. Without colliders none of it runs.
"""

from __future__ import annotations

import numpy as np

from ._chain_model import (
    ChainBatch,
    ChainDrive,
    SimResult,
    State,
    assemble_result,
    check_run,
    contact_link_forces,
    cross,
    drive_scalars,
    head_base_state,
    qconj,
    qexp,
    qlog,
    qmat,
    qmul,
    qnormalize,
)


def _mv(M, v):
    return np.einsum("bij,bj->bi", M, v)


def _mtv(M, v):
    return np.einsum("bji,bj->bi", M, v)


def _skew(v):
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2)


def forward_dynamics(
    model: ChainBatch,
    q: np.ndarray,
    omega: np.ndarray,
    *,
    drive: ChainDrive | None = None,
    t: float = 0.0,
    implicit_dt: float = 0.0,
    external_forces: np.ndarray | None = None,
    bias_omega: np.ndarray | None = None,
) -> np.ndarray:
    """Joint accelerations by the articulated-body algorithm.

    q: (B, L, 4) float64 unit quaternions; omega: (B, L, 3) float64 rad/s (child frame).
    drive: forcing program evaluated at time t (s); None: a still head, no forces.
    implicit_dt: s; solves ``(M + implicit_dt * C) omega_dot = tau - bias`` (0: the plain ABA).
    external_forces: (B, L, 3) float64 or None, extra world forces on each link's COM, N.
    Joint torques are ``-k rotvec(rest^-1 q) - c omega``, in the child frame.
    bias_omega: (B, L, 3) float64 or None; the joint velocities at which the velocity-product
    (Coriolis, centripetal, gyroscopic) terms and the drag are evaluated (None: omega). The
    joint damping always acts on omega.
    Returns omega_dot: (B, L, 3) float64, rad/s^2, child frame.
    """
    B, L = model.n_chains, model.n_links
    if drive is None:
        drive = ChainDrive.none(B, L)
    base = head_base_state(model, drive, t)
    Rq = qmat(q)
    E = np.swapaxes(Rq, -1, -2)  # parent -> child coordinates
    ll, m, Ic = model.link_lengths, model.masses, model.inertias
    tau = -model.stiffness[..., None] * qlog(qmul(qconj(model.rest_rotations), q)) - model.damping[..., None] * omega

    eg = drive_scalars(drive, t)
    f_push = eg[:, None] * drive.force  # (B, 3), times link weight
    wind = eg[:, None] * drive.wind_velocity
    eye = np.eye(3)

    vb = omega if bias_omega is None else bias_omega
    contact = model.has_contact
    if contact:  # head-space kinematics of the distal points
        Rh = np.broadcast_to(eye, (B, 3, 3))
        xh = model.root_positions
        moving = bool(np.any(drive.head_rotation) or np.any(drive.head_translation))
        w0, u0 = base["w"], base["u"]
    # pass 1: velocities, bias terms, rigid inertias (root to tip)
    cw = np.empty((B, L, 3))
    cu = np.empty((B, L, 3))
    pw = np.empty((B, L, 3))
    pu = np.empty((B, L, 3))
    IA_A = np.empty((B, L, 3, 3))
    IA_B = np.empty((B, L, 3, 3))
    IA_C = np.empty((B, L, 3, 3))
    w, u, Rw = base["w"], base["u"], base["R"]
    for i in range(L):
        if i > 0:
            r = np.zeros((B, 3))
            r[:, 1] = -ll[:, i - 1]
            u = u - cross(r, w)
        w = _mv(E[:, i], w) + vb[:, i]
        u = _mv(E[:, i], u)
        Rw = Rw @ Rq[:, i]
        cw[:, i] = cross(w, vb[:, i])
        cu[:, i] = cross(u, vb[:, i])
        c = np.zeros((B, 3))
        c[:, 1] = -0.5 * ll[:, i]
        cx = _skew(c)
        A = Ic[:, i, :, None] * eye - m[:, i, None, None] * (cx @ cx)
        Bm = m[:, i, None, None] * cx
        hw = _mv(A, w) + m[:, i, None] * cross(c, u)
        hu = m[:, i, None] * (u - cross(c, w))
        # external force on the COM, world -> link coordinates
        v_com = _mv(Rw, u + cross(w, c))
        F = drive.link_weights[:, i, None] * f_push + drive.drag[:, None] * (wind - v_com)
        if external_forces is not None:
            F = F + external_forces[:, i]
        f = _mtv(Rw, F)
        pw[:, i] = cross(w, hw) + cross(u, hu) - cross(c, f)
        pu[:, i] = cross(w, hu) - f
        if contact:
            Rh = Rh @ Rq[:, i]
            xh = xh - Rh[:, :, 1] * ll[:, i, None]  # point i+1
            rd = np.zeros((B, 3))
            rd[:, 1] = -ll[:, i]
            v_link = u + cross(w, rd)
            v_head = u0 + cross(w0, xh - model.root_positions) if moving else None
            fc = contact_link_forces(model, i, xh, Rh, v_link, v_head)
            pw[:, i] -= cross(rd, fc)
            pu[:, i] -= fc
        IA_A[:, i], IA_B[:, i], IA_C[:, i] = A, Bm, m[:, i, None, None] * eye

    # pass 2: articulated inertias (tip to root)
    Dinv = np.empty((B, L, 3, 3))
    uu = np.empty((B, L, 3))
    damp = implicit_dt * model.damping
    for i in range(L - 1, -1, -1):
        A, Bm, C = IA_A[:, i], IA_B[:, i], IA_C[:, i]
        Di = np.linalg.inv(A + damp[:, i, None, None] * eye)
        Dinv[:, i] = Di
        uu[:, i] = tau[:, i] - pw[:, i]
        if i == 0:
            break
        DA, DB = Di @ A, Di @ Bm
        Aa = A - A @ DA
        Ba = Bm - A @ DB
        Ca = C - np.swapaxes(Bm, -1, -2) @ DB
        Du = _mv(Di, uu[:, i])
        # pa = pA + Ia c + U Dinv u, with U = [A; B^T]
        paw = pw[:, i] + _mv(Aa, cw[:, i]) + _mv(Ba, cu[:, i]) + _mv(A, Du)
        pau = pu[:, i] + _mtv(Ba, cw[:, i]) + _mv(Ca, cu[:, i]) + _mtv(Bm, Du)
        # to the parent: rotate by E^T, then shift by r = (0, -l_parent, 0)
        Ei = E[:, i]
        Et = np.swapaxes(Ei, -1, -2)
        A2, B2, C2 = Et @ Aa @ Ei, Et @ Ba @ Ei, Et @ Ca @ Ei
        r = np.zeros((B, 3))
        r[:, 1] = -ll[:, i - 1]
        rx = _skew(r)
        IA_A[:, i - 1] += A2 - B2 @ rx + rx @ np.swapaxes(B2, -1, -2) - rx @ C2 @ rx
        IA_B[:, i - 1] += B2 + rx @ C2
        IA_C[:, i - 1] += C2
        fu = _mtv(Ei, pau)
        pu[:, i - 1] += fu
        pw[:, i - 1] += _mtv(Ei, paw) + cross(r, fu)

    # pass 3: accelerations (root to tip)
    out = np.empty((B, L, 3))
    aw, au = base["aw"], base["au"]
    for i in range(L):
        if i > 0:
            r = np.zeros((B, 3))
            r[:, 1] = -ll[:, i - 1]
            au = au - cross(r, aw)
        aw = _mv(E[:, i], aw) + cw[:, i]
        au = _mv(E[:, i], au) + cu[:, i]
        qdd = _mv(Dinv[:, i], uu[:, i] - _mv(IA_A[:, i], aw) - _mv(IA_B[:, i], au))
        out[:, i] = qdd
        aw = aw + qdd
    return out


SCHEMES = ("euler", "midpoint")


def step(
    model: ChainBatch,
    drive: ChainDrive,
    q: np.ndarray,
    omega: np.ndarray,
    t: float,
    dt: float,
    scheme: str = "euler",
):
    """One semi-implicit Euler step with implicit damping. -> (q, omega) at t + dt.

    scheme "euler": MuJoCo's Euler integrator (HC16): every force, the velocity-product
    (Coriolis, centripetal, gyroscopic) terms included, at (q, omega); only the damping is
    implicit. Those velocity-product terms do no work in the exact dynamics, but evaluated
    explicitly they add or remove energy every step (O(dt^2) per step, a secular O(dt) drift
    per simulated second: an undamped chain gains or loses tens of percent in 10 s).
    scheme "midpoint": the velocity-product terms at the midpoint velocity
    ``omega + dt/2 omega_dot`` (one predictor ABA, then the ABA again: twice the cost), the
    rest as "euler"; an undamped chain then keeps its energy with no drift (symplectic
    Euler's bounded O(dt w) oscillation remains). Not MuJoCo-compatible.
    """
    wd = forward_dynamics(model, q, omega, drive=drive, t=t, implicit_dt=dt)
    if scheme == "midpoint":
        wd = forward_dynamics(model, q, omega, drive=drive, t=t, implicit_dt=dt, bias_omega=omega + 0.5 * dt * wd)
    elif scheme != "euler":
        raise ValueError(f"scheme: expected one of {SCHEMES}, got {scheme!r}")
    omega = omega + dt * wd
    q = qnormalize(qmul(q, qexp(dt * omega)))
    return q, omega


def simulate_reference(
    model: ChainBatch,
    drive: ChainDrive,
    state: State,
    *,
    dt: float,
    steps_per_frame: int,
    n_frames: int,
    scheme: str = "euler",
    progress=None,
) -> SimResult:
    """Advance the batch n_frames * steps_per_frame steps of dt seconds, in float64 (``Simulate``).

    state: the State at t = 0 (q (B, L, 4) float64, omega (B, L, 3) float64).
    scheme: "euler" (default, MuJoCo's Euler integrator, HC16) or "midpoint" (velocity-product
    terms at the midpoint velocity: no energy drift, twice the cost); see ``step``.
    progress: callable(fraction in (0, 1]) called after each frame; it may raise to cancel.
    Returns a SimResult with F = n_frames frames.
    """
    if scheme not in SCHEMES:
        raise ValueError(f"scheme: expected one of {SCHEMES}, got {scheme!r}")
    check_run(model, drive, dt, steps_per_frame, n_frames)
    start = state.checked(model)
    q, om = start.q, start.omega
    B, L = model.n_chains, model.n_links
    qf = np.empty((B, n_frames, L, 4))
    wf = np.empty((B, n_frames, L, 3))
    times = np.empty(n_frames)
    n = 0
    for f in range(n_frames):
        # A diverging run overflows on its way to infinity; it is said once, in the
        # ValueError below, not as numpy's warnings from inside the step.
        with np.errstate(over="ignore", invalid="ignore"):
            for _ in range(steps_per_frame):
                q, om = step(model, drive, q, om, n * dt, dt, scheme)
                n += 1
        if not np.all(np.isfinite(om)):
            raise ValueError(f"simulation diverged in frame {f}: non-finite joint velocities")
        qf[:, f], wf[:, f], times[f] = q, om, n * dt
        if progress is not None:
            progress((f + 1) / n_frames)
    return assemble_result(model, drive, start.q, qf, wf, times)
