"""The HC16 benchmark workload (docs/workload-hc16.md) and the `sim` benchmark that times it.

This module owns the exact HC16 batch (``hc16_batch``), its contact variant
(``hc16_contact_batch``: the same chains falling onto one sphere, ``CONTACT_SPHERE``), its
MuJoCo twin (``chain_mjcf``, ``mujoco_rollout``) used both for timing and as an independent
check of the dynamics, and ``run_hc16``, which times the OpenCL kernel in float32 and float64
(without and with contact), the numpy reference and MuJoCo's threaded rollout on the same work
and returns the docs/CONTRACTS.md benchmark dict.
The numpy and MuJoCo runs use fewer chains (and numpy fewer steps) and are reported as
rates; each result says how many chains and steps it ran. Run as
``python -m hairgraph.bench.hc16`` to print the JSON (or ``hairgraph bench sim``). The
simulators are the node library's (``hairgraph_nodes.sim``); the simulation tests use
``hc16_batch`` as a known workload too.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import statistics
import time

import numpy as np

from hairgraph.types import Colliders
from hairgraph_nodes.sim._chain_model import ChainBatch, ChainDrive, State, link_points, qexp

DT = 1.0 / 1200.0
STEPS_PER_FRAME = 50
N_FRAMES = 5
N_LINKS = 16


def hc16_batch(B: int = 8192):
    """The HC16 batch. -> (model ChainBatch, drive ChainDrive.none, state State: q (B, 16, 4)
    float64, omega (B, 16, 3) float64 zeros)."""
    L = N_LINKS
    ll = np.full((B, L), 0.02)
    m = np.full((B, L), 2e-4)
    r = 1e-3
    inertia = np.stack([m * ll**2 / 12, m * r**2 / 2, m * ll**2 / 12], -1)
    rest = np.tile([0.0, 0.0, 0.0, 1.0], (B, L, 1))
    model = ChainBatch(
        link_lengths=ll,
        masses=m,
        inertias=inertia,
        stiffness=np.full((B, L), 1e-3),
        damping=np.full((B, L), 2e-5),
        rest_rotations=rest,
        root_positions=np.zeros((B, 3)),
        gravity=np.array([0.0, -9.81, 0.0]),
    )
    theta = np.pi / 2 - (np.pi / 6) * (np.arange(B) % 7) / 6
    q0 = rest.copy()
    q0[:, 0] = qexp(np.stack([np.zeros(B), np.zeros(B), theta], -1))
    return model, ChainDrive.none(B, L), State.at_rest(q0)


# The contact variant's sphere (centre (3) m, radius m), head space: below and ahead of the
# roots (all at the origin), clear of every start state (the nearest start point is 27 mm
# outside) and in the path of every chain as it swings down: each of the seven start angles
# reaches it between steps ~100 and ~220 of the 250 (the horizontal chains last).
CONTACT_SPHERE = ((0.2, -0.32, 0.0), 0.15)


def hc16_contact_batch(B: int = 8192):
    """HC16 with contact: the same chains and start states, falling onto CONTACT_SPHERE
    (clearance 0, the default contact stiffness and damping). -> as ``hc16_batch``."""
    model, drive, state = hc16_batch(B)
    c, r = CONTACT_SPHERE
    ball = Colliders(
        np.zeros((0, 0, 0), np.float32), np.zeros(3), 1.0, np.array([[*c, *c, r]], dtype=np.float64), ("ball",)
    )
    return ChainBatch(**{**model.__dict__, "colliders": ball}), drive, state


def chain_mjcf(model: ChainBatch, b: int, dt: float) -> str:
    """MJCF text of chain b: nested bodies, ball joints with MuJoCo's own stiffness (rotvec
    spring about qpos_spring = identity) and damping, Euler integrator (implicit damping)."""
    L = model.n_links
    g = " ".join(repr(float(x)) for x in model.gravity)
    parts = [
        f'<mujoco><option timestep="{dt!r}" integrator="Euler" gravity="{g}"><flag contact="disable"/></option>',
        "<worldbody>",
    ]
    for i in range(L):
        pos = model.root_positions[b] if i == 0 else np.array([0.0, -model.link_lengths[b, i - 1], 0.0])
        pos_s = " ".join(repr(float(x)) for x in pos)
        I_s = " ".join(repr(float(x)) for x in model.inertias[b, i])
        parts.append(f'<body name="l{i}" pos="{pos_s}">')
        parts.append(
            f'<joint name="j{i}" type="ball" stiffness="{float(model.stiffness[b, i])!r}" damping="{float(model.damping[b, i])!r}"/>'
        )
        parts.append(
            f'<inertial pos="0 {float(-0.5 * model.link_lengths[b, i])!r} 0" mass="{float(model.masses[b, i])!r}" diaginertia="{I_s}"/>'
        )
    parts.append("</body>" * L)
    parts.append("</worldbody></mujoco>")
    return "".join(parts)


def mujoco_rollout(model: ChainBatch, q0: np.ndarray, n_steps: int, dt: float, threads: int = 2):
    """MuJoCo rollout of the (identical, rest = identity) chains of model from q0.

    q0: (B, L, 4) float64 scalar-last. Every chain must share chain 0's parameters (as in
    HC16). Returns (q (B, L, 4) float64 scalar-last after n_steps, seconds of the rollout call).
    """
    import mujoco
    from mujoco import rollout

    if not np.allclose(model.rest_rotations, [0.0, 0.0, 0.0, 1.0]):
        raise ValueError("mujoco_rollout: rest poses other than identity are not modelled")
    m = mujoco.MjModel.from_xml_string(chain_mjcf(model, 0, dt))
    m.opt.timestep = dt
    B, L = q0.shape[:2]
    d = mujoco.MjData(m)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    n = mujoco.mj_stateSize(m, spec)
    init = np.empty((B, n))
    for b in range(B):
        mujoco.mj_resetData(m, d)
        d.qpos[:] = q0[b][:, [3, 0, 1, 2]].ravel()  # MuJoCo quaternions are scalar-first
        mujoco.mj_getState(m, d, init[b], spec)
    datas = [mujoco.MjData(m) for _ in range(threads)]
    t = time.perf_counter()
    state, _ = rollout.rollout(m, datas, init, nstep=n_steps)
    seconds = time.perf_counter() - t
    qpos = state[:, -1, 1 : 1 + m.nq].reshape(B, L, 4)[..., [1, 2, 3, 0]]
    return qpos, seconds


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_hc16(repeats: int = 3, chains: int = 8192, save=None) -> dict:
    """Time HC16 on every simulator; -> the docs/CONTRACTS.md `sim` benchmark dict.

    repeats: timed repeats per simulator (medians reported); chains: the OpenCL batch size;
    save: a path or None; writes the float64 kernel's (chains, 5, 17, 3) points as .npy.
    """
    from hairgraph_nodes.sim import _aba_opencl as aocl
    from hairgraph_nodes.sim._simulate import simulate

    model, drive, state = hc16_batch(chains)
    contact_model = hc16_contact_batch(chains)[0]
    n_steps = STEPS_PER_FRAME * N_FRAMES
    kw = dict(dt=DT, steps_per_frame=STEPS_PER_FRAME, n_frames=N_FRAMES)
    results, extra = {}, {}
    device = aocl.default_device() if aocl.opencl_available() else None
    compile_s = {}
    pts = {}
    runs = (
        ("hairgraph_f32", "float32", model),
        ("hairgraph_f64", "float64", model),
        ("hairgraph_f32_contact", "float32", contact_model),
        ("hairgraph_f64_contact", "float64", contact_model),
    )
    if device is not None:
        for key, prec, mdl in runs:
            t = time.perf_counter()
            # first call: program build + the device's per-size specialisation, timed apart
            simulate(
                mdl, drive, state, backend="opencl", dt=DT, steps_per_frame=1, n_frames=1, precision=prec, device=device
            )
            compile_s[key] = time.perf_counter() - t
        # the variants interleaved, repeat by repeat: on a shared machine the load drifts, and
        # the contact/no-contact ratios should compare runs made under the same load
        times = {key: [] for key, _, _ in runs}
        for _ in range(repeats):
            for key, prec, mdl in runs:
                t = time.perf_counter()
                res = simulate(mdl, drive, state, backend="opencl", precision=prec, device=device, **kw)
                times[key].append(time.perf_counter() - t)
                pts[key] = res.points
        for key, prec, mdl in runs:
            s = statistics.median(times[key])
            results[key] = {
                "seconds": s,
                "rate": chains * n_steps * N_LINKS / s,
                "unit": "link-steps/s",
                "repeats": repeats,
                "chains": chains,
                "steps": n_steps,
                "lanes": 16 if prec == "float32" else 8,
            }
            if mdl is contact_model:
                c, r = CONTACT_SPHERE
                inside = np.linalg.norm(pts[key] - np.asarray(c), axis=-1) < r + 1e-3
                results[key]["chains_touching"] = float(inside.any(axis=(1, 2)).mean())

    # numpy reference: fewer chains and one frame, scaled to a rate
    nb, ns = min(512, chains), STEPS_PER_FRAME
    sub = slice(0, nb)
    times = []
    for _ in range(max(1, min(repeats, 2))):
        t = time.perf_counter()
        simulate(
            model.subset(sub),
            drive.subset(sub),
            state.subset(sub),
            backend="numpy",
            dt=DT,
            steps_per_frame=ns,
            n_frames=1,
        )
        times.append(time.perf_counter() - t)
    s = statistics.median(times)
    results["numpy"] = {
        "seconds": s,
        "rate": nb * ns * N_LINKS / s,
        "unit": "link-steps/s",
        "repeats": len(times),
        "chains": nb,
        "steps": ns,
    }

    # MuJoCo rollout, 2 threads, fewer chains
    try:
        mb = min(512, chains)
        times = []
        for _ in range(repeats):
            qm, s = mujoco_rollout(model.subset(slice(0, mb)), state.q[:mb], n_steps, DT, threads=2)
            times.append(s)
        s = statistics.median(times)
        results["mujoco"] = {
            "seconds": s,
            "rate": mb * n_steps * N_LINKS / s,
            "unit": "link-steps/s",
            "repeats": repeats,
            "chains": mb,
            "steps": n_steps,
            "threads": 2,
        }
        tip_mj = link_points(model.subset(slice(0, 64)), qm[:64])[:, -1]
        for key, name in (("hairgraph_f64", "agreement_mujoco_tip_m"), ("hairgraph_f32", "agreement_mujoco_tip_m_f32")):
            if key in pts:
                extra[name] = float(np.linalg.norm(pts[key][:64, -1, -1] - tip_mj, axis=-1).max())
    except ImportError:
        pass

    if "hairgraph_f32" in pts and "hairgraph_f64" in pts:
        extra["f32_vs_f64_tip_m"] = float(
            np.linalg.norm(pts["hairgraph_f32"][:, -1, -1] - pts["hairgraph_f64"][:, -1, -1], axis=-1).max()
        )
    if save is not None and "hairgraph_f64" in pts:
        np.save(save, pts["hairgraph_f64"])

    ratios = {}
    for a in ("hairgraph_f32", "hairgraph_f64"):
        for b in ("mujoco", "numpy"):
            if a in results and b in results:
                ratios[f"{a}/{b}"] = results[a]["rate"] / results[b]["rate"]
    if "hairgraph_f32" in results and "hairgraph_f64" in results:
        ratios["hairgraph_f64/hairgraph_f32"] = results["hairgraph_f64"]["rate"] / results["hairgraph_f32"]["rate"]
    for p in ("f32", "f64"):  # what contact costs: the rate with the sphere over the rate without
        a, b = f"hairgraph_{p}_contact", f"hairgraph_{p}"
        if a in results and b in results:
            ratios[f"{a}/{b}"] = results[a]["rate"] / results[b]["rate"]
    return {
        "bench": "sim",
        "machine": {
            "cpu": _cpu_name(),
            "cores": os.cpu_count(),
            "opencl_device": None if device is None else f"{device.platform.name}: {device.name}",
        },
        "results": results,
        "ratios": ratios,
        **extra,
        "compile_seconds": compile_s,
        "peak_rss_mb": _peak_rss_mb(),
    }


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description="HC16 simulation benchmark")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--chains", type=int, default=8192)
    ap.add_argument("--save", default=None)
    a = ap.parse_args()
    print(json.dumps(run_hc16(repeats=a.repeats, chains=a.chains, save=a.save), indent=2))
