"""Tests for autorl_nav.sim.procedural: determinism, connectivity, closed walls, sizes, argument checks."""

import numpy as np
import pytest
from scipy import ndimage

from autorl_nav.sim.maps import OccupancyMap
from autorl_nav.sim.procedural import empty_room, generate_office

SIZES = [(30.0, 20.0), (20.0, 40.0), (12.0, 6.0), (50.0, 40.0)]  # wide, tall, single-loaded, many corridors


def n_components(free: np.ndarray) -> int:
    """Number of 4-connected components of a (H, W) bool free mask."""
    return ndimage.label(free)[1]


def test_deterministic_per_seed():
    a, b = generate_office(seed=3), generate_office(seed=3)
    assert np.array_equal(a.occupied, b.occupied) and a.name == b.name


def test_different_seeds_differ():
    grids = [generate_office(seed=s).occupied for s in range(6)]
    assert all(not np.array_equal(grids[i], grids[j]) for i in range(6) for j in range(i + 1, 6))


@pytest.mark.parametrize("width_m, height_m", SIZES)
@pytest.mark.parametrize("seed", range(4))
def test_free_space_connected_and_closed(width_m, height_m, seed):
    m = generate_office(width_m, height_m, seed=seed)
    assert n_components(~m.occupied) == 1
    assert m.occupied[0].all() and m.occupied[-1].all() and m.occupied[:, 0].all() and m.occupied[:, -1].all()
    assert 0.75 < 1.0 - m.occupied.mean() < 0.95


@pytest.mark.parametrize("seed", range(3))
def test_connected_for_a_robot_narrower_than_a_door(seed):
    m = generate_office(seed=seed, furniture_per_room=(3, 3))
    r = int(round(0.4 / m.resolution))  # robot radius 0.4 m < half the 1 m door
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    reachable = ndimage.binary_erosion(~m.occupied, structure=xx**2 + yy**2 <= r**2)
    assert n_components(reachable) == 1


@pytest.mark.parametrize("width_m, height_m", SIZES)
def test_sizes_respected(width_m, height_m):
    m = generate_office(width_m, height_m, seed=1, resolution=0.1)
    assert isinstance(m, OccupancyMap) and m.occupied.dtype == bool
    assert m.shape == (round(height_m / 0.1), round(width_m / 0.1))
    assert m.width_m == pytest.approx(width_m) and m.height_m == pytest.approx(height_m)
    assert m.resolution == 0.1 and m.origin == (0.0, 0.0, 0.0)


def test_furniture_takes_space():
    bare = generate_office(seed=2, furniture_per_room=(0, 0))
    furnished = generate_office(seed=2, furniture_per_room=(3, 3))
    assert furnished.occupied.sum() > bare.occupied.sum()
    assert n_components(~bare.occupied) == 1 and n_components(~furnished.occupied) == 1


def test_closing_the_doors_splits_the_floor_into_rooms():
    m = generate_office(seed=0, furniture_per_room=(0, 0))
    doors_closed = ndimage.binary_dilation(m.occupied, iterations=11)  # shuts 1 m doors, not 2 m corridors
    assert n_components(~doors_closed) >= 10


@pytest.mark.parametrize("kwargs, arg", [
    ({"width_m": 30.0, "height_m": 4.0}, "height_m"),
    ({"width_m": 4.0, "height_m": 30.0}, "width_m"),
    ({"width_m": -1.0}, "width_m"),
    ({"resolution": 0.0}, "resolution"),
    ({"corridor_width_m": float("nan")}, "corridor_width_m"),
    ({"wall_thickness_m": -0.1}, "wall_thickness_m"),
    ({"door_width_m": 0.0}, "door_width_m"),
    ({"min_room_m": 0.8}, "min_room_m"),
    ({"furniture_per_room": (3, 1)}, "furniture_per_room"),
    ({"furniture_per_room": (-1, 2)}, "furniture_per_room"),
    ({"furniture_per_room": 2}, "furniture_per_room"),
])
def test_generate_office_rejects_bad_arguments(kwargs, arg):
    with pytest.raises(ValueError, match=arg):
        generate_office(**kwargs)


def test_empty_room():
    m = empty_room(4.0, 3.0, resolution=0.05, wall_thickness_m=0.15)
    assert m.shape == (60, 80) and m.origin == (0.0, 0.0, 0.0)
    assert m.occupied[:3].all() and m.occupied[-3:].all() and m.occupied[:, :3].all() and m.occupied[:, -3:].all()
    assert (~m.occupied).sum() == (60 - 6) * (80 - 6) and n_components(~m.occupied) == 1


@pytest.mark.parametrize("kwargs, arg", [
    ({"width_m": 0.3}, "width_m"), ({"height_m": 0.2}, "height_m"),
    ({"resolution": -1.0}, "resolution"), ({"wall_thickness_m": 0.0}, "wall_thickness_m"),
])
def test_empty_room_rejects_bad_arguments(kwargs, arg):
    with pytest.raises(ValueError, match=arg):
        empty_room(**kwargs)
