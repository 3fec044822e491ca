"""Match scenes for the matching tests: a synthetic database, and key sketches made by projecting
known frames of it into a key camera with a few pixels of noise."""

import numpy as np

from hairgraph import EvalContext
from hairgraph.types.sketch import Sketch, Sketches
from hairgraph_nodes.common.arc_length import resample_polyline
from hairgraph_nodes.common.cameras import make_camera
from hairgraph_nodes.match.project import MatchProject

CTX = EvalContext("match")


CAM = make_camera([0.0, -0.05, 0.7], [0.0, -0.05, 0.0], [0.0, 1.0, 0.0], 22.0, 1280, 720)


def sketch_from_db(db, s, f, locks, frame, rng, noise_px, n_points):
    uv, _ = CAM.project(np.asarray(db.points[s, f], np.float64))
    L = db.points.shape[3] - 1
    pts = []
    for k in locks:
        t = np.linspace(0, L, n_points)
        dense = np.stack([np.interp(t, np.arange(L + 1), uv[k, :, i]) for i in range(2)], 1)
        dense[1:] += rng.normal(0.0, noise_px, dense[1:].shape)
        pts.append(resample_polyline(dense, L))
    return Sketch(
        frame=frame,
        camera=CAM,
        lock_ids=tuple(db.lock_ids[k] for k in locks),
        lock_index=np.asarray(locks, np.int64),
        points=np.stack(pts),
        raw=tuple(pts),
    )


def make_scene(db, locks_a, locks_b, noise_px):
    return make_scene_at(db, [(23, 3), (42, 0)], locks_a, locks_b, noise_px)


def make_scene_at(db, truth, locks_a, locks_b, noise_px):
    rng = np.random.default_rng(0)
    sks = [
        sketch_from_db(db, *truth[0], locks_a, 10, rng, noise_px, 23),
        sketch_from_db(db, *truth[1], locks_b, 50, rng, noise_px, 31),
    ]
    sk = Sketches(tuple(sks), db.lock_ids, 16)
    return sk, MatchProject().compute(db, sk, ctx=CTX)["projection"]
