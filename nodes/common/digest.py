"""Digests of node inputs for per-piece caching (``ctx.lookup_piece`` / ``store_piece``).

A frame-aware or key-aware node keeps each piece of its work (a drawing, a key frame's
fit, a key camera's projection) under the SHA-256 of exactly what that piece is made
of, so a change elsewhere in the shot leaves it reusable. This module owns turning
such inputs, numpy arrays, wire dataclasses (cameras, colliders) and plain values,
into that digest, arrays by dtype, shape and bytes.
"""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np


def digest_update(h, value) -> None:
    """Feed ``value`` into the hashlib object ``h``: arrays by dtype, shape and bytes,
    dicts by sorted key, dataclasses field by field, lists and tuples item by item,
    anything else by its repr."""
    if isinstance(value, np.ndarray):
        a = np.ascontiguousarray(value)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(memoryview(a).cast("B") if a.size else b"")
    elif isinstance(value, dict):
        for k in sorted(value):
            h.update(str(k).encode())
            digest_update(h, value[k])
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        h.update(type(value).__name__.encode())
        for f in dataclasses.fields(value):
            h.update(f.name.encode())
            digest_update(h, getattr(value, f.name))
    elif isinstance(value, (list, tuple)):
        h.update(f"{type(value).__name__}{len(value)}".encode())
        for v in value:
            digest_update(h, v)
    else:
        h.update(repr(value).encode())


def digest(*values, prefix: bytes = b"") -> str:
    """The hex SHA-256 of ``values`` in order (see ``digest_update``)."""
    h = hashlib.sha256(prefix)
    for v in values:
        digest_update(h, v)
    return h.hexdigest()
