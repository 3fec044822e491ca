"""Paper Eq. 1 and the fast search that applies it to every (unit, frame) candidate.

Eq. 1: the error of a candidate for a sketched lock is the mean over its L segments of
the absolute angle difference |wrap(theta_sketch - theta_db)|, wrapped to (-pi, pi],
and a candidate qualifies only if every one of those differences is below ``th``.

The search screens all N = S*F candidates on uint16 angle codes (2 pi / 65536 rad per
step): code subtraction wraps by itself, so the wrapped difference is min(d, -d) in
uint16, and the sums over segments run over contiguous rows of the (K, L, N) layout.
That gives each candidate's error to within 2 codes per segment; the few candidates
whose screened sum lies within that margin of the best are then re-scored exactly in
float64 from the projected points, so the winner and its error are exactly Eq. 1's.
Among candidates within a tolerance of that best error, the stillest may win instead
(``search``'s ``tie_tolerance``): see match.find.
"""

from __future__ import annotations

import numpy as np

from hairgraph.types.sketch import ANGLE_QUANTA, angle_codes, segment_angles, wrap_angle

CODES_PER_RAD = ANGLE_QUANTA / (2.0 * np.pi)
MARGIN = 2  # codes per segment: rounding of both angles (1) plus float32 noise, generously


def eq1(sketch_angles: np.ndarray, db_angles: np.ndarray, th: float) -> tuple[np.ndarray, np.ndarray]:
    """Paper Eq. 1, the plain definition.

    sketch_angles: (..., L) float, db_angles: (..., L) float (broadcast), radians
    returns: error (...) float64 mean |wrap(diff)|, and ok (...) bool, every |wrap(diff)| < th
    """
    d = np.abs(wrap_angle(np.asarray(sketch_angles, np.float64) - np.asarray(db_angles, np.float64)))
    return d.mean(axis=-1), np.all(d < th, axis=-1)


