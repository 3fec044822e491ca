"""The chain model shared by every simulation backend: static data, forcing, results, kinematics.

This module owns what the numpy reference (``_aba_reference``) and the OpenCL kernels
(``_aba_opencl``) must agree on and that is not the dynamics itself: the frozen static model
``ChainBatch`` (B chains of L links with ball joints), the per-chain forcing program
``ChainDrive`` (impulse forces, wind with gusts and drag, a prescribed head move that drives
the chain roots as a moving base), the joint ``State`` (q, omega) an integrator advances, the
``Simulate`` signature both integrators implement, the ``SimResult`` container, quaternion helpers,
forward kinematics, the styled equilibrium (spring rest poses that make the animator's pose
a static equilibrium), the up-front stability check, and the per-frame output assembly
(world points, point velocities, head pose, boundary lines), which both backends share so
that they differ only in how they integrate the joint state. Conventions as in
``hairgraph.types.hair``: head space, scalar-last quaternions ``(x, y, z, w)``, each link
along its local -y axis. Joint ``i`` joins link ``i-1`` (or the root frame, fixed to the head
with the head's axes) to link ``i``; ``q[:, i]`` is the rotation of link ``i``'s frame
relative to its parent's frame (child coordinates to parent coordinates) and ``omega[:, i]``
the relative angular velocity expressed in the child frame.

Head collision (``ChainBatch.colliders``) is a penalty contact at each link's distal point,
evaluated in head space (the root frame is fixed to the head, so the colliders move with it):
``contact_link_forces`` is the one definition both backends follow (the kernel re-implements it
term by term), and ``check_stability`` also bounds the contact spring and damper.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Protocol

import numpy as np

from hairgraph.types import Colliders

from ..common.vectors import cross

# ---------------------------------------------------------------------------------------
# quaternion helpers, scalar-last (x, y, z, w), vectorised over leading axes
# ---------------------------------------------------------------------------------------


def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a*b. a, b: (..., 4) float64 -> (..., 4) float64."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bx + bw * ax + ay * bz - az * by,
            aw * by + bw * ay + az * bx - ax * bz,
            aw * bz + bw * az + ax * by - ay * bx,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def qconj(q: np.ndarray) -> np.ndarray:
    """Conjugate (inverse of a unit quaternion). q: (..., 4) -> (..., 4) float64."""
    return q * np.array([-1.0, -1.0, -1.0, 1.0])


def qmat(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion. q: (..., 4) float64 -> (..., 3, 3) float64."""
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def qexp(v: np.ndarray) -> np.ndarray:
    """Unit quaternion of a rotation vector. v: (..., 3) float64, rad -> (..., 4) float64."""
    th = np.linalg.norm(v, axis=-1)
    small = th < 1e-4
    ths = np.where(small, 1.0, th)
    # sin(th/2)/th, with its Taylor series near 0 (error < 1e-20 there)
    s = np.where(small, 0.5 - th * th / 48.0, np.sin(0.5 * ths) / ths)
    return np.concatenate([v * s[..., None], np.cos(0.5 * th)[..., None]], axis=-1)


def qlog(q: np.ndarray) -> np.ndarray:
    """Rotation vector (rad) of a unit quaternion, angle in [0, pi]. q: (..., 4) -> (..., 3)."""
    q = np.where(q[..., 3:4] < 0.0, -q, q)  # the short way round
    v, w = q[..., :3], q[..., 3]
    n = np.linalg.norm(v, axis=-1)
    small = n < 1e-4
    ns = np.where(small, 1.0, n)
    ws = np.where(small, w, 1.0)
    f = np.where(small, 2.0 / ws * (1.0 - (n / ws) ** 2 / 3.0), 2.0 * np.arctan2(n, w) / ns)
    return v * f[..., None]


def qnormalize(q: np.ndarray) -> np.ndarray:
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


# ---------------------------------------------------------------------------------------
# data
# ---------------------------------------------------------------------------------------


# Contact defaults (per unit link mass), tuned at dt = 1/1200 s on HC16 chains and the
# build_strands locks: a lock resting on a solid sinks g / kc = 0.25 mm under its own weight,
# and cc damps the normal mode of a link's distal point (effective mass down to m / 4) well
# past critical, so a falling lock lands without bouncing; see check_stability's bound.
CONTACT_STIFFNESS = 4e4  # 1/s^2
CONTACT_DAMPING = 150.0  # 1/s


def _check_colliders(c, owner: str) -> None:
    """Refuse a Colliders the contact code cannot evaluate (ValueError naming the field)."""
    if not isinstance(c, Colliders):
        raise ValueError(f"{owner}.colliders: expected a Colliders or None, got {type(c).__name__}")
    sdf = np.asarray(c.sdf)
    if c.has_sdf:
        if sdf.ndim != 3 or min(sdf.shape) < 2:
            raise ValueError(f"{owner}.colliders.sdf: expected a grid of at least 2 nodes per axis, got {sdf.shape}")
        if not np.all(np.isfinite(sdf)):
            raise ValueError(f"{owner}.colliders.sdf: non-finite values")
        o = np.asarray(c.sdf_origin, dtype=np.float64)
        if o.shape != (3,) or not np.all(np.isfinite(o)):
            raise ValueError(f"{owner}.colliders.sdf_origin: expected 3 finite numbers")
        if not (np.isfinite(c.sdf_cell) and c.sdf_cell > 0):
            raise ValueError(f"{owner}.colliders.sdf_cell: expected a positive cell size, got {c.sdf_cell!r}")
    caps = np.asarray(c.capsules, dtype=np.float64)
    if caps.ndim != 2 or caps.shape[1] != 7 or not np.all(np.isfinite(caps)):
        raise ValueError(f"{owner}.colliders.capsules: expected a finite (C, 7) array, got shape {caps.shape}")
    if np.any(caps[:, 6] <= 0):
        raise ValueError(f"{owner}.colliders.capsules: radii must be > 0")


