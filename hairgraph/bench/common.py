"""What every benchmark reports beside its figures: the machine, and median timing.

This module owns ``machine_info`` (CPU, cores, Python, the OpenCL device the simulation
uses) and ``median_seconds``; the benchmark modules import them from here, and the
package ``hairgraph.bench`` (which dispatches ``hairgraph bench NAME``) names them too.
"""

from __future__ import annotations

import os
import platform
import statistics
import time


def machine_info() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    info = {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version()}
    try:
        from hairgraph_nodes.sim._aba_opencl import default_device, opencl_available

        # the device the simulation runs on: the first one that builds a kernel
        info["opencl_device"] = default_device().name.strip() if opencl_available() else None
    except Exception:
        info["opencl_device"] = None
    return info


def median_seconds(fn, repeats: int) -> tuple[float, list[float]]:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def entry(seconds: float, amount: float, unit: str, repeats: int) -> dict:
    """docs/CONTRACTS.md's result row: ``seconds`` (a median) for ``amount`` of ``unit``."""
    return {
        "seconds": seconds,
        "rate": amount / seconds if seconds > 0 else float("inf"),
        "unit": unit,
        "repeats": repeats,
    }


def timed_cli(*args: str, env: dict | None = None) -> float:
    """Seconds ``hairgraph ARGS...`` takes as a user at a shell runs it, in a fresh Python
    process (the imports, the OpenGL driver and the disk cache's reads included);
    RuntimeError with the end of its stderr when it fails."""
    import subprocess
    import sys

    env = {**os.environ, "PYOPENGL_PLATFORM": os.environ.get("PYOPENGL_PLATFORM", "egl"), **(env or {})}
    script = "import sys; from hairgraph.cli import main; sys.exit(main())"
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", script, *map(str, args)], env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    if res.returncode != 0:
        raise RuntimeError(f"hairgraph {' '.join(map(str, args))} failed: {res.stderr.strip()[-500:]}")
    return seconds
