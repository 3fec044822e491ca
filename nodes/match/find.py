"""The ``match.find`` node: paper Eq. 1, each key frame's best database unit and frame.

For each key frame and each sketched lock, every (unit, frame) of the database is
scored by Eq. 1: the mean absolute difference between the sketch's and the projected
centerline's segment angles, root to tip, wrapped to (-pi, pi], where every difference
must be under the threshold ``th``; the smallest error wins. ``per_lock`` (default)
chooses for each sketched lock on its own; ``joint`` chooses one (unit, frame) for all
of a key's sketched locks, scored over all their segments. A lock the key's sketch
does not draw takes the choice of its nearest sketched lock (by root position). Where
no candidate is under ``th``, the smallest-error one is still chosen, flagged
(``under_threshold`` false) and warned about; every choice goes into ``report.json``.
With ``strict`` that case is refused instead: a ``NodeInputError`` naming the key frame,
the lock, the best error found and ``th``.

Beyond the paper, near-ties go to the stillest frame: a sketch says nothing of the locks
it leaves out, and those take the chosen frame's shape and motion. Eq. 1's best alone
is often a frame in a gust that happens to hold the drawn locks a hair closer, with the
rest of the hair blown about: head_turn's first key frame draws three bangs at rest,
and its best frame (Eq. 1 error 0.082 rad) had every other lock 41 mm from rest, where
frames 0.009 rad worse hold all the hair at rest. So every candidate under ``th``
within ``tie_tolerance`` of the best error counts as equally good (where none is under
``th``: every candidate within it of the smallest error), and the one whose
hair moves least (``Projection.hair_speed``; in the world, since the shot replays the
unit's head motion around its key frame) is chosen. The
deform still bends the drawn locks onto their strokes; 0 gives the paper's choice.
"""

from __future__ import annotations

import numpy as np

from hairgraph import In, NodeInputError, Out, Param, node
from hairgraph.types.sketch import ANGLE_QUANTA, MatchResult, Projection, Sketches, angle_codes

from ._eq1 import exact_angles_from_uv, search


def match_all(
    projection: Projection, sketches: Sketches, th: float, mode: str, progress=None, tie_tolerance: float = 0.0
) -> MatchResult:
    """Eq. 1 choices for every key and lock (see the node's doc). Arrays (M, K).
    tie_tolerance: radians; with the projection's hair speeds, the stillest candidate
    within it of the best error wins (0: the best)."""
    M = sketches.n_keys
    K = len(projection.lock_ids)
    F = projection.frames_per_unit
    seq = np.zeros((M, K), np.int64)
    frm = np.zeros((M, K), np.int64)
    err = np.full((M, K), np.nan)
    under = np.zeros((M, K), bool)
    sketched = np.zeros((M, K), bool)
    follows = np.zeros((M, K), np.int64)
    S = projection.uv.shape[1]
    unit_err = np.full((M, S, K), np.nan, np.float32)
    speed = None if projection.hair_speed is None else np.asarray(projection.hair_speed).reshape(-1)
    still = {"hair_speed": speed, "tie_tolerance": float(tie_tolerance)}
    for m, sk in enumerate(sketches.sketches):
        codes = projection.codes[m]
        exact = exact_angles_from_uv(projection.uv[m])
        ang = sk.angles()  # (J, L)
        idx = sk.lock_index
        if mode == "joint":
            n, e, ok = search(codes, exact, idx, ang, th, **still)
            picks = [(n, e, ok)] * len(idx)
        else:
            picks = []
            for j in range(len(idx)):
                picks.append(search(codes, exact, idx[j : j + 1], ang[j : j + 1], th, **still))
                if progress is not None:
                    progress((m + (j + 1) / len(idx)) / M)
        unit_err[m][:, idx] = unit_errors(codes, idx, ang, F).T
        for j, k in enumerate(idx.tolist()):
            n, e, ok = picks[j]
            seq[m, k], frm[m, k], err[m, k], under[m, k] = n // F, n % F, e, ok
            sketched[m, k] = True
            follows[m, k] = k
        # unsketched locks: the nearest sketched lock's choice
        d = np.linalg.norm(projection.roots[:, None, :] - projection.roots[None, idx, :], axis=2)  # (K, J)
        near = idx[np.argmin(d, axis=1)]
        free = ~sketched[m]
        follows[m, free] = near[free]
        seq[m, free] = seq[m, near[free]]
        frm[m, free] = frm[m, near[free]]
        err[m, free] = err[m, near[free]]
        under[m, free] = under[m, near[free]]
        if progress is not None:
            progress((m + 1) / M)
    return MatchResult(
        key_frames=projection.key_frames.copy(),
        sequence=seq,
        frame=frm,
        error=err,
        under_threshold=under,
        sketched=sketched,
        follows=follows,
        lock_ids=tuple(projection.lock_ids),
        th=float(th),
        mode=mode,
        unit_errors=unit_err,
    )