def _arr(name: str, a, shape: tuple, owner: str) -> np.ndarray:
    """float64 C-contiguous copy of a, checked for shape (None: any) and finiteness."""
    try:
        out = np.ascontiguousarray(np.asarray(a, dtype=np.float64))
    except (TypeError, ValueError):
        raise ValueError(f"{owner}.{name}: expected a float array of shape {shape}") from None
    if out.ndim != len(shape) or any(s is not None and s != o for s, o in zip(shape, out.shape)):
        raise ValueError(f"{owner}.{name}: expected shape {shape}, got {out.shape}")
    if not np.all(np.isfinite(out)):
        bad = np.argwhere(~np.isfinite(out))[0]
        raise ValueError(f"{owner}.{name}: non-finite value at index {tuple(int(i) for i in bad)}")
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class ChainBatch:
    """The static model: B chains of L rigid links joined by ball joints.

    link_lengths: (B, L) float64, m, > 0
    masses: (B, L) float64, kg, > 0
    inertias: (B, L, 3) float64, kg m^2, principal moments (Ixx, Iyy, Izz) about each link's
        centre of mass (0, -l/2, 0) in its link frame; Iyy is the (small) twist moment
    stiffness: (B, L) float64, N m / rad, >= 0, joint spring k
    damping: (B, L) float64, N m s / rad, >= 0, joint damping c, integrated implicitly
    rest_rotations: (B, L, 4) float64, spring rest pose of each joint's relative rotation
        (x, y, z, w); the joint torque in the child frame is
        ``-k * rotvec(rest^-1 * q_rel) - c * omega_rel``
    root_positions: (B, 3) float64, joint 0 in head space; the root frame has the head's axes
        and is fixed to the head
    gravity: (3,) float64, m/s^2, head space
    boundary_offsets: (B, L+1, 2, 3) float64 or None, left/right boundary point offsets from
        centerline point j in the frame of link min(j, L-1)
    boundary_stiffness: float, 1/s^2 per unit mass; 0 ties the boundary points rigidly to
        their targets
    boundary_damping: float, 1/s per unit mass, on the velocity relative to the target
    colliders: Colliders or None, the solids (head grid, capsules) the links' distal points
        stay outside, head space; None (or a Colliders with no part): no contact at all, the
        exact code path and bits of a batch without collision
    clearance: (B, L+1) float64 or None, m, how far outside the colliders each point must stay
        (point j = 0 is the root and never collides); None with colliders: zeros
    contact_stiffness: float, 1/s^2 per unit link mass (kc), > 0
    contact_damping: float, 1/s per unit link mass (cc), >= 0, on the normal velocity
        relative to the head; the force on point i+1 is
        ``m_i max(0, kc (clearance - d) - cc v_n) n`` per collider part it is inside
    """

    link_lengths: np.ndarray
    masses: np.ndarray
    inertias: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    rest_rotations: np.ndarray
    root_positions: np.ndarray
    gravity: np.ndarray
    boundary_offsets: np.ndarray | None = None
    boundary_stiffness: float = 0.0
    boundary_damping: float = 0.0
    colliders: Colliders | None = None
    clearance: np.ndarray | None = None
    contact_stiffness: float = CONTACT_STIFFNESS
    contact_damping: float = CONTACT_DAMPING

    def __post_init__(self):
        own = "ChainBatch"
        ll = _arr("link_lengths", self.link_lengths, (None, None), own)
        B, L = ll.shape
        if B < 1 or L < 1:
            raise ValueError(f"{own}.link_lengths: need at least one chain and one link, got {ll.shape}")
        vals = {
            "link_lengths": ll,
            "masses": _arr("masses", self.masses, (B, L), own),
            "inertias": _arr("inertias", self.inertias, (B, L, 3), own),
            "stiffness": _arr("stiffness", self.stiffness, (B, L), own),
            "damping": _arr("damping", self.damping, (B, L), own),
            "rest_rotations": _arr("rest_rotations", self.rest_rotations, (B, L, 4), own),
            "root_positions": _arr("root_positions", self.root_positions, (B, 3), own),
            "gravity": _arr("gravity", self.gravity, (3,), own),
        }
        for name in ("link_lengths", "masses", "inertias"):
            if np.any(vals[name] <= 0.0):
                raise ValueError(f"{own}.{name}: must be > 0 everywhere")
        for name in ("stiffness", "damping"):
            if np.any(vals[name] < 0.0):
                raise ValueError(f"{own}.{name}: must be >= 0 everywhere")
        qn = np.linalg.norm(vals["rest_rotations"], axis=-1)
        if np.any(np.abs(qn - 1.0) > 1e-6):
            raise ValueError(f"{own}.rest_rotations: quaternions must be unit length")
        vals["rest_rotations"] = _arr("rest_rotations", vals["rest_rotations"] / qn[..., None], (B, L, 4), own)
        if self.boundary_offsets is not None:
            vals["boundary_offsets"] = _arr("boundary_offsets", self.boundary_offsets, (B, L + 1, 2, 3), own)
        for name in ("boundary_stiffness", "boundary_damping"):
            v = getattr(self, name)
            if not (np.isscalar(v) and np.isfinite(v) and v >= 0.0):
                raise ValueError(f"{own}.{name}: expected a finite float >= 0, got {v!r}")
            vals[name] = float(v)
        for name in ("contact_stiffness", "contact_damping"):
            v = getattr(self, name)
            if not (np.isscalar(v) and np.isfinite(v) and v >= 0.0):
                raise ValueError(f"{own}.{name}: expected a finite float >= 0, got {v!r}")
            vals[name] = float(v)
        if self.colliders is not None:
            _check_colliders(self.colliders, own)
            if vals["contact_stiffness"] <= 0.0:
                raise ValueError(f"{own}.contact_stiffness: must be > 0 with colliders")
            clear = np.zeros((B, L + 1)) if self.clearance is None else self.clearance
            vals["clearance"] = _arr("clearance", clear, (B, L + 1), own)
        elif self.clearance is not None:
            vals["clearance"] = _arr("clearance", self.clearance, (B, L + 1), own)
        for k, v in vals.items():
            object.__setattr__(self, k, v)

    @property
    def has_contact(self) -> bool:
        """Whether any collider part acts (a grid or at least one capsule)."""
        c = self.colliders
        return c is not None and (c.has_sdf or c.n_capsules > 0)

    @property
    def n_chains(self) -> int:
        return int(self.link_lengths.shape[0])

    @property
    def n_links(self) -> int:
        return int(self.link_lengths.shape[1])

    def subset(self, idx) -> ChainBatch:
        """The chains idx (an index array or slice) as a new batch."""
        kw = {}
        for f in fields(self):
            v = getattr(self, f.name)
            kw[f.name] = v[idx] if isinstance(v, np.ndarray) and f.name != "gravity" else v
        return ChainBatch(**kw)


