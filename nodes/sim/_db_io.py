"""The motion database on disk: a compact, pickle-free ``.hgdb`` file (a zip of .npy arrays).

The paper keeps its database under 5 MB. Storing the float32 arrays as they are would
take about 30 times that, so this module owns a lossy but bounded encoding, chosen so
that matching (which only looks at centerline segment angles) is unchanged:

- centerline points become each link's unit direction in head space, octahedral-encoded
  on a 12-bit grid (worst direction error about 0.1 degree, far below any sketch's error)
  and delta-coded along each unit's frames, plus the link lengths once per lock and the
  root, which moves rigidly with the head pose; points are rebuilt root to tip, so every
  segment keeps its length to float32 precision;
- velocities and boundary points (used for blending and drawing, not for matching) are
  int8 with one scale per database, delta-coded along frames; the boundary is stored as
  its offset from the centerline point in a frame carried along the chain by parallel
  transport, where it changes slowly;
- head poses and the designs are stored as they are (small);
- the colliders the units were simulated against and the clearances, when the database has
  them: the capsules and clearances as they are; the head's distance grid (about 0.9 MB as
  float32, more than the rest of a small database) on every other node (twice the cell: the
  trilinear error on a head's curvature is ~0.1 mm at 8 mm cells), clamped 1 cm outside (no
  lock's clearance reaches that far) and quantized to 0.2 mm, delta-coded along z: ~6 kB.
  A file without them (written before contact existed) loads with both None.

``save_motion_db`` writes atomically; ``load_motion_db`` validates every array's shape
and refuses a file that is not one of ours with a ``ValueError`` naming it.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np

from hairgraph.cache import atomic_write_bytes
from hairgraph.types import Colliders, ImpulseDesigns, MotionDB

FORMAT = "hgdb"
VERSION = 1
_DIR_SCALE = 32767.0
_SDF_STEP = 2e-4  # m, the stored head grid's quantum
_SDF_CLAMP = 0.01  # m outside, where the stored grid saturates


def oct_encode(u: np.ndarray) -> np.ndarray:
    """Unit vectors to octahedral coordinates. u: (..., 3) float -> (..., 2) int16."""
    u = np.asarray(u, dtype=np.float64)
    p = u[..., :2] / np.maximum(np.abs(u).sum(axis=-1, keepdims=True), 1e-30)
    neg = u[..., 2] < 0
    folded = (1.0 - np.abs(p[..., ::-1])) * np.where(p >= 0, 1.0, -1.0)
    p = np.where(neg[..., None], folded, p)
    return np.round(np.clip(p, -1, 1) * _DIR_SCALE).astype(np.int16)


def oct_decode(e: np.ndarray) -> np.ndarray:
    """Octahedral coordinates to unit vectors. e: (..., 2) int16 -> (..., 3) float64."""
    p = e.astype(np.float64) / _DIR_SCALE
    z = 1.0 - np.abs(p).sum(axis=-1)
    t = np.clip(-z, 0.0, None)
    xy = p - np.where(p >= 0, t[..., None], -t[..., None])
    v = np.concatenate([xy, z[..., None]], axis=-1)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _delta(a: np.ndarray, axis: int) -> np.ndarray:
    """Frame-to-frame differences (wrapping integer arithmetic: exactly invertible)."""
    first = np.zeros_like(np.take(a, [0], axis=axis))
    return np.diff(a, axis=axis, prepend=first)


def _undelta(a: np.ndarray, axis: int) -> np.ndarray:
    return np.cumsum(a, axis=axis, dtype=a.dtype)


def _q8(a: np.ndarray) -> tuple[np.ndarray, float]:
    scale = float(np.abs(a).max()) / 127.0 or 1.0
    return np.round(a / scale).astype(np.int8), scale


def transported_frames(dirs: np.ndarray, reference: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two normals per link, carried root to tip by minimal rotations (parallel transport).

    dirs: (..., K, L, 3) float64 unit link directions, head space
    reference: (K, 3) float64, a vector per lock not parallel to its root link
    returns n1, n2: (..., K, L, 3) float64, with (dirs, n1, n2) orthonormal
    """
    L = dirs.shape[-2]
    r = np.broadcast_to(reference, dirs[..., 0, :].shape)
    n1 = np.empty_like(dirs)
    for j in range(L):
        d = dirs[..., j, :]
        if j > 0:  # rotate r by the rotation taking the previous direction onto this one
            a = dirs[..., j - 1, :]
            k = np.cross(a, d)
            c = (a * d).sum(-1, keepdims=True)
            r = r * c + np.cross(k, r) + k * (k * r).sum(-1, keepdims=True) / np.maximum(1.0 + c, 1e-12)
        r = r - (r * d).sum(-1, keepdims=True) * d
        r = r / np.linalg.norm(r, axis=-1, keepdims=True)
        n1[..., j, :] = r
    return n1, np.cross(dirs, n1)


