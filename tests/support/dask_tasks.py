"""Task functions for the distributed tests (module-level, so Dask workers can import them)."""

from __future__ import annotations

import os
from pathlib import Path


def square_or_die(item):
    """item: (value, marker_path, die_on). The first time die_on is seen, the worker
    process dies (as a killed or crashed machine would); on the retry it succeeds."""
    value, marker, die_on = item
    if value == die_on and not Path(marker).exists():
        Path(marker).write_text("died once")
        os._exit(1)
    return {"value": value * value}