_DRIVE_FIELDS_B3 = ("force", "wind_velocity", "head_rotation", "head_translation", "head_pivot")
_DRIVE_FIELDS_B = (
    "drag",
    "start",
    "duration",
    "gust_amplitude",
    "gust_frequency",
    "gust_phase",
    "head_start",
    "head_duration",
)


@dataclass(frozen=True)
class ChainDrive:
    """Per-chain forcing program, every array float64 with B rows.

    force: (B, 3) N, force on each link's centre of mass at link weight 1
    link_weights: (B, L) dimensionless profile along the chain (root, middle, tip, ...)
    wind_velocity: (B, 3) m/s
    drag: (B,) kg/s per link, linear drag toward the (enveloped, gusting) wind velocity
    start, duration: (B,) s, impulse envelope env(t) = sin^2(pi (t - start) / duration) inside
        [start, start + duration], else 0 (duration <= 0: no impulse)
    gust_amplitude, gust_frequency (Hz), gust_phase (rad): (B,), gust(t) = 1 + a sin(2 pi f t + phase)
    head_rotation: (B, 3) rad rotation vector; head_translation: (B, 3) m; head_pivot: (B, 3) m
    head_start, head_duration: (B,) s; s(t) is the smootherstep 6u^5 - 15u^4 + 10u^3 over
        [head_start, head_start + head_duration] and the head pose is x -> R(s) (x - pivot) +
        pivot + s * translation with R(s) = exp(s * head_rotation)

    External force on link i's COM (head/world space, N):
    ``F_i = link_weights[i] env gust force + drag (env gust wind_velocity - v_com_i)``.
    """

    force: np.ndarray
    link_weights: np.ndarray
    wind_velocity: np.ndarray
    drag: np.ndarray
    start: np.ndarray
    duration: np.ndarray
    gust_amplitude: np.ndarray
    gust_frequency: np.ndarray
    gust_phase: np.ndarray
    head_rotation: np.ndarray
    head_translation: np.ndarray
    head_pivot: np.ndarray
    head_start: np.ndarray
    head_duration: np.ndarray

    def __post_init__(self):
        own = "ChainDrive"
        lw = _arr("link_weights", self.link_weights, (None, None), own)
        B = lw.shape[0]
        vals = {"link_weights": lw}
        for n in _DRIVE_FIELDS_B3:
            vals[n] = _arr(n, getattr(self, n), (B, 3), own)
        for n in _DRIVE_FIELDS_B:
            vals[n] = _arr(n, getattr(self, n), (B,), own)
        if np.any(vals["drag"] < 0):
            raise ValueError(f"{own}.drag: must be >= 0")
        moving = np.any(vals["head_rotation"] != 0, axis=1) | np.any(vals["head_translation"] != 0, axis=1)
        if np.any(moving & (vals["head_duration"] <= 0)):
            b = int(np.argmax(moving & (vals["head_duration"] <= 0)))
            raise ValueError(f"{own}.head_duration: chain {b} has a head move but duration <= 0")
        for k, v in vals.items():
            object.__setattr__(self, k, v)

    @classmethod
    def none(cls, B: int, L: int) -> ChainDrive:
        """No forcing and a still head, for B chains of L links."""
        z3, z = np.zeros((B, 3)), np.zeros(B)
        return cls(
            force=z3,
            link_weights=np.ones((B, L)),
            wind_velocity=z3,
            drag=z,
            start=z,
            duration=z,
            gust_amplitude=z,
            gust_frequency=z,
            gust_phase=z,
            head_rotation=z3,
            head_translation=z3,
            head_pivot=z3,
            head_start=z,
            head_duration=np.ones(B),
        )

    @property
    def n_chains(self) -> int:
        return int(self.link_weights.shape[0])

    def subset(self, idx) -> ChainDrive:
        return ChainDrive(**{f.name: getattr(self, f.name)[idx] for f in fields(self)})


