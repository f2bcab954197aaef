"""Lidar ray casting against the exact grid traversal, circles and obstacle distance against brute force."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from autorl_nav.env.world_cache import get_world
from autorl_nav.sim.grid import map_geometry
from autorl_nav.sim.lidar import beam_angles, cast_rays, circle_ranges, obstacle_distance
from autorl_nav.sim.maps import bundled_map_names, load_map
from tests.reference.lidar_ref import exact_scan

ANGLES = beam_angles(64, np.deg2rad(220.0))


def _random_poses(world, n, seed):
    """(n, 2) points uniform in start-region cells and (n,) headings."""
    rng = np.random.default_rng(seed)
    _, _, w = world.sector_dist.shape
    cells = rng.choice(np.asarray(world.free_cells), n)
    g = np.stack([cells % w, cells // w], 1) + rng.uniform(0, 1, (n, 2))
    return g * float(world.resolution) + np.asarray(world.origin), rng.uniform(-np.pi, np.pi, n)


def test_beam_angles_span_the_field_of_view():
    assert ANGLES.shape == (64,)
    assert np.isclose(ANGLES[0], -np.deg2rad(110)) and np.isclose(ANGLES[-1], np.deg2rad(110))
    assert np.allclose(np.diff(ANGLES), np.deg2rad(220) / 63)


@pytest.mark.parametrize("name", bundled_map_names())
def test_ray_casting_p99_error_within_one_cell_on_bundled_maps(name):
    world = get_world(name)
    geo = map_geometry(load_map(name), 0.15)
    xy, th = _random_poses(world, 60, seed=1)
    cast = jax.jit(jax.vmap(lambda p, t: cast_rays(world, p, t + ANGLES, 10.0, 24)))
    got = np.asarray(cast(jnp.asarray(xy, jnp.float32), jnp.asarray(th, jnp.float32)))
    ref = np.stack([exact_scan(geo.occupied, geo.resolution, geo.origin, xy[i], th[i] + ANGLES, 10.0) for i in range(len(xy))])
    err = np.abs(got - ref)
    assert np.percentile(err, 99) <= geo.resolution
    assert np.median(err) < 1e-3  # exact wherever the traversal converged


def test_ray_hits_a_known_wall(room_world):
    # the room's inner free space spans [0.15, 11.85] m (walls 0.15 m thick) plus the closed border ring
    xy = jnp.array([6.0, 6.0]) + room_world.origin + room_world.resolution
    got = cast_rays(room_world, xy, jnp.array([0.0, np.pi / 2, np.pi, -np.pi / 2]), 10.0, 24)
    assert np.allclose(np.asarray(got), 5.85, atol=0.051)


def test_max_range_caps_the_ray(room_world):
    xy = jnp.array([6.0, 6.0]) + room_world.origin
    assert float(cast_rays(room_world, xy, jnp.array([0.0]), 2.0, 24)[0]) == pytest.approx(2.0)


def test_circle_ranges_match_brute_force_marching():
    rng = np.random.default_rng(0)
    centers = rng.uniform(-5, 5, (6, 2)).astype(np.float32)
    radii = rng.uniform(0.2, 0.6, 6).astype(np.float32)
    active = np.array([1, 1, 1, 1, 0, 1], bool)
    xy = np.zeros(2, np.float32)
    angles = np.linspace(-np.pi, np.pi, 181, dtype=np.float32)
    got = np.asarray(circle_ranges(jnp.asarray(xy), jnp.asarray(angles), jnp.asarray(centers), jnp.asarray(radii),
                                   jnp.asarray(active), 10.0))
    ts = np.arange(0, 10, 1e-3)
    for a, g in zip(angles, got):
        pts = ts[:, None] * np.array([np.cos(a), np.sin(a)])
        inside = (np.linalg.norm(pts[:, None] - centers[active], axis=-1) <= radii[active]).any(1)
        expect = ts[np.argmax(inside)] if inside.any() else 10.0
        assert abs(g - expect) < 2e-3


def test_obstacle_distance_matches_brute_force(office_world):
    occupied = np.asarray(office_world.sector_dist[0]) == 255
    res, origin = float(office_world.resolution), np.asarray(office_world.origin)
    iy, ix = np.nonzero(occupied)
    xy, _ = _random_poses(office_world, 50, seed=2)
    got = np.asarray(jax.vmap(lambda p: obstacle_distance(office_world, p))(jnp.asarray(xy, jnp.float32)))
    g = (xy - origin) / res
    dx = np.maximum(np.maximum(ix[None] - g[:, :1], g[:, :1] - ix[None] - 1), 0)
    dy = np.maximum(np.maximum(iy[None] - g[:, 1:], g[:, 1:] - iy[None] - 1), 0)
    exact = np.hypot(dx, dy).min(1) * res
    # the nearest among the 3 x 3 cells' nearest obstacles: never below the truth, and within a tenth of a cell
    assert np.all(got >= exact - 1e-4) and np.all(got <= exact + 0.1 * res)
    assert np.mean(np.abs(got - exact) < 1e-4) > 0.98
