"""deform._fit's key-frame polish: PolishProblem's chain-rule Jacobian is scipy's
differencing of its residuals, and the batched Levenberg-Marquardt solver fits each
lock as well as scipy's least_squares fits that lock alone, never worse than its start."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize._numdiff import approx_derivative

from hairgraph.types import Colliders
from hairgraph_nodes.common.arc_length import resample_equal_arc
from hairgraph_nodes.common.cameras import make_camera
from hairgraph_nodes.deform._fit import INVISIBLE_MISFIT, HeadFrame, PolishProblem, levenberg_marquardt

CAM = make_camera([0.05, 0.0, 0.5], [0.0, -0.05, 0.0], [0.0, 1.0, 0.0], 30.0, 1280, 720)


def _problem(B=5, P=9, seed=3):
    rng = np.random.default_rng(seed)
    # locks hanging from a 0.1 m head, each with its own head pose (as key frames of several shots)
    roots = rng.normal(size=(B, 3))
    roots = 0.1 * roots / np.linalg.norm(roots, axis=1, keepdims=True)
    seg = np.cumsum(rng.normal(0.0, 0.3, (B, P - 1, 3)) + [0.0, -1.0, 0.2], axis=1)
    points = np.concatenate([roots[:, None], roots[:, None] + 0.012 * np.cumsum(seg / 3, axis=1)], axis=1)
    pose = np.tile(np.eye(4), (B, 1, 1))
    pose[:, :3, 3] = rng.normal(0.0, 0.005, (B, 3))
    head = Colliders(np.zeros((0, 0, 0), np.float32), np.zeros(3), 1.0, np.array([[0, 0, 0, 0, 0, 0, 0.1]]), ("head",))
    uv, _ = CAM.project(points)
    target = uv + rng.normal(0.0, 4.0, uv.shape)
    clear = np.full((B, P), 0.004)  # some points inside the clearance: the collision rows are live
    return PolishProblem(points, target, CAM, HeadFrame(pose, head), clear)


def test_the_jacobian_is_scipys_differencing_of_the_residuals():
    problem = _problem()
    B, n, L = problem.B, problem.n, problem.L
    assert (problem.residuals(np.zeros((B, n)))[:, 3 * L :] > 0).any()  # a lock inside the clearance
    rng = np.random.default_rng(0)
    # the start, a tiny turn (the series), poses along the way and far from the start
    for x in (np.zeros((B, n)), np.full((B, n), 1e-6), rng.normal(0.0, 0.2, (B, n)), rng.normal(0.0, 1.0, (B, n))):
        ours = problem.jacobian(x)
        assert ours.shape == (B, 4 * L, n)
        for b in range(B):
            lock = np.array([b])
            head = problem.frame.subset(lock)
            lock_residuals = lambda v, lock=lock, head=head: problem.residuals(v[None], lock, head)[0]  # noqa: E731
            theirs = approx_derivative(lock_residuals, x[b], method="3-point")
            scale = np.abs(theirs).max()
            assert scale > 0  # not an empty matrix matching an empty one
            # the image rows exactly (to differencing's own error); the clearance rows to
            # the 3D difference of the head's distance
            assert np.abs(ours[b, : 3 * L] - theirs[: 3 * L]).max() <= 1e-7 * scale
            assert np.abs(ours[b, 3 * L :] - theirs[3 * L :]).max() <= 2e-5 * scale
    assert np.abs(problem.jacobian(np.zeros((B, n)))[:, 3 * L :]).max() > 0  # the clearance rows are live


def test_a_batched_evaluation_gives_each_lock_its_own_rows():
    # the Jacobian relies on it: a lock's residual rows do not depend on the other rows of the call
    problem = _problem()
    B, n = problem.B, problem.n
    x = np.random.default_rng(1).normal(0.0, 0.2, (B, n))
    alone = problem.residuals(x)
    lock = np.array([3, 0, 3, 1, 4, 2])
    together = problem.residuals(x[lock], lock, problem.frame.subset(lock))
    assert np.array_equal(together, alone[lock])


def test_the_batched_solver_fits_each_lock_as_well_as_scipy_fits_it_alone():
    from scipy.optimize import least_squares

    # targets some pose of the same locks draws (the projection of turned segments, resampled
    # as strokes are), so each lock has a fit to find; no head in the way
    base = _problem(B=6, seed=5)
    B, n = base.B, base.n
    turned = base.pose(np.random.default_rng(2).normal(0.0, 0.15, (B, n)))
    uv, _ = CAM.project(turned)
    free = HeadFrame(np.tile(np.eye(4), (B, 1, 1)), None)
    problem = PolishProblem(base.pose(np.zeros((B, n))), resample_equal_arc(uv), CAM, free, np.zeros((B, n // 2 + 1)))
    x0 = np.zeros((B, n))
    start = (problem.residuals(x0) ** 2).sum(1)
    x, cost = levenberg_marquardt(problem, x0)
    assert np.allclose(cost, (problem.residuals(x) ** 2).sum(1))  # the cost it reports is x's
    assert np.all((cost < 1e-3 * start) | (cost <= INVISIBLE_MISFIT))
    for b in range(B):  # the same lock as a problem of its own, scipy's trust-region solver
        lock = np.array([b])
        head = problem.frame.subset(lock)
        sol = least_squares(
            lambda v, lock=lock, head=head: problem.residuals(v[None], lock, head)[0],
            np.zeros(n),
            jac=lambda v, lock=lock: problem.jacobian(v[None], lock)[0],
            method="trf",
            max_nfev=200,
            ftol=1e-12,
        )
        assert cost[b] <= max(1.05 * (2.0 * sol.cost), INVISIBLE_MISFIT), (b, cost[b], 2.0 * sol.cost)


@pytest.mark.parametrize("shorten", ["scale", "follow"])
def test_the_largest_reachable_fraction_is_the_bisections(shorten):
    """Of the image scale about the root ("scale") or of the stroke's length from the
    root ("follow"): the rounds of fans find what a plain bisection finds."""
    from hairgraph_nodes.deform._fit import build_along_rays, largest_reachable_fraction

    base = _problem(B=4, seed=7)
    points = base.pose(np.zeros((base.B, base.n)))
    uv, _ = CAM.project(points)
    target = uv[:, :1] + np.array([2.0, 2.5, 3.0, 1.6])[:, None, None] * (uv - uv[:, :1])  # longer than the locks
    free = HeadFrame(np.tile(np.eye(4), (base.B, 1, 1)), None)
    clear = np.zeros(points.shape[:2])
    width = 0.5**12
    ones = np.ones(base.B)

    def build(fraction):
        if shorten == "scale":
            return build_along_rays(points, target, CAM, free, clear, fraction)
        return build_along_rays(points, target, CAM, free, clear, ones, fraction)

    assert not build(ones)[1].any()
    lo, hi = np.full(base.B, 1e-3), np.ones(base.B)
    for _ in range(12):  # the plain bisection it replaces
        mid = 0.5 * (lo + hi)
        ok = build(mid)[1]
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    for guess in (lo * 1.001, np.full(base.B, 0.9)):  # a good guess and a poor one
        keep, fraction = largest_reachable_fraction(points, target, CAM, free, clear, guess, width, shorten=shorten)
        assert np.all(np.abs(fraction - lo) <= 2 * width), (fraction, lo)
        again = build(fraction)
        assert again[1].all()  # the fraction it gives is reached, and the construction is that fraction's
        assert np.array_equal(again[0], keep[0])
