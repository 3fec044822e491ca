"""Quality measures of a finished hair animation, independent of how it was made.

This module owns three measures that check the shot against what the paper promises,
using only the wire types (``Animation``, ``HeadMesh``, ``Sketches``, a rendered image)
and outside references (libigl's exact signed distance, the pinhole projection the
whole project shares, the sketch format's pixel conventions), never the simulation,
matching or deformation code they judge:

- ``inside_stats``: how much hair passes through the head (centerline points in head
  space, exact signed distance to the head mesh);
- ``sketch_fit``: how close each key frame lands on its sketch (pixels, and paper Eq. 1);
- ``stroke_coverage``: whether the rendered key frame actually shows hair along each
  drawn stroke (nearest-palette classification of the toon image);
- ``motion_jolts``: how hard the hair changes speed from frame to frame, at the key
  frames above all, where a unit held at its end makes the hair stop dead or start at
  full speed (second differences of the centerline points in head space).

``tools/quality_report.py`` runs them over the shipped graphs; ``tests/
test_quality_measures.py`` checks them on synthetic data with known answers.
"""

from __future__ import annotations

import numpy as np

from hairgraph.types.sketch import segment_angles, wrap_angle

# -- hair through the head ------------------------------------------------------------


def head_space_points(animation) -> np.ndarray:
    """(T, K, L+1, 3) float64: the centerline points in head space (the inverse of each
    frame's ``head_pose`` applied, a general 4x4 inverse, not assumed rigid)."""
    pts = np.asarray(animation.points, dtype=np.float64)
    inv = np.linalg.inv(np.asarray(animation.head_pose, dtype=np.float64))  # (T, 4, 4)
    return np.einsum("tab,tkjb->tkja", inv[:, :3, :3], pts) + inv[:, None, None, :3, 3]


