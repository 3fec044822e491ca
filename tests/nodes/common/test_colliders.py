"""The head collider and keep_outside: the grid's distance against the exact mesh distance,
user spheres and capsules, the clearance of a style, and the length-keeping projection."""

from __future__ import annotations

import igl
import numpy as np
import pytest
import trimesh

from hairgraph.errors import NodeInputError
from hairgraph.types import Colliders
from hairgraph_nodes.common.colliders import (
    build_colliders,
    clearance,
    closed_parts,
    inside_fraction,
    keep_outside,
    parse_user_colliders,
    pose_clearance,
)
from tests.conftest import ROOT

HEAD = trimesh.load(ROOT / "nodes" / "mesh" / "assets" / "head.ply", process=False)


@pytest.fixture(scope="module")
def head_colliders() -> Colliders:
    return build_colliders(HEAD.vertices, HEAD.faces, [], head=True)


def test_grid_distance_matches_the_mesh_near_the_surface(head_colliders):
    rng = np.random.default_rng(0)
    p = rng.normal(size=(4000, 3)) * 0.08
    v, f = np.asarray(HEAD.vertices, float), np.asarray(HEAD.faces, np.int64)
    # the head and its neck are two closed parts: the solid's distance is the least of
    # theirs (exact outside; inside, the surfaces hidden in the overlap do not count)
    exact = np.min([igl.signed_distance(p, v, pf)[0] for pf in closed_parts(v, f)], axis=0)
    d, n = head_colliders.sdf_distance(p)
    band = np.abs(exact) < 0.02  # where a lock can touch the head
    assert band.sum() > 200
    assert np.median(np.abs(d - exact)[band]) < 1e-4
    assert np.abs(d - exact)[band].max() < 1.5e-3  # 4 mm cells: sharp features cost about a millimetre
    assert np.all(np.sign(d[np.abs(exact) > 0.005]) == np.sign(exact[np.abs(exact) > 0.005]))
    assert np.allclose(np.linalg.norm(n, axis=-1), 1.0)
    far = head_colliders.sdf_distance(np.array([[3.0, 0.0, 0.0]]))[0]
    assert far[0] > 2.5  # outside the grid's box: still outside, roughly as far


def test_user_colliders_sphere_and_capsule():
    caps, names = parse_user_colliders(
        [
            {"kind": "sphere", "center": [0, 0, 0], "radius": 0.1, "name": "ball"},
            {"kind": "capsule", "a": [0, -1, 0], "b": [0, -2, 0], "radius": 0.2},
        ]
    )
    c = Colliders(np.zeros((0, 0, 0), np.float32), np.zeros(3), 1.0, caps, names)
    d, n = c.signed_distance(np.array([[0.3, 0, 0], [0, -1.5, 0.5], [0, -2.5, 0]]))
    assert np.allclose(d, [0.2, 0.3, 0.3])
    assert np.allclose(n, [[1, 0, 0], [0, 0, 1], [0, -1, 0]])
    assert names == ("ball", "capsule_1")


def test_the_distance_alone_is_signed_distances_own(head_colliders):
    # the fits' fast path (no normal, one flat gather) must be the same numbers, bit for
    # bit: inside and outside the head, off the grid's box, with user colliders
    caps, names = parse_user_colliders([{"kind": "sphere", "center": [0.0, -0.2, 0.0], "radius": 0.05}])
    both = Colliders(head_colliders.sdf, head_colliders.sdf_origin, head_colliders.sdf_cell, caps, names)
    rng = np.random.default_rng(4)
    p = np.concatenate([rng.normal(size=(3000, 3)) * 0.08, rng.normal(size=(200, 3)) * 2.0])
    for c in (head_colliders, both):
        assert np.array_equal(c.distance(p.reshape(-1, 5, 3)), c.signed_distance(p.reshape(-1, 5, 3))[0])
    assert (both.distance(p) < 0).any() and (both.distance(p) > 0.5).any()


@pytest.mark.parametrize(
    "bad, field",
    [
        ({"kind": "box", "radius": 1}, "kind"),
        ({"kind": "sphere", "center": [0, 0], "radius": 1}, "center"),
        ({"kind": "sphere", "center": [0, 0, 0], "radius": -1}, "radius"),
        ({"kind": "capsule", "a": [0, 0, 0], "b": [0, 0, float("nan")], "radius": 1}, "b"),
        ("sphere", "expected an object"),
    ],
)
def test_bad_user_colliders_are_refused_by_name(bad, field):
    with pytest.raises(NodeInputError, match=rf"colliders\[0\].*{field}|{field}"):
        parse_user_colliders([bad])


def test_keep_outside_keeps_lengths_and_leaves_outside_points_alone(head_colliders):
    # locks from the top of the head hanging straight down through it
    roots = np.array([[0.0, 0.1, 0.0], [0.05, 0.09, 0.02], [0.0, 0.03, 0.1]])
    L = 12
    pts = roots[:, None] + np.arange(L + 1)[None, :, None] * np.array([0.0, -0.02, 0.0])
    clear = np.full(pts.shape[:-1], 0.003)
    assert inside_fraction(pts, head_colliders) > 0.2
    out, moved = keep_outside(pts, head_colliders, clear)
    assert np.all(out[:, 0] == pts[:, 0])  # roots never move
    lengths = np.linalg.norm(np.diff(out, axis=1), axis=-1)
    assert np.abs(lengths / 0.02 - 1).max() < 1e-9
    d, _ = head_colliders.signed_distance(out[:, 1:])
    assert d.min() > 0.003 - 2e-4
    assert moved.any() and inside_fraction(out, head_colliders) == 0.0
    # already outside: bit for bit the same
    away = pts + np.array([0.0, 0.0, 0.5])
    out2, moved2 = keep_outside(away, head_colliders, clear)
    assert not moved2.any() and np.array_equal(out2, away)


def test_clearance_is_the_thickness_or_the_styles_own_gap(head_colliders):
    rest = np.array([[[0.0, 0.0, 0.2], [0.0, 0.0, 0.3]], [[0.0, 0.0, 0.095], [0.0, -0.02, 0.1]]])
    c = clearance(head_colliders, rest, np.array([0.004, 0.004]))
    assert np.allclose(c[0], 0.004)  # far from the head: the lock's thickness
    d, _ = head_colliders.signed_distance(rest[1])
    assert np.allclose(c[1], np.minimum(0.004, d))  # close to it: no more than the style keeps
    pc = pose_clearance(np.full((2, 4), 0.004))
    assert np.all(pc[:, [0, 2, 3]] == 0.001) and np.all(pc[:, 1] < 0)  # the first link may dip into the scalp


def test_a_pushed_point_moves_the_same_bits_alone_or_with_others(head_colliders):
    from hairgraph_nodes.common.colliders import push_onto_sphere

    rng = np.random.default_rng(8)
    parent = rng.normal(size=(40, 3))
    parent = 0.11 * parent / np.linalg.norm(parent, axis=1, keepdims=True)  # around the head
    p = parent * rng.uniform(0.6, 0.98, (40, 1))  # into it, by different depths
    length = np.linalg.norm(p - parent, axis=1)
    clear = np.full(40, 0.002)
    together = push_onto_sphere(p, parent, length, head_colliders, clear)
    for i in range(40):
        alone = push_onto_sphere(p[i : i + 1], parent[i : i + 1], length[i : i + 1], head_colliders, clear[i : i + 1])
        assert np.array_equal(alone[0], together[i]), i
    assert np.allclose(np.linalg.norm(together - parent, axis=1), length)
