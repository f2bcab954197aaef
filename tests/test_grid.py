"""World precomputation: starts never inside walls or outside the building, bad maps, the disk cache."""

import jax
import numpy as np
import pytest
from scipy import ndimage

from autorl_nav.env.tasks.base import sample_free_points
from autorl_nav.env.world_cache import get_world
from autorl_nav.sim import grid
from autorl_nav.sim.grid import WorldConfig, build_world, map_geometry
from autorl_nav.sim.lidar import obstacle_distance
from autorl_nav.sim.maps import MapError, OccupancyMap, bundled_map_names, load_map


@pytest.mark.parametrize("name", bundled_map_names())
def test_sampled_starts_fit_the_robot_and_stay_in_one_region(name):
    world = get_world(name)
    pts = sample_free_points(jax.random.key(0), world, 2000, 0)
    clear = np.asarray(jax.vmap(lambda p: obstacle_distance(world, p))(pts))
    assert clear.min() >= 0.15
    geo = map_geometry(load_map(name), 0.15)
    free_labels, _ = ndimage.label(~geo.occupied)  # connected free space of the raw map
    g = np.floor((np.asarray(pts) - np.asarray(geo.origin)) / geo.resolution).astype(int)
    labels = free_labels[g[:, 1], g[:, 0]]
    assert (labels > 0).all() and len(np.unique(labels)) == 1  # one building, no islands or streaks
    assert geo.region.sum() == len(np.asarray(world.free_cells))


def test_region_is_the_largest_component():
    occ = np.ones((60, 100), bool)
    occ[5:55, 5:45] = False  # big room
    occ[5:20, 60:80] = False  # small island
    geo = map_geometry(OccupancyMap(occ, 0.05, (0.0, 0.0, 0.0), "two rooms"), 0.15)
    assert geo.region[:, :50].any() and not geo.region[:, 50:].any()


def test_no_free_space_raises_map_error_naming_the_map():
    with pytest.raises(MapError, match="solid"):
        map_geometry(OccupancyMap(np.ones((20, 20), bool), 0.05, (0, 0, 0), "solid"), 0.15)
    tiny = np.ones((20, 20), bool)
    tiny[9:11, 9:11] = False  # 10 cm hole: no room for a 0.15 m robot
    with pytest.raises(MapError, match="hole.*radius"):
        map_geometry(OccupancyMap(tiny, 0.05, (0, 0, 0), "hole"), 0.15)


def test_world_config_rejects_bad_values():
    with pytest.raises(ValueError, match="robot_radius"):
        WorldConfig(robot_radius=0.0)


def test_disk_cache_returns_identical_worlds(tmp_path, monkeypatch, room_map):
    monkeypatch.setenv("AUTORL_NAV_CACHE", str(tmp_path))
    cfg = WorldConfig(path_min_m=5.0, path_max_m=10.0, n_paths=4)
    first = build_world(room_map, cfg)
    assert len(list(tmp_path.glob("*.npz"))) == 3  # sector fields, path pool, pedestrian routes
    second = build_world(room_map, cfg)
    for a, b in zip(first, second):
        assert np.array_equal(np.asarray(a), np.asarray(b))
    for f in tmp_path.glob("*.npz"):
        f.write_bytes(b"corrupt")  # a damaged cache entry is recomputed, not trusted
    third = build_world(room_map, cfg)
    assert np.array_equal(np.asarray(third.sector_dist), np.asarray(first.sector_dist))
    assert grid.cache_dir() == tmp_path
