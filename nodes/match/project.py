"""The ``match.project`` node: the motion database projected into every key camera.

For each key sketch's camera, every centerline point of every unit, frame and lock is
projected (pinhole, pixels from the top left, v down), vectorised over the whole
database; the segment angles are kept as uint16 codes in a segment-major layout that
``match.find`` screens quickly. Points behind a camera are counted and warned about.
Each database frame's hair speed goes with them: the matcher prefers the stillest of
equally good frames.
"""

from __future__ import annotations

import numpy as np

from hairgraph import In, NodeInputError, Out, node
from hairgraph.types import MotionDB
from hairgraph.types.animation import CameraError
from hairgraph.types.sketch import Projection, Sketches

from ..common.digest import digest
from ._project import hair_speeds, project_database


@node("match.project", version=2, category="Match")
class MatchProject:
    """Project the database's centerlines into each key camera.

    Output arrays: uv (M, S, F, K, L+1, 2) float32 pixels; codes (M, K, L, S*F) uint16;
    hair_speed (S, F) float32, m/s, each frame's mean hair speed (world space).
    """

    db = In(MotionDB, doc="the motion database: S units x F frames x K locks")
    sketches = In(Sketches, doc="the key sketches, whose cameras are projected through")
    projection = Out(Projection, doc="the database in every key camera's image plane")

    def compute(self, db, sketches, *, ctx):
        if sketches.n_keys == 0:
            raise NodeInputError("sketches: no key sketches")
        if tuple(sketches.lock_ids) != tuple(db.lock_ids):
            raise NodeInputError("sketches: the sketches were loaded against another hair model than the database's")
        L = db.points.shape[3] - 1
        if sketches.n_links != L:
            raise NodeInputError(f"sketches: resampled to {sketches.n_links} segments, the database has {L}")
        M = sketches.n_keys
        S, F, K = db.points.shape[:3]
        uv = np.empty((M, S, F, K, L + 1, 2), np.float32)
        codes = np.empty((M, K, L, S * F), np.uint16)
        behind = np.zeros(M, np.int64)
        # Each key camera's projection is a piece of its own, kept in memory only (making
        # it again is cheaper than storing it): an edit of a stroke, which leaves the key
        # cameras as they were, projects nothing again.
        points_digest = digest(np.asarray(db.points), prefix=b"project-db|")
        for m, sk in enumerate(sketches.sketches):
            try:
                sk.camera.basis(where=f"sketch {sk.source} camera")
            except CameraError as e:
                raise NodeInputError(str(e)) from None
            d = digest(points_digest, sk.camera, prefix=b"project-key|")
            piece = ctx.lookup_piece(d)
            if piece is None:
                piece = project_database(
                    db.points,
                    sk.camera,
                    progress=lambda f, m=m, kf=sk.frame: ctx.progress((m + f) / M, f"key frame {kf}"),
                )
                ctx.store_piece(d, piece, disk=False)
            uv[m], codes[m], behind[m] = piece
            if behind[m]:
                ctx.warn(f"key frame {sk.frame}: {behind[m]} database points lie behind the camera")
        roots = np.asarray(db.points[0, 0, :, 0], np.float64)
        speed_key = digest(points_digest, float(db.fps), prefix=b"speed|")
        speeds = ctx.lookup_piece(speed_key)
        if speeds is None:
            speeds = hair_speeds(db.points, db.fps)
            ctx.store_piece(speed_key, speeds, disk=False)
        return {
            "projection": Projection(
                key_frames=sketches.frames,
                cameras=tuple(s.camera for s in sketches.sketches),
                uv=uv,
                codes=codes,
                behind=behind,
                roots=roots,
                lock_ids=tuple(db.lock_ids),
                hair_speed=speeds,
            )
        }
