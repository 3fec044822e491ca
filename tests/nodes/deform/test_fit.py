"""deform._fit.PolishProblem: its batched Jacobian is scipy's own sparse forward differencing,
bit for bit, so the key-frame fit takes scipy's path at a tenth of the cost."""

from __future__ import annotations

import numpy as np
from scipy.optimize._numdiff import approx_derivative
from scipy.sparse import block_diag

from hairgraph.types import Colliders
from hairgraph_nodes.common.cameras import make_camera
from hairgraph_nodes.deform._fit import HeadFrame, PolishProblem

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


def test_the_jacobian_is_scipys_sparse_differencing_bit_for_bit():
    problem = _problem()
    B, n, m = problem.B, problem.n, 4 * problem.L
    fun = lambda x: problem.residuals(x.reshape(B, n)).ravel()  # noqa: E731
    sparsity = block_diag([np.ones((m, n))] * B)
    assert (problem.residuals(np.zeros((B, n)))[:, 3 * problem.L :] > 0).any()  # a lock inside the clearance
    rng = np.random.default_rng(0)
    for x in (np.zeros(B * n), rng.normal(0.0, 0.2, B * n)):  # the start, and a pose along the way
        ours = problem.jacobian(x)
        theirs = approx_derivative(fun, x, method="2-point", f0=fun(x), sparsity=sparsity)
        assert ours.shape == theirs.shape == (B * m, B * n)
        assert np.array_equal(ours.toarray(), theirs.toarray())
        assert np.abs(ours.toarray()).max() > 0  # not an empty matrix matching an empty one


def test_a_batched_evaluation_gives_each_lock_its_own_rows():
    # the Jacobian relies on it: a lock's residual rows do not depend on the other rows of the call
    problem = _problem()
    B, n = problem.B, problem.n
    x = np.random.default_rng(1).normal(0.0, 0.2, (B, n))
    alone = problem.residuals(x)
    lock = np.array([3, 0, 3, 1, 4, 2])
    together = problem.residuals(x[lock], lock, problem.frame.subset(lock))
    assert np.array_equal(together, alone[lock])
