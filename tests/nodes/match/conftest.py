"""Fixtures for the matching tests."""

import pytest

from hairgraph_nodes.match._synthetic import synthetic_db
from tests.support.match_scenes import make_scene


@pytest.fixture(scope="module")
def setup():
    db = synthetic_db(60, 5, 6, 16, seed=5)
    sk, proj = make_scene(db, [1, 2, 3], [2, 3], 2.0)
    return db, sk, proj, [(23, 3), (42, 0)]