def screen(codes: np.ndarray, locks: np.ndarray, sketch_codes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Summed and largest code differences over the given locks' segments.

    codes: (K, L, N) uint16; locks: (J,) int; sketch_codes: (J, L) uint16
    returns: acc (N,) uint32 sum over J*L segments, mx (N,) uint16 largest difference
    """
    N = codes.shape[2]
    acc = np.zeros(N, np.uint32)
    mx = np.zeros(N, np.uint16)
    d = np.empty(N, np.uint16)
    e = np.empty(N, np.uint16)
    for j, k in enumerate(locks.tolist()):
        row = codes[k]
        for lnk in range(row.shape[0]):
            np.subtract(row[lnk], sketch_codes[j, lnk], out=d)  # wraps modulo 65536
            np.negative(d, out=e)
            np.minimum(d, e, out=d)  # |wrapped difference| in codes
            np.add(acc, d, out=acc)
            np.maximum(mx, d, out=mx)
    return acc, mx


def search(codes, exact_angles, locks, sketch_angles, th, *, hair_speed=None, tie_tolerance=0.0):
    """The Eq. 1 winner over all N candidates for the given sketched locks jointly.

    codes: (K, L, N) uint16; locks: (J,) int64 lock indices; sketch_angles: (J, L)
    float64; exact_angles(cands (C,) int64, locks) -> (C, J, L) float64 db angles;
    th: radians.
    hair_speed: (N,) float or None, each candidate's hair speed; tie_tolerance: radians.
        With both, the candidates under th whose Eq. 1 error is within tie_tolerance of
        the best (where none is under th: every candidate within it of the smallest
        error) are equally good, and the stillest of them wins (equal speeds: the
        smaller error, then the first).
    returns: (n, error, under_threshold): the winning candidate, its Eq. 1 error (mean
        over the J*L segments) and whether every segment is under th; with no candidate
        under th, the smallest-error candidate and False
    """
    J, L = sketch_angles.shape
    acc, mx = screen(codes, locks, angle_codes(sketch_angles))
    margin = MARGIN * J * L
    per_sum = J * L * CODES_PER_RAD

    def exact(cands):
        err, ok = eq1(sketch_angles[None], exact_angles(cands, locks), th)  # (C, J)
        return err.mean(axis=1), ok.all(axis=1)

    # integer work on the full candidate arrays (one pass each); floats only for the few
    limit = int(np.floor(th * CODES_PER_RAD)) + MARGIN  # exact |d| < th implies code |d| <= limit
    loose = mx <= min(limit, 65535)
    if loose.any():
        big = np.uint32(0xFFFFFFFF)
        a = np.where(loose, acc, big)
        bound = int(a.min()) + margin
        cands = np.flatnonzero(a <= bound)
        err, ok = exact(cands)
        if not ok.any():  # the screened best all fail the exact threshold: score every loose one
            cands = np.flatnonzero(loose)
            err, ok = exact(cands)
        if ok.any():
            w = int(np.flatnonzero(ok)[np.argmin(err[ok])])
            best_n, best_e = int(cands[w]), float(err[w])
            # anything exactly better has a screened sum below best_e * per_sum + margin
            new_bound = int(np.ceil(best_e * per_sum)) + margin
            if new_bound > bound:
                more = np.flatnonzero((a > bound) & (a <= new_bound))
                if len(more):
                    e2, ok2 = exact(more)
                    if ok2.any():
                        i2 = int(np.flatnonzero(ok2)[np.argmin(e2[ok2])])
                        if e2[i2] < best_e or (e2[i2] == best_e and more[i2] < best_n):
                            best_n, best_e = int(more[i2]), float(e2[i2])
            if hair_speed is not None and tie_tolerance > 0:
                best_n, best_e = _stillest_near(
                    a, exact, best_n, best_e, tie_tolerance, np.asarray(hair_speed), per_sum, margin
                )
            return best_n, best_e, True
    cands = np.flatnonzero(acc <= int(acc.min()) + margin)
    err, _ = exact(cands)
    w = int(np.argmin(err))
    best_n, best_e = int(cands[w]), float(err[w])
    if hair_speed is not None and tie_tolerance > 0:  # none under th: near-ties by error alone
        best_n, best_e = _stillest_near(
            acc, exact, best_n, best_e, tie_tolerance, np.asarray(hair_speed), per_sum, margin, under_th=False
        )
    return best_n, best_e, False


STILL_BATCH = 64  # candidates scored exactly at a time, stillest first


def _stillest_near(
    screened, exact, best_n, best_e, tolerance, speed, per_sum, margin, under_th: bool = True
) -> tuple[int, float]:
    """The stillest candidate under th (any candidate, when ``under_th`` is false: no
    candidate is under th) whose exact error is within ``tolerance`` of ``best_e``
    (equal speeds: the smaller error, then the first).

    screened: (N,) uint32 screened sums (those over th's code limit set to the maximum);
    speed: (N,) float. Every candidate exactly within the tolerance has a screened sum
    within the margin of (best_e + tolerance), as for the best itself; those are scored
    exactly stillest first, a batch at a time, until one qualifies, so a database of
    many near-ties costs a batch or two, not all of them.
    """

    def qualify(cands):  # -> exact errors and which are equally good
        err, ok = exact(cands)
        return err, (ok | (not under_th)) & (err <= best_e + tolerance)

    near = np.flatnonzero(screened <= int(np.ceil((best_e + tolerance) * per_sum)) + margin)
    order = near[np.lexsort((near, speed[near]))]
    for start in range(0, len(order), STILL_BATCH):
        batch = order[start : start + STILL_BATCH]
        err, good = qualify(batch)
        if not good.any():
            continue
        slowest = speed[batch[good]].min()
        rest = order[start + STILL_BATCH :]
        tied = rest[: int(np.searchsorted(speed[rest], slowest, side="right"))]  # same speed, further on
        if len(tied):
            e2, more = qualify(tied)
            batch, err, good = np.r_[batch, tied], np.r_[err, e2], np.r_[good, more]
        cand, cerr = batch[good], err[good]
        w = np.lexsort((cand, cerr, speed[cand]))[0]
        return int(cand[w]), float(cerr[w])
    return best_n, best_e  # not reached: the best is within its own tolerance


def exact_angles_from_uv(uv: np.ndarray):
    """An ``exact_angles`` callable over one key's uv (S, F, K, L+1, 2) float32: the
    candidates' segment angles after resampling at equal image arc length."""
    from ..common.arc_length import resample_equal_arc

    S, F, K, P, _ = uv.shape
    flat = uv.reshape(S * F, K, P, 2)

    def fn(cands, locks):
        return segment_angles(resample_equal_arc(flat[cands][:, locks].astype(np.float64)))

    return fn


def search_loop_reference(uv: np.ndarray, locks, sketch_angles, th):
    """The straightforward peer: a Python loop over units, Eq. 1 per unit (benchmark
    and test reference). Same result convention as ``search``."""
    S, F = uv.shape[:2]
    best = (None, np.inf, False)
    from ..common.arc_length import resample_equal_arc

    for s in range(S):
        ang = segment_angles(resample_equal_arc(uv[s][:, locks].astype(np.float64)))  # (F, J, L)
        err, ok = eq1(sketch_angles[None], ang, th)
        e, o = err.mean(axis=1), ok.all(axis=1)
        for f in range(F):
            cand = (s * F + f, float(e[f]), bool(o[f]))
            if (cand[2], -cand[1]) > (best[2], -best[1]):
                best = cand
    return best
