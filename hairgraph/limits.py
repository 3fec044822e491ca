"""Refusing work that would not fit, before it starts.

A graph or a parameter that needs more memory than the machine has (a database of
10^7 designs, 100,000 frames at 8K) must be refused with an estimate up front, not
killed by the OS halfway through. Nodes estimate what they will hold and call
``check_memory``; this module owns reading what the machine can give.
"""

from __future__ import annotations

from .errors import NodeInputError

FALLBACK_BYTES = 16 << 30
USABLE_FRACTION = 0.8


def available_memory() -> int:
    """Bytes this machine can still give (psutil's ``available``: MemAvailable on
    Linux), or 16 GiB where unknown."""
    try:
        import psutil

        return int(psutil.virtual_memory().available)
    except (ImportError, OSError, AttributeError, ValueError):
        return FALLBACK_BYTES


def check_memory(need_bytes: float, what: str, advice: str, *, cap_bytes: int | None = None) -> None:
    """Raise NodeInputError naming ``what`` if it needs more than the machine can give."""
    avail = available_memory() if cap_bytes is None else min(available_memory(), cap_bytes)
    if need_bytes > USABLE_FRACTION * avail:
        raise NodeInputError(
            f"{what} needs about {need_bytes / 2**30:.1f} GiB, more than the "
            f"{USABLE_FRACTION * avail / 2**30:.1f} GiB this machine can give; {advice}"
        )
