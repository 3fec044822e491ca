"""The built-in heads' necks: a second closed part of each PLY, under the jaw and joined to
the head without a gap, the head part kept exactly as the layouts were styled on, the
neck mapped to plain skin, and fit_to_head's note rule measuring the head part only."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest
import trimesh

from hairgraph import EvalContext
from hairgraph.types import HeadMesh
from hairgraph_nodes.hair._layout import LAYOUTS
from hairgraph_nodes.hair._retarget import builtin_head_vertices
from hairgraph_nodes.hair.build_strands import BuildStrands
from hairgraph_nodes.mesh._face_texture import NECK_PATCH, SKIN, face_uv, head_part
from hairgraph_nodes.mesh._surface import closest_points, winding_numbers
from hairgraph_nodes.mesh.load_head import ASSETS, BUILTIN_HEADS, LoadHead, builtin_head_part

NAMES = ["builtin:head", "builtin:head2"]
LAYOUT_OF = {"builtin:head": "default.json", "builtin:head2": "second.json"}
# sha256 (first 16 hex digits) of the head part's float32 vertices and int64 faces as
# shipped before the neck: the layouts' roots, and the shipped graphs' results, sit on it
HEAD_PART_SHA = {"builtin:head": "ab95773392e2595b", "builtin:head2": "8c6bdacb5d8634a1"}


def load(name: str) -> HeadMesh:
    nt = LoadHead.__hairgraph_node__
    return LoadHead().compute(**{**nt.default_params(), "path": name}, ctx=EvalContext("head"))["head"]


def parts(name: str):
    """The PLY as trimesh reads it, split: (head vertices, head faces, neck vertices, neck faces)."""
    m = trimesh.load(str(ASSETS / BUILTIN_HEADS[name]), process=False)
    v, f = np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64)
    head = head_part(f, len(v))
    n = int(head.sum())
    assert head[:n].all() and not head[n:].any()  # the head's vertices first, then the neck's
    in_head = head[f[:, 0]]
    assert in_head[: in_head.sum()].all()  # and its faces first
    return v[:n], f[in_head], v[n:], f[~in_head] - n


@pytest.mark.parametrize("name", NAMES)
def test_two_closed_parts_the_head_unchanged(name):
    hv, hf, nv, nf = parts(name)
    for v, f in ((hv, hf), (nv, nf)):
        mesh = trimesh.Trimesh(v, f, process=False)
        assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
        assert mesh.body_count == 1
    digest = hashlib.sha256(np.ascontiguousarray(hv, np.float32).tobytes() + hf.tobytes()).hexdigest()[:16]
    assert digest == HEAD_PART_SHA[name]
    bv, bf = builtin_head_part(name)
    np.testing.assert_array_equal(bv, hv)
    np.testing.assert_array_equal(bf, hf)


@pytest.mark.parametrize("name", NAMES)
def test_the_neck_is_under_the_jaw_and_joined_to_it(name):
    hv, hf, nv, nf = parts(name)
    chin = hv[:, 1].min()
    assert nv[:, 1].min() < chin - 0.2  # down past the bottom of the shipped frames
    inside = winding_numbers(hv, hf, nv) > 0.5
    # The top 2 cm of the neck (its dome and first rings) are buried in the head: the
    # union has no gap at the jaw; below the chin the neck is outside the head.
    top = nv[:, 1] > nv[:, 1].max() - 0.02
    assert inside[top].all()
    assert not inside[nv[:, 1] < chin].any()
    assert inside.any() and not inside.all()
    # Under the head, not beside or in front of it, where the frames show it (down to
    # 12 cm under the chin; lower down the flare toward the shoulders widens it), and
    # about 40-45% of the head's width under the jaw.
    seen = nv[nv[:, 1] > chin - 0.12]
    assert np.abs(seen[:, 0].mean()) < 1e-6
    assert hv[:, 2].min() < seen[:, 2].min() and seen[:, 2].max() < hv[:, 2].max()
    assert np.ptp(seen[:, 0]) < 0.5 * np.ptp(hv[:, 0])
    width = np.ptp(hv[:, 0])
    for y in (chin - 0.005, chin - 0.04):
        ring = nv[np.abs(nv[:, 1] - y) < 0.0031]
        assert 0.39 <= np.ptp(ring[:, 0]) / width <= 0.46, (y, np.ptp(ring[:, 0]) / width)
    # The whole built-in, as mesh.load_head gives it: one watertight mesh of both parts.
    head = load(name)
    assert len(head.vertices) == len(hv) + len(nv)
    np.testing.assert_array_equal(head.vertices[: len(hv)], hv)
    np.testing.assert_array_equal(head.faces[: len(hf)], hf)
    mesh = head.to_trimesh()
    assert mesh.is_watertight and mesh.volume > 0 and mesh.body_count == 2


@pytest.mark.parametrize("name", NAMES)
def test_the_layouts_roots_stay_on_the_head_part(name):
    hv, hf, _, _ = parts(name)
    locks = json.loads((LAYOUTS / LAYOUT_OF[name]).read_text())["locks"]
    roots = np.array([lk["root"] for lk in locks], np.float64)
    _, d, _, _ = closest_points(hv, hf, roots)
    assert d.max() < 1e-3
    # ... and the whole mesh's nearest surface to each root is the head's (not the neck).
    head = load(name)
    _, d_all, face, _ = closest_points(head.vertices, head.faces, roots)
    np.testing.assert_allclose(d_all, d, atol=1e-9)
    assert (face < len(hf)).all()


@pytest.mark.parametrize("name", NAMES)
def test_the_neck_is_mapped_to_plain_skin(name):
    hv, _, nv, _ = parts(name)
    head = load(name)
    n = len(hv)
    # The face keeps its map exactly (from the head part's own bounding box).
    np.testing.assert_array_equal(head.uv[:n], face_uv(hv).astype(np.float32))
    u0, v0, side = NECK_PATCH
    uv = head.uv[n:].astype(np.float64)
    assert (uv >= np.array([u0, v0]) - 1e-6).all() and (uv <= np.array([u0, v0]) + side + 1e-6).all()
    # Every texel the bilinear filter reads in the patch is skin, as is the patch itself.
    h, w = head.texture.shape[:2]
    c0, c1 = int(np.floor(u0 * w)) - 1, int(np.ceil((u0 + side) * w)) + 1
    r0, r1 = int(np.floor((1 - v0 - side) * h)) - 1, int(np.ceil((1 - v0) * h)) + 1
    assert (head.texture[r0:r1, c0:c1] == SKIN).all()
    # The patch is clear of the face's disc, and of every head uv.
    centre_gap = np.linalg.norm(np.array([u0 + side, v0 + side]) - 0.5)
    assert centre_gap > np.linalg.norm(head.uv[:n] - 0.5, axis=1).max() + 0.05


def test_the_note_rule_measures_the_head_part_only():
    """fit_to_head on a 1.3 times larger, off-centre builtin:head without its neck (a user's
    head): the layout styled on builtin:head is scaled by exactly 1.3, as without a neck."""
    hv, hf = builtin_head_vertices("builtin:head")
    np.testing.assert_array_equal(hv, builtin_head_part("builtin:head")[0])
    assert np.ptp(hv[:, 1]) < 0.25 < np.ptp(load("builtin:head").vertices[:, 1])  # the neck is left out
    assert builtin_head_vertices("elsewhere") is None

    nt = BuildStrands.__hairgraph_node__

    def build(head):
        params = {**nt.default_params(), "fit_to_head": head.name == "big"}
        return BuildStrands().compute(head, **params, ctx=EvalContext("strands"))["model"]

    offset = np.array([0.05, -0.1, 0.02])
    big = build(HeadMesh(np.asarray(hv) * 1.3 + offset, np.asarray(hf), "big"))
    ref = build(HeadMesh(np.asarray(hv), np.asarray(hf), "builtin:head"))
    np.testing.assert_allclose(big.thickness, 1.3 * ref.thickness)
    assert np.abs(big.rest_points - (ref.rest_points * 1.3 + offset)).max() < 2e-3