@dataclass(frozen=True)
class SimResult:
    """Per-frame output of a batch simulation (F frames, recorded at each frame's end).

    points: (B, F, L+1, 3) float64, world (head-space-at-rest) positions of joints and tip, m
    velocities: (B, F, L+1, 3) float64, world velocities of those points, m/s
    boundary: (B, F, L+1, 2, 3) float64 or None, world boundary points, m
    head_pose: (B, F, 4, 4) float64, the head transform at each frame end
    q: (B, F, L, 4) float64, joint rotations at each frame end (to continue a run)
    omega: (B, F, L, 3) float64, joint angular velocities (child frame) at each frame end
    times: (F,) float64, s, the frame end times
    """

    points: np.ndarray
    velocities: np.ndarray
    boundary: np.ndarray | None
    head_pose: np.ndarray
    q: np.ndarray | None = None
    omega: np.ndarray | None = None
    times: np.ndarray | None = None

    def state(self, frame: int = -1) -> State:
        """The joint state at the end of ``frame`` (default the last), to continue the run from."""
        return State(self.q[:, frame], self.omega[:, frame])


@dataclass(frozen=True)
class State:
    """The joint state of a batch at one instant: what an integrator advances (Warp's ``State``).

    q: (B, L, 4) float64, unit quaternions (x, y, z, w), joint i's rotation of link i's frame
        relative to its parent's (child coordinates to parent coordinates)
    omega: (B, L, 3) float64, rad/s, joint i's relative angular velocity in the child frame

    The model (``ChainBatch``) and the forcing (``ChainDrive``) stay apart, as Warp's ``Model``
    and control do: one model can be run from many states. Built as given; ``checked`` is the
    validated, normalised copy every ``simulate`` starts from.
    """

    q: np.ndarray
    omega: np.ndarray

    @classmethod
    def at_rest(cls, q: np.ndarray) -> State:
        """q (B, L, 4) float64 with every joint still (omega zero)."""
        q = np.asarray(q, dtype=np.float64)
        return cls(q, np.zeros(q.shape[:-1] + (3,)))

    def subset(self, idx) -> State:
        """The chains idx (an index array or slice), as ``ChainBatch.subset``."""
        return State(self.q[idx], self.omega[idx])

    def checked(self, model: ChainBatch) -> State:
        """This state validated against model: float64, C-contiguous, q normalised.

        Raises ValueError naming the field (q0 or omega0: the start of a run) and what is wrong.
        """
        q = np.ascontiguousarray(_check_q(model, self.q, "q0"))
        om = np.asarray(self.omega, dtype=np.float64)
        if om.shape != (model.n_chains, model.n_links, 3):
            raise ValueError(f"omega0: expected shape {(model.n_chains, model.n_links, 3)}, got {om.shape}")
        if not np.all(np.isfinite(om)):
            raise ValueError("omega0: non-finite values")
        return State(q, np.ascontiguousarray(om))


class Simulate(Protocol):
    """The one signature every integrator implements (``_aba_reference.simulate_reference``,
    ``_aba_opencl.simulate_opencl``; ``_simulate.simulate`` picks one by name).

    Advances ``state`` (at t = 0) by n_frames * steps_per_frame steps of dt seconds under
    ``drive``; scheme "euler" (MuJoCo's semi-implicit Euler) or "midpoint"; progress(fraction)
    is called after each frame and may raise to cancel; backend options (precision, device,
    lanes) are keywords of their own. Returns the SimResult of F = n_frames frames, float64.
    """

    def __call__(
        self,
        model: ChainBatch,
        drive: ChainDrive,
        state: State,
        *,
        dt: float,
        steps_per_frame: int,
        n_frames: int,
        scheme: str = "euler",
        progress: Callable[[float], None] | None = None,
    ) -> SimResult: ...


# ---------------------------------------------------------------------------------------
# forcing programs
# ---------------------------------------------------------------------------------------


def smootherstep(drive: ChainDrive, t: float):
    """Head-move progress s, s', s'' at time t. -> three (B,) float64 (1, 1/s, 1/s^2)."""
    dur = np.where(drive.head_duration > 0, drive.head_duration, 1.0)
    u = (t - drive.head_start) / dur
    inside = (u > 0.0) & (u < 1.0)
    uc = np.clip(u, 0.0, 1.0)
    s = uc**3 * (10.0 - 15.0 * uc + 6.0 * uc * uc)
    ds = np.where(inside, 30.0 * uc**2 * (1.0 - uc) ** 2 / dur, 0.0)
    dds = np.where(inside, 60.0 * uc * (1.0 - uc) * (1.0 - 2.0 * uc) / dur**2, 0.0)
    return s, ds, dds


def head_base_state(model: ChainBatch, drive: ChainDrive, t: float) -> dict:
    """The moving base (root frame) at time t, for the ABA.

    Returns R (B,3,3) head rotation (root frame to world), root (B,3) root world position,
    w, u (B,3): root spatial velocity (angular, linear at joint 0) in root coordinates,
    aw, au (B,3): root spatial acceleration in root coordinates with gravity folded in
    (Featherstone's a_0 = a_base - a_gravity trick). Everything float64.
    """
    s, ds, dds = smootherstep(drive, t)
    r = drive.head_rotation
    R = qmat(qexp(s[:, None] * r))
    e = model.root_positions - drive.head_pivot
    root = np.einsum("bij,bj->bi", R, e) + drive.head_pivot + s[:, None] * drive.head_translation
    # rotation about a fixed axis: the angular velocity s' r is the same in head and world axes
    Tl = np.einsum("bji,bj->bi", R, drive.head_translation)  # R^T T
    rxe = cross(r, e)
    w = ds[:, None] * r
    u = ds[:, None] * (rxe + Tl)
    aw = dds[:, None] * r
    # d/dt of the root-coordinate linear velocity; d(R^T)/dt T = -(s' r) x R^T T
    au = dds[:, None] * (rxe + Tl) - (ds * ds)[:, None] * cross(r, Tl)
    gb = np.einsum("bji,j->bi", R, model.gravity)
    return {"R": R, "root": root, "w": w, "u": u, "aw": aw, "au": au - gb}


