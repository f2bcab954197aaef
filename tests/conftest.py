"""Shared fixtures: small worlds built once per session."""

import os
import tempfile

import pytest

os.environ.setdefault("AUTORL_NAV_CACHE", os.path.join(tempfile.gettempdir(), "autorl_nav_test_cache"))

from autorl_nav.env.world_cache import get_world  # noqa: E402
from autorl_nav.sim.grid import WorldConfig  # noqa: E402
from autorl_nav.sim.procedural import empty_room, generate_office  # noqa: E402

ROOM_CFG = WorldConfig(path_min_m=5.0, path_max_m=10.0, n_paths=16)


@pytest.fixture(scope="session")
def room_map():
    """A closed 12 x 12 m empty room."""
    return empty_room(12.0, 12.0)


@pytest.fixture(scope="session")
def room_world(room_map):
    """World of the empty room."""
    return get_world(room_map, ROOM_CFG)


@pytest.fixture(scope="session")
def office_world():
    """World of a small procedural office."""
    return get_world(generate_office(24.0, 16.0, seed=3), WorldConfig(n_paths=16))
