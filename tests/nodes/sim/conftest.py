"""Fixtures for the simulation tests."""

from __future__ import annotations

import pytest

from tests.support.sim_fixtures import designs, simulate


@pytest.fixture(scope="session")
def db(hair):
    imp = designs(
        [
            {"kind": "wind", "direction": [1, 0, 0.3], "magnitude": 4.0},
            {"kind": "force", "direction": [0, 0, 1], "magnitude": 3e-3, "region": "tip"},
            {"kind": "head_move", "rotation_deg": [0, 35, 0], "duration": 0.3},
        ]
    )
    return simulate(hair, imp, duration=1.0)
