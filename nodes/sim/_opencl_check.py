"""Whether an OpenCL device really runs the chain kernel: a check in a child process, remembered on disk.

This module owns the device check of ``_aba_opencl``. A PoCL can list a device and then
fail every build (pyopencl's bundled PoCL 3.0 on a Zen 5: "unknown target CPU
'generic'"), or build a trivial kernel and still fail on the real one: the same PoCL on a
Zen 4 builds ``chain_aba.cl`` into a program without its kernel (INVALID_KERNEL_NAME) or
aborts the whole process in code generation ("LLVM ERROR: Cannot emit physreg copy
instruction"). An abort cannot be caught, so the check runs in a child process
(``python -m hairgraph_nodes.sim._opencl_check PLATFORM DEVICE``): it builds a trivial
kernel, then simulates a small batch with every kernel feature on (forcing, a moving head,
soft boundaries, contact with a grid and a capsule), in float32 and, where the device has
fp64, float64 with both schemes, and compares each with the numpy reference. The verdict
is kept in the user's cache folder (``opencl-checks.json``) under a fingerprint of the
device, its driver, the CPU, pyopencl and the kernel source, so a machine pays the check
(a few seconds) once, and again only when one of those changes.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

CHECK_TIMEOUT_S = 120.0  # a check takes 3-8 s on 2 cores; a hung driver is given up on
_HERE = Path(__file__).parent
_VERDICTS_FILE = "opencl-checks.json"


def _cpu_line() -> str:
    """The CPU's model name and feature flags, as the kernel compiler sees them."""
    try:
        text = Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace")
    except OSError:
        import platform

        return platform.processor() or platform.machine()
    first = text.split("\n\n", 1)[0]
    keep = [
        ln for ln in first.splitlines() if ln.split(":")[0].strip() in ("model name", "cpu family", "model", "flags")
    ]
    return "\n".join(keep)


def fingerprint(device) -> str:
    """What a verdict about ``device`` depends on, hashed: the device, its platform and driver,
    the CPU, pyopencl and the kernel (and this check's) source."""
    import pyopencl as cl

    h = hashlib.sha256()
    for part in (
        device.platform.name,
        device.platform.version,
        device.name,
        device.version,
        device.driver_version,
        _cpu_line(),
        cl.VERSION_TEXT,
        (_HERE / "chain_aba.cl").read_text(encoding="utf-8"),
        (_HERE / "_aba_opencl.py").read_text(encoding="utf-8"),
        Path(__file__).read_text(encoding="utf-8"),
    ):
        h.update(part.encode("utf-8", "replace"))
        h.update(b"\0")
    return h.hexdigest()


def verdicts_path() -> Path | None:
    try:
        import platformdirs

        return Path(platformdirs.user_cache_dir("hairgraph")) / _VERDICTS_FILE
    except Exception:
        return None


def _read_verdicts(path: Path | None) -> dict:
    if path is None:
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}  # none yet, or a damaged file: checked again and rewritten
    return data if isinstance(data, dict) else {}


def _remember(path: Path | None, key: str, why: str | None) -> None:
    """Adds one verdict to the file, written whole to a temporary name and renamed (two
    processes checking at once: the last one's file wins, the other's verdict is found again)."""
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        data = _read_verdicts(path)
        data[key] = {"ok": why is None, "why": why}
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(data, indent=1, sort_keys=True), encoding="utf-8")
        os.replace(tmp, path)
    except OSError:
        pass  # a read-only cache folder: the check runs again next time, nothing breaks


def _child_command(platform_index: int, device_index: int) -> list[str]:
    return [sys.executable, "-m", "hairgraph_nodes.sim._opencl_check", str(platform_index), str(device_index)]


def _crash_line(proc: subprocess.CompletedProcess) -> str:
    """The child's own words for why it failed (its last error line), else its exit status."""
    lines = [ln.strip() for ln in (proc.stderr or "").splitlines() if ln.strip()]
    errors = [ln for ln in lines if "error" in ln.lower() or "abort" in ln.lower()]
    said = (errors or lines or [""])[-1][:300]
    how = f"signal {-proc.returncode}" if proc.returncode < 0 else f"exit status {proc.returncode}"
    return f"the chain kernel check died ({how}){': ' + said if said else ''}"


def device_verdict(device, platform_index: int, device_index: int) -> str | None:
    """None when ``device`` runs the chain kernel and matches the numpy reference, else one
    line saying why not; from the remembered verdicts when the fingerprint is known."""
    path = verdicts_path()
    key = fingerprint(device)
    known = _read_verdicts(path).get(key)
    if isinstance(known, dict) and "ok" in known:
        return None if known["ok"] else str(known.get("why") or "the chain kernel check failed")
    try:
        proc = subprocess.run(
            _child_command(platform_index, device_index),
            capture_output=True,
            text=True,
            timeout=CHECK_TIMEOUT_S,
            env={**os.environ, "PYOPENCL_COMPILER_OUTPUT": "0"},
        )
    except subprocess.TimeoutExpired:
        return f"the chain kernel check took over {CHECK_TIMEOUT_S:.0f} s"  # not remembered: may be load
    except OSError as e:
        return f"the chain kernel check could not start: {e}"
    out = [ln for ln in (proc.stdout or "").splitlines() if ln.startswith("{")]
    if out:  # the child's verdict, even where the driver then dies at exit (PoCL 3.0 on a Zen 4 can)
        result = json.loads(out[-1])
        ok = bool(result.get("ok")) and proc.returncode == 0
        why = None if ok else str(result.get("why") or _crash_line(proc))
    else:
        why = _crash_line(proc)
    _remember(path, key, why)
    return why