def unit_errors(codes: np.ndarray, locks: np.ndarray, sketch_angles: np.ndarray, frames_per_unit: int) -> np.ndarray:
    """Each database unit's best Eq. 1 error for each sketched lock on its own, for the
    editor's match-error plot (from the 16-bit angle codes: within 1e-4 rad of exact).

    codes: (K, L, S*F) uint16; locks: (J,) int; sketch_angles: (J, L) float64 rad
    returns: (J, S) float32, the smallest mean |angle difference| over each unit's frames
    """
    d = codes[locks] - angle_codes(sketch_angles)[:, :, None]  # (J, L, N), wraps modulo 65536
    d = np.minimum(d, -d)
    total = d.sum(axis=1, dtype=np.uint32)  # (J, N)
    J, L = sketch_angles.shape
    per_unit = total.reshape(J, -1, frames_per_unit).min(axis=2)
    return (per_unit / (L * ANGLE_QUANTA / (2.0 * np.pi))).astype(np.float32)


@node(
    "match.find",
    version=4,
    category="Match",
    # a graph saved before the tie-break keeps Eq. 1's best, as it was computed then
    migrations={2: lambda p: {**p, "strict": False}, 3: lambda p: {**p, "tie_tolerance": 0.0}},
)
class MatchFind:
    """Paper Eq. 1: each key frame's (unit, frame) per sketched lock, or jointly.

    Output MatchResult arrays: sequence, frame (M, K) int64; error (M, K) float64 rad;
    under_threshold, sketched (M, K) bool; follows (M, K) int64.
    """

    projection = In(Projection, doc="the database in each key camera (match.project)")
    sketches = In(Sketches, doc="the key sketches")
    th = Param(0.6, min=1e-3, max=3.1416, unit="rad", doc="every segment's angle difference must be below this")
    mode = Param("per_lock", choices=("per_lock", "joint"), doc="match each sketched lock alone, or all jointly")
    strict = Param(
        False,
        doc="refuse a sketched lock that no database frame matches within th (false: use the closest, flagged)",
    )
    tie_tolerance = Param(
        0.01,
        min=0.0,
        max=0.5,
        unit="rad",
        doc="frames within this of the best Eq. 1 error are equally good; the stillest wins (0: the best)",
    )
    matches = Out(MatchResult, doc="the chosen unit and frame per key frame and lock")

    def compute(self, projection, sketches, *, th, mode, strict=False, tie_tolerance=0.01, ctx):
        if not np.array_equal(projection.key_frames, sketches.frames):
            raise NodeInputError("projection: made from other sketches (key frames differ); wire the same sketch.load")
        if tuple(projection.lock_ids) != tuple(sketches.lock_ids):
            raise NodeInputError("sketches: another hair model than the projected database's")
        if projection.codes.shape[2] != sketches.n_links:
            raise NodeInputError(
                f"sketches: {sketches.n_links} segments per lock, the database {projection.codes.shape[2]}"
            )
        res = match_all(
            projection, sketches, th, mode, progress=lambda f: ctx.progress(f, "Eq. 1"), tie_tolerance=tie_tolerance
        )
        if strict:
            rejected = np.argwhere(res.sketched & ~res.under_threshold)  # (n, 2) key index, lock, row-major
            if len(rejected):
                m, k = rejected[0].tolist()
                more = f" (and {len(rejected) - 1} more key frame/lock pairs)" if len(rejected) > 1 else ""
                raise NodeInputError(
                    f"key frame {int(res.key_frames[m])}, lock {res.lock_ids[k]}: no database frame has every "
                    f"segment within th={th:g} rad; the best error found is {float(res.error[m, k]):.4f} rad "
                    f"(strict){more}"
                )
        for m, kf in enumerate(res.key_frames.tolist()):
            bad = [res.lock_ids[k] for k in np.flatnonzero(res.sketched[m] & ~res.under_threshold[m])]
            if bad:
                ctx.warn(
                    f"key frame {kf}: no database frame has every segment within th={th:g} rad for "
                    f"{', '.join(bad)}; the closest is used (flagged in the report)"
                )
        return {"matches": res}
