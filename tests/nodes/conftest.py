"""Fixtures for the node tests."""

from __future__ import annotations

import pytest

from tests.support.sim_fixtures import small_hair


@pytest.fixture(scope="session")
def hair():
    """HairModel: the default hairstyle with 6 links per lock (fast to simulate)."""
    return small_hair()