# ---------------------------------------------------------------------------------------
# the check itself, run in the child
# ---------------------------------------------------------------------------------------


def _check_batch():
    """A small batch with every kernel feature on. -> (model, drive, state)."""
    from hairgraph.types import Colliders

    from ._chain_model import ChainBatch, ChainDrive, State, qexp

    rng = np.random.default_rng(7)
    B, L = 5, 6  # B not a multiple of any lane count: the padding runs too
    ll = np.full((B, L), 0.02)
    m = np.full((B, L), 2e-4)
    inertia = np.stack([m * ll**2 / 12, m * 1e-6 / 2, m * ll**2 / 12], -1)
    n = 10  # a sphere of radius 0.06 m, 0.1 m below the roots, as a 10^3 distance grid
    cell, origin = 0.03, np.array([-0.135, -0.235, -0.135])
    nodes = origin + cell * np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1)
    sdf = (np.linalg.norm(nodes - [0.0, -0.1, 0.0], axis=-1) - 0.06).astype(np.float32)
    capsule = np.array([[0.05, -0.08, -0.05, 0.05, -0.08, 0.05, 0.015]])
    model = ChainBatch(
        link_lengths=ll,
        masses=m,
        inertias=inertia,
        stiffness=np.full((B, L), 4e-4),
        damping=np.full((B, L), 1e-5),
        rest_rotations=qexp(rng.normal(size=(B, L, 3)) * 0.2),
        root_positions=rng.normal(size=(B, 3)) * 0.01,
        gravity=np.array([0.0, -9.81, 0.0]),
        boundary_offsets=rng.normal(size=(B, L + 1, 2, 3)) * 2e-3,
        boundary_stiffness=400.0,
        boundary_damping=5.0,
        colliders=Colliders(sdf, origin, cell, capsule, ("bar",)),
    )
    none = ChainDrive.none(B, L).__dict__
    drive = ChainDrive(
        **{
            **none,
            "force": rng.normal(size=(B, 3)) * 2e-3,
            "wind_velocity": rng.normal(size=(B, 3)),
            "drag": np.full(B, 1e-4),
            "start": np.zeros(B),
            "duration": np.full(B, 0.05),
            "head_rotation": rng.normal(size=(B, 3)) * 0.3,
            "head_translation": rng.normal(size=(B, 3)) * 0.01,
            "head_duration": np.full(B, 0.01),
        }
    )
    return model, drive, State(qexp(rng.normal(size=(B, L, 3)) * 0.3), rng.normal(size=(B, L, 3)))


_TRIVIAL_SOURCE = "__kernel void probe(__global float *a) { a[get_global_id(0)] *= 2.0f; }"


def run_check(device) -> str | None:
    """Builds a trivial kernel on ``device``, then simulates the check batch there and
    against the numpy reference. -> None, or why not (the compiler's first error line)."""
    import pyopencl as cl

    from ._aba_opencl import _context, simulate_opencl
    from ._aba_reference import simulate_reference

    try:
        cl.Program(_context(device)[0], _TRIVIAL_SOURCE).build()
    except Exception as e:
        lines = [ln.strip() for ln in str(e).splitlines() if ln.strip().startswith("error")]
        return lines[0] if lines else f"a trivial kernel does not build ({type(e).__name__})"
    model, drive, state = _check_batch()
    kw = dict(dt=1 / 4800, steps_per_frame=12, n_frames=4)
    runs = [("float32", "euler", 1e-3)]
    if device.double_fp_config:
        runs += [("float64", "euler", 1e-8), ("float64", "midpoint", 1e-8)]
    for precision, scheme, tol in runs:
        ref = simulate_reference(model, drive, state, scheme=scheme, **kw)
        try:
            got = simulate_opencl(model, drive, state, scheme=scheme, precision=precision, device=device, **kw)
        except Exception as e:
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            return f"the chain kernel ({precision}, {scheme}) fails: {first[:300]}"
        err = float(np.nanmax(np.abs(got.points - ref.points))) if np.isfinite(got.points).all() else np.inf
        if not err <= tol:
            return f"the chain kernel ({precision}, {scheme}) is {err:.3g} m from the numpy reference (allowed {tol:g})"
    return None


def main(argv: list[str]) -> int:
    import warnings

    import pyopencl as cl

    warnings.simplefilter("ignore")  # PoCL's compiler chatter is not the verdict
    platform_index, device_index = int(argv[0]), int(argv[1])
    device = cl.get_platforms()[platform_index].get_devices()[device_index]
    why = run_check(device)
    print(json.dumps({"ok": why is None, "why": why}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