def signed_distance(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Exact distance to the mesh surface with the fast-winding-number sign (libigl).

    The size is the distance to libigl's exact closest point on the mesh: with the
    fast-winding-number sign type the value libigl returns is itself only close to
    it (about 0.1 % off), so only its sign is used (robust on meshes that are not
    quite closed).

    points: (N, 3) float; vertices: (V, 3) float; faces: (F, 3) int
    returns: (N,) float64, same units as the mesh, negative inside
    """
    import igl

    P = np.ascontiguousarray(points, dtype=np.float64)
    if len(P) == 0:
        return np.zeros(0)
    V = np.ascontiguousarray(vertices, dtype=np.float64)
    F = np.ascontiguousarray(faces, dtype=np.int64)
    res = igl.signed_distance(P, V, F, sign_type=igl.SIGNED_DISTANCE_TYPE_FAST_WINDING_NUMBER)
    sign = np.where(np.asarray(res[0], dtype=np.float64) < 0, -1.0, 1.0)
    return sign * np.linalg.norm(P - np.asarray(res[2], dtype=np.float64), axis=1)


def inside_stats(animation, head, *, skip_points: int = 2, tolerance_mm: float = 1.0) -> dict:
    """How much of the hair is inside the head.

    animation: ``Animation`` (points (T, K, L+1, 3) world, head_pose (T, 4, 4));
    head: ``HeadMesh`` (vertices (V, 3) metres, faces (F, 3), head space).
    Centerline points from index ``skip_points`` on are measured (the root and the
    first joint sit on the scalp by construction). A point counts as inside when it is
    more than ``tolerance_mm`` below the surface.

    returns: {"inside_fraction": inside points / measured points,
              "frames_fraction": frames with any inside point / T,
              "max_depth_mm": the deepest point below the surface (0 if none is below),
              "inside_frames": the frame numbers with an inside point (list of int),
              "n_points": measured points}
    """
    hp = head_space_points(animation)[:, :, skip_points:]  # (T, K, P, 3)
    T = hp.shape[0]
    sd = signed_distance(hp.reshape(-1, 3), head.vertices, head.faces).reshape(hp.shape[:3])
    depth_mm = -sd * 1000.0
    inside = depth_mm > tolerance_mm
    per_frame = inside.reshape(T, -1).any(axis=1)
    return {
        "inside_fraction": float(inside.mean()) if inside.size else 0.0,
        "frames_fraction": float(per_frame.mean()) if T else 0.0,
        "max_depth_mm": float(max(depth_mm.max(), 0.0)) if depth_mm.size else 0.0,
        "inside_frames": np.flatnonzero(per_frame).tolist(),
        "n_points": int(inside.size),
    }


# -- key frames on the sketches --------------------------------------------------------


def resample_equal_arc(polyline: np.ndarray, n_points: int) -> np.ndarray:
    """(P, 2) float polyline -> (n_points, 2) float64 at equal arc length, ends kept.

    A polyline of zero length gives n_points copies of its first point.
    """
    p = np.asarray(polyline, dtype=np.float64)
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return np.repeat(p[:1], n_points, axis=0)
    keep = np.concatenate([[True], seg > 0])  # repeated points would make np.interp ambiguous
    s, p = s[keep], p[keep]
    t = np.linspace(0.0, s[-1], n_points)
    return np.stack([np.interp(t, s, p[:, 0]), np.interp(t, s, p[:, 1])], axis=1)


def eq1_error(a: np.ndarray, b: np.ndarray) -> float:
    """Paper Eq. 1 between two (P, 2) pixel polylines: the mean absolute wrapped
    difference of their segment angles (rad)."""
    return float(np.mean(np.abs(wrap_angle(segment_angles(a) - segment_angles(b)))))


def sketch_fit(animation, sketches, cameras=None) -> dict:
    """How close the animation lands on each key sketch.

    animation: ``Animation``; sketches: ``Sketches`` (points (J, L+1, 2) px, frame,
    camera, lock_index each); cameras: optional, one ``Camera`` per sketch (default:
    each sketch's own camera).
    At each sketch's key frame, each sketched lock's centerline (L+1 world points) is
    projected with the camera (``Camera.project``), resampled to the sketch's point
    count at equal image arc length, and compared with the sketch's points.

    returns: {"rows": [{"key_frame", "lock", "px", "px_root", "eq1", "behind"}],
              "mean_px", "mean_px_root", "mean_eq1", "max_px"} where px is the mean
              distance (pixels) between corresponding points, px_root the same with the
              stroke translated so its first point sits on the projected root, eq1 the
              Eq. 1 error (rad) and behind the projected points behind the camera.
    """
    rows = []
    pts = np.asarray(animation.points, dtype=np.float64)
    for m, sk in enumerate(sketches.sketches):
        cam = sk.camera if cameras is None else cameras[m]
        f = int(sk.frame)
        for j, k in enumerate(np.asarray(sk.lock_index).tolist()):
            target = np.asarray(sk.points[j], dtype=np.float64)
            uv, depth = cam.project(pts[f, k])
            proj = resample_equal_arc(uv, len(target))
            aligned = target - target[0] + proj[0]
            rows.append(
                {
                    "key_frame": f,
                    "lock": sk.lock_ids[j],
                    "px": float(np.linalg.norm(proj - target, axis=1).mean()),
                    "px_root": float(np.linalg.norm(proj - aligned, axis=1).mean()),
                    "eq1": eq1_error(target, proj),
                    "behind": int(np.count_nonzero(depth <= 0)),
                }
            )

    def agg(name, fn):
        return float(fn([r[name] for r in rows])) if rows else float("nan")

    return {
        "rows": rows,
        "mean_px": agg("px", np.mean),
        "mean_px_root": agg("px_root", np.mean),
        "mean_eq1": agg("eq1", np.mean),
        "max_px": agg("px", np.max),
    }


# -- hair drawn along the strokes ------------------------------------------------------


def toon_palette(params: dict) -> tuple[np.ndarray, np.ndarray]:
    """The colours ``render.toon`` paints, split into hair and not hair.

    params: the toon node's parameters (hair_color, hair_shadow, hair_highlight,
    outline_color, skin_color, skin_shadow, background; float RGB in [0, 1]); missing
    ones take the node's defaults. The deep (third band) shadows are the shadow colours
    times 0.72, as the renderer makes them; the scalp is painted in the hair shadow.
    returns: hair (5, 3) uint8 (lit, shadow, deep shadow, highlight, outline) and
        other (4, 3) uint8 (skin lit, skin shadow, deep skin shadow, background)
    """
    d = {
        "hair_color": [0.55, 0.33, 0.22],
        "hair_shadow": [0.35, 0.19, 0.15],
        "hair_highlight": [0.86, 0.64, 0.47],
        "outline_color": [0.0, 0.0, 0.0],
        "skin_color": [1.0, 0.88, 0.78],
        "skin_shadow": [0.92, 0.68, 0.6],
        "background": [0.86, 0.92, 0.98],
        **{k: v for k, v in params.items() if v is not None},
    }

    def rgb(c):
        return np.clip(np.round(np.asarray(c, dtype=np.float64) * 255.0), 0, 255)

    hair = [rgb(d["hair_color"]), rgb(d["hair_shadow"]), rgb(np.asarray(d["hair_shadow"]) * 0.72)]
    hair += [rgb(d["hair_highlight"]), rgb(d["outline_color"])]
    other = [rgb(d["skin_color"]), rgb(d["skin_shadow"]), rgb(np.asarray(d["skin_shadow"]) * 0.72)]
    other += [rgb(d["background"])]
    return np.stack(hair).astype(np.uint8), np.stack(other).astype(np.uint8)


def hair_mask(image: np.ndarray, hair: np.ndarray, other: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 image -> (H, W) bool, the pixels whose nearest palette colour
    (Euclidean in RGB) is a hair colour or the outline.

    Nearest-colour classification is robust to what the renderer does between flat
    colours: the box-filtered (anti-aliased) edges are blends of two neighbours and go
    to whichever they are closest to, and a colour drift of a few levels changes nothing.
    """
    img = np.asarray(image)[..., :3].astype(np.int64)
    packed = (img[..., 0] << 16) | (img[..., 1] << 8) | img[..., 2]
    colours, where = np.unique(packed.ravel(), return_inverse=True)  # classify each colour once
    rgb = np.stack([colours >> 16, (colours >> 8) & 255, colours & 255], axis=1)  # (U, 3)
    pal = np.concatenate([hair, other]).astype(np.int64)  # (C, 3)
    d2 = ((rgb[:, None, :] - pal[None]) ** 2).sum(-1)  # (U, C)
    return (np.argmin(d2, axis=1) < len(hair))[where].reshape(packed.shape)


def dilate(mask: np.ndarray, radius: int = 1) -> np.ndarray:
    """(H, W) bool -> (H, W) bool: true where any pixel within ``radius`` (a square,
    Chebyshev distance) is true."""
    if radius <= 0:
        return mask.copy()
    H, W = mask.shape
    pad = np.pad(mask, radius)
    out = np.zeros_like(mask)
    for dy in range(2 * radius + 1):
        for dx in range(2 * radius + 1):
            out |= pad[dy : dy + H, dx : dx + W]
    return out


def stroke_samples(polyline: np.ndarray, *, spacing: float = 1.0, skip_fraction: float = 0.2) -> np.ndarray:
    """(P, 2) float pixels -> (N, 2) float64 points along it ``spacing`` apart by arc
    length, starting after its first ``skip_fraction`` of arc length (the root end,
    where a stroke starts on the scalp and the head may cover it)."""
    p = np.asarray(polyline, dtype=np.float64)
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if len(p) < 2 or s[-1] <= 0:
        return p[:1].copy()
    keep = np.concatenate([[True], seg > 0])
    s, p = s[keep], p[keep]
    t = np.arange(skip_fraction * s[-1], s[-1] + 1e-9, spacing)
    return np.stack([np.interp(t, s, p[:, 0]), np.interp(t, s, p[:, 1])], axis=1)


def stroke_coverage(
    image,
    sketch,
    hair_colours: np.ndarray,
    other_colours: np.ndarray,
    *,
    tolerance_px: int = 1,
    skip_fraction: float = 0.2,
) -> dict:
    """Whether the rendered key frame shows hair along each of the sketch's strokes.

    image: (H, W, 3) uint8 (or a PNG path), the key frame as rendered; sketch:
    ``Sketch`` (raw strokes in pixels of a camera.width x camera.height image: scaled
    to the image's size if it differs); hair_colours, other_colours: ``toon_palette``.
    Each raw stroke is sampled 1 image pixel apart past its first fifth (by arc length);
    a sample is covered when its pixel (pixel (floor(u), floor(v)): centres at
    half-integers) or a neighbour within ``tolerance_px`` is classified hair or outline
    (``hair_mask``). Samples outside the image are not covered.

    returns: {"per_stroke": [fraction per stroke], "locks": the sketch's lock ids,
              "min": the worst stroke, "mean": over strokes, "n_samples": [per stroke]}
    """
    if isinstance(image, (str, bytes)) or hasattr(image, "__fspath__"):
        import imageio.v3 as iio

        image = np.asarray(iio.imread(image))
    img = np.asarray(image)
    H, W = img.shape[:2]
    covered = dilate(hair_mask(img, hair_colours, other_colours), tolerance_px)
    scale = np.array([W / float(sketch.camera.width), H / float(sketch.camera.height)])
    fractions, counts = [], []
    for stroke in sketch.raw:
        pts = stroke_samples(np.asarray(stroke, dtype=np.float64) * scale, skip_fraction=skip_fraction)
        ij = np.floor(pts).astype(np.int64)
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < W) & (ij[:, 1] >= 0) & (ij[:, 1] < H)
        hit = np.zeros(len(ij), dtype=bool)
        hit[inside] = covered[ij[inside, 1], ij[inside, 0]]
        fractions.append(float(hit.mean()) if len(hit) else 0.0)
        counts.append(int(len(hit)))
    return {
        "per_stroke": fractions,
        "locks": list(sketch.lock_ids),
        "min": float(min(fractions)) if fractions else float("nan"),
        "mean": float(np.mean(fractions)) if fractions else float("nan"),
        "n_samples": counts,
    }


