"""Data on wires: the ``@wire`` dataclass decorator and its safe binary codec.

Values that travel between nodes are small frozen dataclasses over numpy arrays. This
module owns turning such a value (or a dict/list/tuple/scalar tree of them) into bytes
for the disk cache and back, without pickle: arrays go into an ``.npz`` with
``allow_pickle=False`` and the structure into a JSON header that names each dataclass
by its registered wire name. Decoding looks names up in the table of registered wire
types and never imports anything, so a cache file cannot run code. It also estimates a
value's size for the in-memory cache's byte budget.
"""

from __future__ import annotations

import dataclasses
import io
import json
import zipfile
from typing import Any

import numpy as np

WIRE_TYPES: dict[str, type] = {}
COMPRESS_BYTES = 1 << 20  # uint8 arrays this large are compressed in the cache
ZSTD_LEVEL = 3  # Zstandard's own default


def wire(cls=None, *, name: str | None = None):
    """Make ``cls`` a frozen dataclass that can travel on wires and live in the cache."""

    def wrap(c):
        dc = dataclasses.dataclass(frozen=True, eq=False)(c)
        wire_name = name or f"{c.__module__}.{c.__qualname__}"
        dc.__wire_name__ = wire_name
        WIRE_TYPES[wire_name] = dc
        return dc

    return wrap(cls) if cls is not None else wrap


class CodecError(ValueError):
    """The bytes are not a value this codec wrote (or a type it no longer knows)."""


def encode(value: Any) -> bytes:
    arrays: dict[str, np.ndarray] = {}

    def enc(v):
        if isinstance(v, np.ndarray):
            if v.dtype == object:
                raise CodecError("object arrays cannot be cached")
            key = f"a{len(arrays)}"
            if v.dtype == np.uint8 and v.nbytes >= COMPRESS_BYTES:
                arrays[key] = _zstd_pack(v)
                return {"$z": key, "s": list(v.shape)}
            arrays[key] = v
            return {"$a": key}
        if isinstance(v, np.generic):
            return enc(v.item())
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            wname = getattr(type(v), "__wire_name__", None)
            if wname is None:
                raise CodecError(f"{type(v).__name__} is not a @wire type")
            return {"$w": wname, "f": {f.name: enc(getattr(v, f.name)) for f in dataclasses.fields(v)}}
        if isinstance(v, tuple):
            return {"$t": [enc(x) for x in v]}
        if isinstance(v, list):
            return [enc(x) for x in v]
        if isinstance(v, dict):
            if not all(isinstance(k, str) for k in v):
                raise CodecError("only dicts with string keys can be cached")
            return {"$d": {k: enc(x) for k, x in v.items()}}
        if v is None or isinstance(v, (bool, int, float, str)):
            if isinstance(v, float) and v != v:
                return {"$nan": 1}
            if isinstance(v, float) and v in (float("inf"), float("-inf")):
                return {"$inf": 1 if v > 0 else -1}
            return v
        raise CodecError(f"cannot cache a value of type {type(v).__name__}")

    header = json.dumps(enc(value), separators=(",", ":")).encode()
    buf = io.BytesIO()
    # The .npz layout np.load reads (one .npy per array in a zip), written by hand so that
    # only large 8-bit arrays are compressed: rendered images, flat cel colours, which
    # Zstandard packs sixty-fold. Each goes in as its Zstandard frame, a uint8 array of
    # its own, with the array's shape in the header ("$z"). Zstandard, not the zip's own
    # deflate: a 1280x720 drawing takes 1.2 ms instead of 16 ms at deflate's default
    # level for the same size (a CLI re-run stores every new drawing). Float arrays
    # barely compress and are stored as they are.
    with zipfile.ZipFile(buf, "w", allowZip64=True) as zf:
        for name, arr in (("__header__", np.frombuffer(header, dtype=np.uint8)), *arrays.items()):
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(arr), allow_pickle=False)
    return buf.getvalue()


def _zstd_pack(arr: np.ndarray) -> np.ndarray:
    """(any shape) uint8 -> (N,) uint8, the array's bytes as one Zstandard frame."""
    import imagecodecs

    return np.frombuffer(imagecodecs.zstd_encode(np.ascontiguousarray(arr), level=ZSTD_LEVEL), dtype=np.uint8)


def _zstd_unpack(packed: np.ndarray, shape) -> np.ndarray:
    """``_zstd_pack``'s inverse into a fresh, writable array of ``shape`` (a list of
    ints); CodecError when the frame does not hold exactly that many bytes."""
    try:
        import imagecodecs

        shape = tuple(int(n) for n in shape)
        if any(n < 0 for n in shape):
            raise ValueError(f"negative shape {shape}")
        out = np.empty(shape, dtype=np.uint8)
        # decoded straight into the array: never more bytes than the shape holds
        got = imagecodecs.zstd_decode(np.ascontiguousarray(packed, dtype=np.uint8), out=out.reshape(-1))
    except Exception as e:  # no Zstandard here, a damaged frame, a bad shape: all "not ours"
        raise CodecError(f"unreadable compressed array: {e}") from None
    if len(got) != out.size:
        raise CodecError(f"compressed array: {len(got)} bytes for the shape {shape}")
    return out


def decode(data: bytes) -> Any:
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            header = json.loads(bytes(npz["__header__"]).decode())
            arrays = {k: npz[k] for k in npz.files if k != "__header__"}
    except CodecError:
        raise
    except Exception as e:  # zip, npy or json damage: all mean "not ours"
        raise CodecError(f"unreadable cache value: {e}") from None

    def dec(v):
        if isinstance(v, list):
            return [dec(x) for x in v]
        if isinstance(v, dict):
            if "$a" in v:
                return arrays[v["$a"]]
            if "$z" in v:
                return _zstd_unpack(arrays[v["$z"]], v["s"])
            if "$w" in v:
                cls = WIRE_TYPES.get(v["$w"])
                if cls is None:
                    raise CodecError(f"unknown wire type {v['$w']!r}")
                return cls(**{k: dec(x) for k, x in v["f"].items()})
            if "$t" in v:
                return tuple(dec(x) for x in v["$t"])
            if "$d" in v:
                return {k: dec(x) for k, x in v["$d"].items()}
            if "$nan" in v:
                return float("nan")
            if "$inf" in v:
                return float("inf") * v["$inf"]
            raise CodecError("malformed cache header")
        return v

    try:
        return dec(header)
    except (KeyError, TypeError) as e:
        raise CodecError(f"malformed cache value: {e}") from None


def nbytes(value: Any, _depth: int = 0) -> int:
    """Approximate memory held by ``value`` (arrays dominate; the rest is a guess)."""
    if _depth > 64:
        return 64
    if isinstance(value, np.ndarray):
        return int(value.nbytes) + 112
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return 64 + sum(nbytes(getattr(value, f.name), _depth + 1) for f in dataclasses.fields(value))
    if isinstance(value, (list, tuple)):
        return 56 + sum(nbytes(v, _depth + 1) for v in value)
    if isinstance(value, dict):
        return 64 + sum(nbytes(v, _depth + 1) + len(k) for k, v in value.items())
    if isinstance(value, (str, bytes)):
        return 49 + len(value)
    return 32