def drive_scalars(drive: ChainDrive, t: float) -> np.ndarray:
    """env(t) * gust(t) per chain. -> (B,) float64."""
    dur = np.where(drive.duration > 0, drive.duration, 1.0)
    x = (t - drive.start) / dur
    env = np.where((drive.duration > 0) & (x >= 0.0) & (x <= 1.0), np.sin(np.pi * x) ** 2, 0.0)
    gust = 1.0 + drive.gust_amplitude * np.sin(2.0 * np.pi * drive.gust_frequency * t + drive.gust_phase)
    return env * gust


def head_pose_matrix(drive: ChainDrive, t: float) -> np.ndarray:
    """The 4x4 head transform at time t. -> (B, 4, 4) float64."""
    s, _, _ = smootherstep(drive, t)
    R = qmat(qexp(s[:, None] * drive.head_rotation))
    p = drive.head_pivot - np.einsum("bij,bj->bi", R, drive.head_pivot) + s[:, None] * drive.head_translation
    T = np.zeros((R.shape[0], 4, 4))
    T[:, :3, :3] = R
    T[:, :3, 3] = p
    T[:, 3, 3] = 1.0
    return T


# ---------------------------------------------------------------------------------------
# kinematics, style, stability
# ---------------------------------------------------------------------------------------


def _check_q(model: ChainBatch, q, name="q") -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    if q.shape != (model.n_chains, model.n_links, 4):
        raise ValueError(f"{name}: expected shape {(model.n_chains, model.n_links, 4)}, got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{name}: non-finite values")
    n = np.linalg.norm(q, axis=-1)
    if np.any(n < 1e-6):
        raise ValueError(f"{name}: zero quaternion")
    return q / n[..., None]


def link_world_rotations(q: np.ndarray, R_root: np.ndarray | None = None) -> np.ndarray:
    """World rotation matrix of every link. q: (..., L, 4) -> (..., L, 3, 3) float64."""
    Rq = qmat(q)
    out = np.empty_like(Rq)
    R = R_root if R_root is not None else np.broadcast_to(np.eye(3), q.shape[:-2] + (3, 3))
    for i in range(q.shape[-2]):
        R = R @ Rq[..., i, :, :]
        out[..., i, :, :] = R
    return out


def link_points(model: ChainBatch, q: np.ndarray) -> np.ndarray:
    """Forward kinematics at the rest head pose. q: (B, L, 4) -> (B, L+1, 3) float64, m."""
    q = _check_q(model, q)
    Rw = link_world_rotations(q)
    seg = -Rw[..., :, 1] * model.link_lengths[..., None]  # R @ (0, -l, 0)
    pts = np.concatenate([model.root_positions[:, None, :], seg], axis=1)
    return np.cumsum(pts, axis=1)


def styled_state(model: ChainBatch, link_rotations_world: np.ndarray) -> np.ndarray:
    """Relative joint rotations from world link orientations (root frame = head axes).

    link_rotations_world: (B, L, 4) float64 (x, y, z, w) -> q: (B, L, 4) float64
    """
    Rw = _check_q(model, link_rotations_world, "link_rotations_world")
    parent = np.concatenate([np.broadcast_to([0.0, 0.0, 0.0, 1.0], Rw[:, :1].shape), Rw[:, :-1]], axis=1)
    return qnormalize(qmul(qconj(parent), Rw))


def gravity_joint_torques(model: ChainBatch, q: np.ndarray) -> np.ndarray:
    """Static generalized gravity torque at each joint, child frame, at rest head pose.

    q: (B, L, 4) -> (B, L, 3) float64, N m
    """
    q = _check_q(model, q)
    Rw = link_world_rotations(q)
    pts = link_points(model, q)
    com = pts[:, :-1] + 0.5 * (pts[:, 1:] - pts[:, :-1])
    fg = model.masses[..., None] * model.gravity  # (B, L, 3)
    L = model.n_links
    tau = np.empty((model.n_chains, L, 3))
    for i in range(L):
        tw = cross(com[:, i:] - pts[:, i : i + 1], fg[:, i:]).sum(axis=1)
        tau[:, i] = np.einsum("bji,bj->bi", Rw[:, i], tw)
    return tau


