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
