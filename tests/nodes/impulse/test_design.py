"""impulse.design: explicit designs and the grid, with clear errors for bad ones."""

from __future__ import annotations

import numpy as np
import pytest

from hairgraph import NodeInputError
from hairgraph.types.motion import FORCE, HEAD_MOVE, WIND
from hairgraph_nodes.impulse.design import ImpulseDesign

DEFAULTS = ImpulseDesign.__hairgraph_node__.default_params()


def design(**params):
    return ImpulseDesign().compute(**{**DEFAULTS, **params})["impulses"]


def test_grid_spans_kinds_directions_strengths_regions_starts():
    d = design(
        grid_kinds=["wind", "force", "head_move"],
        grid_directions=8,
        grid_strengths=[0.5, 1.0],
        grid_regions=["uniform", "root", "middle", "tip"],
        grid_starts=[0.05, 0.2],
    )
    # wind and head moves: 8 x 2 x 1 x 2 each; forces: 8 x 2 x 4 x 2
    assert d.n_designs == 32 + 32 + 128
    assert len(set(d.names)) == d.n_designs
    assert np.allclose(np.linalg.norm(d.direction, axis=1), 1.0)
    wind = d.kind == WIND
    assert np.allclose(d.magnitude[wind & (d.start == 0.05)].max(), 3.0)
    heads = d.kind == HEAD_MOVE
    # a head move tips the head by strength x head_turn_deg, about a horizontal axis
    angles = np.degrees(np.linalg.norm(d.head_rotation[heads], axis=1))
    assert set(np.round(angles, 6)) == {12.5, 25.0}
    assert np.allclose(d.head_rotation[heads][:, 1], 0.0)
    assert np.all(d.head_rotation[~heads] == 0.0)


def test_region_profiles_weight_the_right_links():
    d = design(grid_kinds=["force"], grid_directions=1, grid_strengths=[1.0], grid_regions=["root", "middle", "tip"])
    root, middle, tip = d.weights
    assert np.argmax(root) == 0 and np.argmax(tip) == len(tip) - 1
    assert 0.3 < np.argmax(middle) / (len(middle) - 1) < 0.7
    assert np.all(d.kind == FORCE)


def test_explicit_designs_with_locks_and_profiles():
    d = design(
        grid_kinds=[],
        designs=[
            {
                "kind": "force",
                "direction": [0, 0, 2],
                "magnitude": 0.01,
                "region": "explicit",
                "weights": [0, 1],
                "locks": ["bang_l1"],
                "start": 0.0,
                "duration": 0.3,
            },
            {"kind": "head_move", "rotation_deg": [0, 30, 0], "translation": [0.01, 0, 0], "duration": 0.5},
        ],
    )
    assert d.n_designs == 2 and d.lock_ids == ("bang_l1",)
    assert d.lock_mask.tolist() == [[True], [False]] and d.all_locks.tolist() == [False, True]
    assert np.allclose(d.direction[0], [0, 0, 1]) and np.isclose(d.weights[0, -1], 1.0) and d.weights[0, 0] == 0
    assert np.allclose(np.degrees(d.head_rotation[1]), [0, 30, 0])


@pytest.mark.parametrize(
    "bad,match",
    [
        ({"kind": "tornado"}, "kind"),
        ({"direction": [0, 0, 0]}, "cannot be zero"),
        ({"direction": [1, 2]}, "3 finite numbers"),
        ({"magnitude": -1}, "outside"),
        ({"duration": 0}, "outside"),
        ({"region": "explicit"}, "at least 2 weights"),
        ({"colour": "red"}, "unknown field 'colour'"),
        ({"kind": "head_move", "rotation_deg": [0, 400, 0]}, "175 degrees"),
        ({"locks": "bang"}, "list of lock ids"),
    ],
)
def test_bad_designs_say_what_is_wrong(bad, match):
    with pytest.raises(NodeInputError, match=match):
        design(grid_kinds=[], designs=[bad])


def test_no_designs_at_all_is_an_error():
    with pytest.raises(NodeInputError, match="no designs"):
        design(grid_kinds=[])


def test_a_grid_too_large_is_refused_before_building_it():
    with pytest.raises(NodeInputError, match="1,000,000"):
        design(grid_directions=256, grid_strengths=[1.0] * 100, grid_starts=[0.0] * 100)


def test_same_parameters_same_designs():
    a, b = design(seed=3), design(seed=3)
    assert a.names == b.names and np.array_equal(a.seed, b.seed)