def equilibrium_rest_rotations(model: ChainBatch, q_style: np.ndarray) -> np.ndarray:
    """Spring rest poses that make q_style a static equilibrium under gravity.

    q_style: (B, L, 4) float64 -> rest_rotations (B, L, 4) float64, such that
    ``-k rotvec(rest^-1 q_style) + tau_gravity = 0`` at every joint. Raises ValueError naming
    the chain and joint when that needs a spring deflection >= pi (springs too weak).
    """
    q = _check_q(model, q_style, "q_style")
    tau = gravity_joint_torques(model, q)
    k = model.stiffness[..., None]
    need = np.linalg.norm(tau, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        phi = np.where(k > 0, tau / np.where(k > 0, k, 1.0), 0.0)
    defl = np.linalg.norm(phi, axis=-1)
    bad = (defl >= np.pi * (1 - 1e-9)) | ((model.stiffness <= 0) & (need > 1e-300))
    if np.any(bad):
        b, j = (int(x) for x in np.argwhere(bad)[0])
        raise ValueError(
            f"chain {b}, joint {j}: holding the styled pose against gravity needs a spring deflection of "
            f"{defl[b, j]:.3g} rad (>= pi) with stiffness {model.stiffness[b, j]:.3g} N m/rad; springs too weak"
        )
    return qnormalize(qmul(q, qexp(-phi)))


# an underdamped mode needs dt * w below this: symplectic Euler's energy oscillation (~dt w / 2)
# and phase error stay bounded, and the velocity-product terms (the twist rate times the bending
# rates) stay resolved; measured on undamped 16-link locks, dt w = 0.35 diverges in 4 s
UNDERDAMPED_DT_OMEGA = 0.25
LIGHT_DAMPING_RATIO = 0.2  # modes below this damping ratio are held to UNDERDAMPED_DT_OMEGA


def check_stability(model: ChainBatch, dt: float) -> None:
    """Refuse up front a model that the semi-implicit Euler step cannot integrate stably.

    Per link and per axis (bending x, twist y, bending z) the fastest joint mode is estimated
    as the link spinning about its centre of mass against the springs at both of its ends,
    alternating with its neighbours (Gershgorin bound: effective stiffness 2 (k_i + k_{i+1})
    and effective damping 2 (c_i + c_{i+1})), with w0 = sqrt(k_eff / I) and damping ratio
    z = c_eff / (2 sqrt(k_eff I)). Two bounds, both required:

    1. linear stability: for one such mode, semi-implicit Euler with implicit damping,
       ``(I + dt c) w' = I w - dt k th``, ``th' = th + dt w'``, is stable iff
       ``dt^2 k < 4 I + 2 dt c``; we require dt^2 k_eff <= 0.5 (4 I + 2 dt c_eff), a factor 2
       margin for the nonlinear chain. An overdamped mode (the thin twist axis of a hair link,
       m r^2 / 2, with its damping) is handled by the implicit damping (the 2 dt c term).
    2. resolution of the oscillating modes: a lightly damped mode (z < 0.2) needs
       dt w0 <= UNDERDAMPED_DT_OMEGA (0.25): beyond it the oscillation is not resolved, and the
       nonlinear velocity-product coupling of a fast twist with the bending (integrated
       explicitly) diverges although the linear bound holds.

    3. with colliders, the contact penalty's bound (``check_contact_stability``).

    dt: float, s. Raises ValueError with the chain, link, axis and the numbers.
    """
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: expected a finite time step > 0, got {dt!r}")
    k, c, inertia = model.stiffness, model.damping, model.inertias
    if k.shape[0] > 1 and all(np.array_equal(a, np.broadcast_to(a[:1], a.shape)) for a in (k, c, inertia)):
        k, c, inertia = k[:1], c[:1], inertia[:1]  # every chain alike (as in HC16): check one
    k_next = np.concatenate([k[:, 1:], np.zeros_like(k[:, :1])], axis=1)
    c_next = np.concatenate([c[:, 1:], np.zeros_like(c[:, :1])], axis=1)
    k_eff = (2.0 * (k + k_next))[..., None]
    c_eff = (2.0 * (c + c_next))[..., None]
    lhs = dt * dt * k_eff
    rhs = 0.5 * (4.0 * inertia + 2.0 * dt * c_eff)
    ratio = lhs / rhs
    w0 = np.sqrt(k_eff / inertia)
    with np.errstate(divide="ignore", invalid="ignore"):
        zeta = np.where(k_eff > 0, c_eff / (2.0 * np.sqrt(k_eff * inertia)), np.inf)
    under = np.where(zeta < LIGHT_DAMPING_RATIO, dt * w0 / UNDERDAMPED_DT_OMEGA, 0.0)
    worst = np.maximum(ratio, under)
    if np.any(worst > 1.0):
        b, i, a = (int(x) for x in np.unravel_index(np.argmax(worst), worst.shape))
        axis = "xyz"[a]
        freq = w0[b, i, a]
        why = (
            "need dt^2 k_eff <= 2 I + dt c_eff"
            if ratio[b, i, a] >= under[b, i, a]
            else f"a lightly damped mode (damping ratio {zeta[b, i, a]:.3g}) needs dt*w <= {UNDERDAMPED_DT_OMEGA}"
        )
        raise ValueError(
            f"unstable: chain {b}, link {i}, {axis} axis: mode frequency ~{freq:.4g} rad/s (dt*w = "
            f"{freq * dt:.3g}) with inertia {inertia[b, i, a]:.3g} kg m^2 and damping "
            f"{c_eff[b, i, 0] / 2:.3g} N m s/rad cannot be integrated at dt = {dt:.4g} s "
            f"({why}); use a smaller dt, softer springs or more damping"
        )
    check_contact_stability(model, dt)


def contact_link_forces(
    model: ChainBatch,
    i: int,
    x: np.ndarray,
    Rh: np.ndarray,
    v_link: np.ndarray,
    v_head: np.ndarray | None,
) -> np.ndarray:
    """The contact force on link i's distal point (point i+1), in link i's coordinates.

    x: (B, 3) float64, the point in head space (root + forward kinematics of the joints);
    Rh: (B, 3, 3) float64, link i's axes in head axes (the joint rotations alone);
    v_link: (B, 3) float64, the point's (inertial) velocity in link coordinates;
    v_head: (B, 3) float64 or None, the velocity of the head-fixed point at x, head axes
    (None: a still head). Returns f_l: (B, 3) float64, N, the sum over collider parts (the
    grid, then each capsule) of ``m_i max(0, kc delta - cc v_n) Rh^T n`` where the penetration
    ``delta = clearance[:, i+1] - d`` is > 0, with v_n the normal velocity relative to the head.
    The OpenCL kernel evaluates the same terms in the same order.
    """
    col = model.colliders
    parts = ([col.sdf_distance(x)] if col.has_sdf else []) + [col.capsule_distance(x, c) for c in range(col.n_capsules)]
    clear = model.clearance[:, i + 1]
    m = model.masses[:, i]
    kc, cc = model.contact_stiffness, model.contact_damping
    f = np.zeros_like(x)
    for d, n in parts:
        delta = clear - d
        n_l = np.einsum("bji,bj->bi", Rh, n)  # Rh^T n
        vn = np.einsum("bi,bi->b", v_link, n_l)
        if v_head is not None:
            vn = vn - np.einsum("bi,bi->b", v_head, n)
        mag = np.where(delta > 0.0, m * np.maximum(0.0, kc * delta - cc * vn), 0.0)
        f = f + mag[:, None] * n_l
    return f


# The contact's fastest mode: a link's distal point pressed into a solid, with the link free
# to turn about its centre of mass (a lower bound on the point's effective mass: its joints
# only add mass), 1/m_eff = 1/m + (l/2)^2 / I. The spring kc m and damper cc m then act on
# m_eff; symplectic Euler with the damping explicit is stable for dt^2 w^2 + 2 dt g < 4
# (w^2 = kc m / m_eff, g = cc m / m_eff); we ask for half of that, the joint check's margin.
CONTACT_MARGIN = 0.5


def check_contact_stability(model: ChainBatch, dt: float) -> None:
    """Refuse a contact stiffness/damping that the explicit penalty cannot integrate at dt.

    The bound (see CONTACT_MARGIN): ``dt^2 kc r + 2 dt cc r <= 0.5 * 4`` with
    ``r = m / m_eff = 1 + m (l/2)^2 / min(Ixx, Izz)`` per link (4 for a uniform rod).
    Raises ValueError with the numbers and what to change.
    """
    if not model.has_contact:
        return
    kc, cc = model.contact_stiffness, model.contact_damping
    ratio = 1.0 + model.masses * (0.5 * model.link_lengths) ** 2 / np.minimum(
        model.inertias[..., 0], model.inertias[..., 2]
    )
    r = float(ratio.max())
    lhs = dt * dt * kc * r + 2.0 * dt * cc * r
    limit = CONTACT_MARGIN * 4.0
    if lhs > limit:
        b, i = (int(x) for x in np.unravel_index(np.argmax(ratio), ratio.shape))
        kc_max = (limit - 2.0 * dt * cc * r) / (dt * dt * r)
        cc_max = limit / (2.0 * dt * r)
        hint = f"contact_stiffness <= {kc_max:.3g}" if kc_max > 0 else f"contact_damping < {cc_max:.3g}"
        raise ValueError(
            f"unstable contact: contact_stiffness {kc:.4g} 1/s^2 and contact_damping {cc:.4g} 1/s at dt = "
            f"{dt:.4g} s give dt^2 kc r + 2 dt cc r = {lhs:.3g} > {limit:.3g} (chain {b}, link {i}: the distal "
            f"point's mass ratio r = {r:.3g}); use {hint}, or a smaller dt"
        )


def check_run(model: ChainBatch, drive: ChainDrive, dt, steps_per_frame, n_frames) -> None:
    """Shared argument checks of the simulate_* functions."""
    if not isinstance(model, ChainBatch):
        raise ValueError("model: expected a ChainBatch")
    if not isinstance(drive, ChainDrive):
        raise ValueError("drive: expected a ChainDrive")
    if drive.n_chains != model.n_chains or drive.link_weights.shape[1] != model.n_links:
        raise ValueError(
            f"drive: link_weights shape {drive.link_weights.shape} does not match the model "
            f"({model.n_chains}, {model.n_links})"
        )
    if int(steps_per_frame) != steps_per_frame or steps_per_frame < 1:
        raise ValueError(f"steps_per_frame: expected an int >= 1, got {steps_per_frame!r}")
    if int(n_frames) != n_frames or n_frames < 1:
        raise ValueError(f"n_frames: expected an int >= 1, got {n_frames!r}")
    check_stability(model, dt)


# ---------------------------------------------------------------------------------------
# per-frame outputs, shared by both backends
# ---------------------------------------------------------------------------------------


def world_points_velocities(model: ChainBatch, drive: ChainDrive, q: np.ndarray, omega: np.ndarray, t: float):
    """World points and point velocities at time t.

    q: (B, L, 4), omega: (B, L, 3) -> points, velocities (B, L+1, 3) float64 and the world link
    rotations (B, L, 3, 3)
    """
    base = head_base_state(model, drive, t)
    R = base["R"]
    B, L = model.n_chains, model.n_links
    Rq = qmat(q)
    pts = np.empty((B, L + 1, 3))
    vel = np.empty((B, L + 1, 3))
    Rws = np.empty((B, L, 3, 3))
    pts[:, 0] = base["root"]
    vel[:, 0] = np.einsum("bij,bj->bi", R, base["u"])
    ww = np.einsum("bij,bj->bi", R, base["w"])
    for i in range(L):
        R = R @ Rq[:, i]
        Rws[:, i] = R
        ww = ww + np.einsum("bij,bj->bi", R, omega[:, i])
        seg = -R[:, :, 1] * model.link_lengths[:, i, None]
        pts[:, i + 1] = pts[:, i] + seg
        vel[:, i + 1] = vel[:, i] + cross(ww, seg)
    return pts, vel, Rws


def _boundary_targets(model: ChainBatch, pts: np.ndarray, Rws: np.ndarray) -> np.ndarray:
    """pts (..., L+1, 3), Rws (..., L, 3, 3) -> (..., L+1, 2, 3) world boundary targets."""
    L = model.n_links
    idx = np.minimum(np.arange(L + 1), L - 1)
    R = Rws[..., idx, :, :]  # (..., L+1, 3, 3)
    off = model.boundary_offsets.reshape((model.n_chains,) + (1,) * (pts.ndim - 3) + (L + 1, 2, 3))
    return pts[..., None, :] + np.einsum("...jab,...jsb->...jsa", R, np.broadcast_to(off, pts.shape[:-1] + (2, 3)))


def boundary_propagator(ks: float, kd: float, H: float) -> np.ndarray:
    """exp(H [[0, 1], [-ks, -kd]]): one frame (H s) of a boundary point's offset spring. -> (2, 2)."""
    from scipy.linalg import expm

    return expm(np.array([[0.0, 1.0], [-ks, -kd]]) * H)


def initial_boundary_targets(model: ChainBatch, drive: ChainDrive, q0: np.ndarray) -> np.ndarray:
    """World boundary targets of the state q0 at t = 0. -> (B, L+1, 2, 3) float64."""
    p0, _, R0 = world_points_velocities(model, drive, q0, np.zeros_like(q0[..., :3]), 0.0)
    return _boundary_targets(model, p0, R0)


def assemble_result(
    model: ChainBatch,
    drive: ChainDrive,
    q0: np.ndarray,
    q_frames: np.ndarray,
    omega_frames: np.ndarray,
    times: np.ndarray,
    points: np.ndarray | None = None,
    velocities: np.ndarray | None = None,
    boundary_targets: np.ndarray | None = None,
    checked: bool = False,
    boundary: np.ndarray | None = None,
) -> SimResult:
    """SimResult from the joint states at each frame end.

    q0: (B, L, 4) initial state at t=0; q_frames: (B, F, L, 4); omega_frames: (B, F, L, 3);
    times: (F,) frame end times, s; points, velocities: (B, F, L+1, 3) when the backend
    already computed them (the OpenCL kernel does), else None (computed here);
    boundary_targets: (B, F, L+1, 2, 3) world boundary targets (point j plus its offsets in
    the frame of link min(j, L-1)) when the backend computed them, else None (computed here
    when the model has boundary offsets); checked: the backend already refused non-finite
    points and velocities; boundary: (B, F, L+1, 2, 3) the boundary points themselves when the
    backend also integrated the springs below (the OpenCL kernel does), else None.

    Boundary lines (the weak springs) are integrated here, per frame and exactly: each
    boundary point follows ``e'' = -ks e - kd e'`` for its offset e from its target, with the
    target moving linearly over each frame, so the integration is unconditionally stable for
    any ks, kd and identical for every backend. ks = 0 ties the points rigidly to their targets.
    """
    B, F, L = q_frames.shape[:3]
    if np.any(drive.head_rotation) or np.any(drive.head_translation):
        poses = np.empty((B, F, 4, 4))
        for f in range(F):
            poses[:, f] = head_pose_matrix(drive, times[f])
    else:  # a still head: head_pose_matrix is the identity, exactly
        poses = np.zeros((B, F, 4, 4))
        poses[..., [0, 1, 2, 3], [0, 1, 2, 3]] = 1.0
    if points is None or velocities is None:
        pts = np.empty((B, F, L + 1, 3))
        vel = np.empty((B, F, L + 1, 3))
        for f in range(F):
            pts[:, f], vel[:, f], _ = world_points_velocities(
                model, drive, q_frames[:, f], omega_frames[:, f], times[f]
            )
    else:
        pts, vel = points, velocities
    if not checked and not (np.all(np.isfinite(pts)) and np.all(np.isfinite(vel))):
        raise ValueError("simulation diverged: non-finite positions (forces too large for this time step?)")
    if model.boundary_offsets is None:
        boundary = None
    elif boundary is not None:
        pass
    else:
        if boundary_targets is not None:
            targets = boundary_targets
        else:
            Rws = link_world_rotations(q_frames, poses[:, :, None, :3, :3][:, :, 0])
            targets = _boundary_targets(model, pts, Rws)  # (B, F, L+1, 2, 3)
        ks, kd = model.boundary_stiffness, model.boundary_damping
        if ks <= 0.0:
            boundary = targets
        else:
            prev_t = initial_boundary_targets(model, drive, q0)
            boundary = np.empty_like(targets)
            e = np.zeros_like(prev_t)
            de = np.zeros_like(prev_t)
            prev_rate = np.zeros_like(prev_t)
            t_prev = 0.0
            for f in range(F):
                H = times[f] - t_prev
                rate = (targets[:, f] - prev_t) / H
                de = de - (rate - prev_rate)  # the target's velocity jumps, the point's does not
                P = boundary_propagator(ks, kd, H)
                e, de = P[0, 0] * e + P[0, 1] * de, P[1, 0] * e + P[1, 1] * de
                boundary[:, f] = targets[:, f] + e
                prev_t, prev_rate, t_prev = targets[:, f], rate, times[f]
    return SimResult(
        points=pts,
        velocities=vel,
        boundary=boundary,
        head_pose=poses,
        q=q_frames,
        omega=omega_frames,
        times=np.asarray(times, dtype=np.float64),
    )