def rotate(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R applied to every vector of v. R: (S, F, 3, 3), v: (S, F, ..., 3) -> like v.
    (One batched matmul: several times faster than the equivalent einsum.)"""
    S, F = R.shape[:2]
    flat = v.reshape(S, F, -1, 3)
    return np.matmul(flat, np.swapaxes(R, -1, -2)).reshape(v.shape)


def _reference_vectors(dirs: np.ndarray) -> np.ndarray:
    """(K, 3): per lock, the head axis least aligned with its average root link."""
    mean_root = dirs[..., 0, :].reshape(-1, dirs.shape[-3], 3).mean(axis=0)
    return np.eye(3)[np.argmin(np.abs(mean_root), axis=-1)]


def _point_frames(dirs: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """(..., K, L+1, 3, 3): for point j the frame (d, n1, n2) of link min(j, L-1), as rows."""
    n1, n2 = transported_frames(dirs, reference)
    frames = np.stack([dirs, n1, n2], axis=-2)
    return np.concatenate([frames, frames[..., -1:, :, :]], axis=-3)


# The direction grid: 12 bits per octahedral coordinate, a worst error near 0.1 degree
# where a sketch's own error is tens of degrees.
_DIR_BITS_DROP = 4


def encode_motion_db(db: MotionDB) -> dict[str, np.ndarray]:
    pts = np.asarray(db.points, dtype=np.float64)  # (S, F, K, L+1, 3)
    S, F, K, L1, _ = pts.shape
    pose = np.asarray(db.head_pose, dtype=np.float64)  # (S, F, 4, 4)
    rot_t = np.swapaxes(pose[..., :3, :3], -1, -2)  # world -> head
    seg = np.diff(pts, axis=3)
    lengths = np.linalg.norm(seg, axis=-1)  # (S, F, K, L)
    link_lengths = np.median(lengths.reshape(S * F, K, L1 - 1), axis=0)  # (K, L)
    # Directions in head space, so that a head move adds nothing to encode.
    dirs = rotate(rot_t, seg / np.maximum(lengths[..., None], 1e-30))
    enc = np.right_shift(oct_encode(dirs), _DIR_BITS_DROP)
    dirs_q = oct_decode(np.left_shift(enc, _DIR_BITS_DROP))  # what the decoder will see
    roots = rotate(rot_t, pts[:, :, :, 0] - pose[:, :, None, :3, 3])
    root0 = roots.reshape(S * F, K, 3).mean(axis=0)  # the roots are fixed to the head
    vel, vscale = _q8(rotate(rot_t, np.asarray(db.velocities, dtype=np.float64)))
    # Boundary offsets in frames carried along each decoded chain: nearly constant in time
    # (a boundary line follows its centerline through a spring), so their deltas are tiny.
    reference = _reference_vectors(dirs_q)
    frames = _point_frames(dirs_q, reference)  # (S, F, K, L+1, 3, 3)
    boff_world = np.asarray(db.boundary, dtype=np.float64) - pts[..., None, :]
    boff_head = rotate(rot_t, boff_world)
    boff, bscale = _q8(np.matmul(boff_head, np.swapaxes(frames, -1, -2)))
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "lock_ids": list(db.lock_ids),
        "fps": db.fps,
        "precision": db.precision,
        "velocity_scale": vscale,
        "boundary_scale": bscale,
        "root_error_m": float(np.abs(roots - root0).max()),
        "design_names": list(db.designs.names),
        "design_lock_ids": list(db.designs.lock_ids),
    }
    arrays = {
        "meta": np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8),
        "directions": _delta(enc, axis=1),
        "link_lengths": link_lengths,
        "roots": root0,
        "reference": reference,
        "velocities": _delta(vel, axis=1),
        "boundary": _delta(boff, axis=1),
        "head_pose": np.asarray(db.head_pose, dtype=np.float32),
        "unit_design": np.asarray(db.unit_design, dtype=np.int32),
        "unit_start_frame": np.asarray(db.unit_start_frame, dtype=np.int32),
    }
    for f in ImpulseDesigns.__dataclass_fields__:
        if f not in ("names", "lock_ids"):
            arrays[f"design.{f}"] = np.asarray(getattr(db.designs, f))
    col = getattr(db, "colliders", None)
    if col is not None:
        meta["collider_names"] = list(col.names)
        sdf = np.asarray(col.sdf, dtype=np.float64)
        stride = 2 if sdf.ndim == 3 and min(sdf.shape) >= 3 else 1
        sub = sdf[::stride, ::stride, ::stride]
        q = np.round(np.minimum(sub, _SDF_CLAMP) / _SDF_STEP)
        meta["sdf_step"] = _SDF_STEP
        arrays["colliders.sdf"] = _delta(q.astype(np.int16), axis=2) if sub.size else q.astype(np.int16)
        arrays["colliders.sdf_origin"] = np.asarray(col.sdf_origin, dtype=np.float64)
        arrays["colliders.sdf_cell"] = np.asarray([col.sdf_cell * stride], dtype=np.float64)
        arrays["colliders.capsules"] = np.asarray(col.capsules, dtype=np.float64).reshape(-1, 7)
        arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    if getattr(db, "clearance", None) is not None:
        arrays["clearance"] = np.asarray(db.clearance, dtype=np.float64)
    return arrays


def _decode_colliders(arrays: dict[str, np.ndarray], meta: dict, K: int, L: int):
    """The optional colliders and clearance members. -> (Colliders or None, (K, L+1) or None)."""
    colliders = clearance = None
    if "colliders.sdf" in arrays:
        q = arrays["colliders.sdf"]
        q = _undelta(q, axis=2) if q.size else q
        sdf = (q.astype(np.float64) * float(meta["sdf_step"])).astype(np.float32)
        origin = arrays["colliders.sdf_origin"].astype(np.float64)
        cell = arrays["colliders.sdf_cell"].astype(np.float64)
        caps = arrays["colliders.capsules"].astype(np.float64)
        names = tuple(str(n) for n in meta.get("collider_names", []))
        if sdf.ndim != 3 or origin.shape != (3,) or cell.shape != (1,) or caps.ndim != 2 or caps.shape[1] != 7:
            raise ValueError("collider arrays have the wrong shapes")
        if len(names) != caps.shape[0]:
            raise ValueError("collider names disagree with the capsules")
        colliders = Colliders(sdf, origin, float(cell[0]), caps, names)
    if "clearance" in arrays:
        clearance = arrays["clearance"].astype(np.float64)
        if clearance.shape != (K, L + 1):
            raise ValueError("clearance shape disagrees with the arrays")
    return colliders, clearance


def decode_motion_db(arrays: dict[str, np.ndarray], name: str = "motion database") -> MotionDB:
    try:
        meta = json.loads(bytes(arrays["meta"]).decode())
        if meta.get("format") != FORMAT:
            raise ValueError("not a motion database")
        if meta.get("version") != VERSION:
            raise ValueError(f"database version {meta.get('version')} is not {VERSION}")
        enc = _undelta(arrays["directions"], axis=1)
        dirs = oct_decode(np.left_shift(enc, _DIR_BITS_DROP))  # (S, F, K, L, 3)
        S, F, K, L, _ = dirs.shape
        lengths = arrays["link_lengths"].astype(np.float64)
        pose = arrays["head_pose"].astype(np.float64)
        roots = arrays["roots"].astype(np.float64)
        if lengths.shape != (K, L) or pose.shape != (S, F, 4, 4) or roots.shape != (K, 3):
            raise ValueError("array shapes disagree")
        rot = pose[..., :3, :3]
        local = np.concatenate(
            [
                np.broadcast_to(roots[:, None], (S, F, K, 1, 3)),
                roots[:, None] + np.cumsum(dirs * lengths[..., None], axis=3),
            ],
            axis=3,
        )
        pts = rotate(rot, local) + pose[:, :, None, None, :3, 3]
        vel = _undelta(arrays["velocities"], axis=1).astype(np.float64) * meta["velocity_scale"]
        vel = rotate(rot, vel)
        frames = _point_frames(dirs, arrays["reference"].astype(np.float64))
        boff = _undelta(arrays["boundary"], axis=1).astype(np.float64) * meta["boundary_scale"]
        if vel.shape != pts.shape or boff.shape != (S, F, K, L + 1, 2, 3):
            raise ValueError("array shapes disagree")
        boff = rotate(rot, np.matmul(boff, frames))
        dfields = {
            f: arrays[f"design.{f}"] for f in ImpulseDesigns.__dataclass_fields__ if f not in ("names", "lock_ids")
        }
        designs = ImpulseDesigns(names=tuple(meta["design_names"]), lock_ids=tuple(meta["design_lock_ids"]), **dfields)
        if len(meta["lock_ids"]) != K or arrays["unit_design"].shape != (S,):
            raise ValueError("lock ids or units disagree with the arrays")
        colliders, clearance = _decode_colliders(arrays, meta, K, L)
        return MotionDB(
            points=pts.astype(np.float32),
            velocities=vel.astype(np.float32),
            boundary=(pts[..., None, :] + boff).astype(np.float32),
            head_pose=arrays["head_pose"],
            unit_design=arrays["unit_design"],
            unit_start_frame=arrays["unit_start_frame"],
            lock_ids=tuple(meta["lock_ids"]),
            fps=float(meta["fps"]),
            precision=str(meta["precision"]),
            designs=designs,
            colliders=colliders,
            clearance=clearance,
        )
    except (KeyError, ValueError, TypeError, json.JSONDecodeError) as e:
        raise ValueError(f"{name}: not a readable motion database ({e})") from None


MAX_MEMBER_BYTES = 8 << 30  # a file claiming more than this is refused before reading


def save_motion_db(db: MotionDB, path: str | Path) -> int:
    """Write ``db`` to ``path`` atomically (a zip of .npy members, LZMA-compressed:
    a third smaller than numpy's deflate on these arrays); returns the size in bytes."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_LZMA) as zf:
        for key, arr in encode_motion_db(db).items():
            with zf.open(f"{key}.npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.ascontiguousarray(arr), allow_pickle=False)
    path = Path(path)
    atomic_write_bytes(path, buf.getvalue())
    return path.stat().st_size


def load_motion_db(path: str | Path) -> MotionDB:
    """Read a database written by ``save_motion_db``; ValueError naming the file if it is not one."""
    arrays = {}
    try:
        with zipfile.ZipFile(path) as zf:
            for info in zf.infolist():
                if not info.filename.endswith(".npy") or info.file_size > MAX_MEMBER_BYTES:
                    raise ValueError(f"unexpected member {info.filename[:60]!r}")
                with zf.open(info) as f:
                    arrays[info.filename[:-4]] = np.lib.format.read_array(f, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        raise ValueError(f"{path}: not a readable motion database ({e})") from None
    return decode_motion_db(arrays, str(path))