def key_frames_shown(animation, key_frames) -> dict:
    """Whether each key frame shows its own drawing: {"shown": [bool per key],
    "odd_keys": the odd key frames, "odd_shown": all odd keys shown (True if none)}."""
    drawing = np.asarray(animation.drawing)
    keys = [int(k) for k in key_frames]
    shown = [bool(drawing[k] == k) for k in keys]
    odd = [k for k in keys if k % 2]
    return {"shown": shown, "odd_keys": odd, "odd_shown": all(s for k, s in zip(keys, shown) if k % 2)}


# -- jolts ---------------------------------------------------------------------------


def motion_jolts(animation, key_frames) -> dict:
    """The hair's change of velocity from frame to frame, in head space (the head's own
    motion is not the hair's): per frame t the largest |p(t+1) - 2 p(t) + p(t-1)| over
    every centerline point, in mm per frame^2.

    returns: {"per_frame": (T,) float64 (0 at the first and last frame), "median_mm",
    "max_mm", "max_frame", "keys_max_mm": the largest at a key frame (inside the shot),
    "keys_max_frame"}
    """
    pts = head_space_points(animation)
    acc = np.linalg.norm(np.diff(pts, 2, axis=0), axis=-1).max(axis=(1, 2)) * 1e3  # (T-2,)
    per_frame = np.concatenate([[0.0], acc, [0.0]])
    keys = [int(k) for k in key_frames if 0 < int(k) < len(per_frame) - 1]
    key_t = max(keys, key=lambda k: per_frame[k]) if keys else -1
    return {
        "per_frame": per_frame,
        "median_mm": float(np.median(acc)) if len(acc) else 0.0,
        "max_mm": float(acc.max()) if len(acc) else 0.0,
        "max_frame": int(acc.argmax()) + 1 if len(acc) else -1,
        "keys_max_mm": float(per_frame[key_t]) if keys else 0.0,
        "keys_max_frame": key_t,
    }
