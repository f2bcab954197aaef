"""Pools of buildings as one World (sim/pool.py): every building drawn, each episode kept in its own, and a step in
the pool the same as in the building alone."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from autorl_nav.env.config import make_config, make_params
from autorl_nav.env.env import NavEnv
from autorl_nav.sim.grid import WorldConfig, build_world, building_at
from autorl_nav.sim.pool import PoolError, offset_m, pack, pool_world
from autorl_nav.sim.procedural import empty_room, generate_office


@pytest.fixture(scope="module")
def buildings():
    """Three small offices of different sizes, and their pool."""
    worlds = [build_world(generate_office(w, h, seed=s)) for w, h, s in ((20, 15, 1), (16, 12, 2), (24, 14, 3))]
    return worlds, pool_world(worlds)


def test_pack_places_grids_apart():
    shapes = [(30, 40), (10, 60), (25, 25), (5, 5)]
    places, (h, w) = pack(shapes)
    boxes = [(r, c, r + sh[0], c + sh[1]) for (r, c), sh in zip(places, shapes)]
    assert all(r1 <= h and c1 <= w for _, _, r1, c1 in boxes)
    for i, a in enumerate(boxes):
        for b in boxes[i + 1:]:
            assert a[2] <= b[0] or b[2] <= a[0] or a[3] <= b[1] or b[3] <= a[1], (a, b)


@pytest.mark.parametrize("task", ["p2p", "pf"])
def test_episodes_draw_every_building_and_stay_in_it(buildings, task):
    _, pool = buildings
    env = NavEnv(make_config(task, n_pedestrians=4))
    params = make_params(task, ped_count=4)
    keys = jax.random.split(jax.random.key(0), 600)
    state, _ = jax.vmap(lambda k: env.reset(k, params, pool))(keys)
    scn = jax.vmap(lambda k: env.sample_scenario(jax.random.split(k)[0], params, pool))(keys)
    start = np.asarray(building_at(pool, state.pose[:, :2]))
    counts = np.bincount(start, minlength=3)
    assert counts.min() > 600 / 3 * 0.75, counts  # uniform over buildings
    assert (np.asarray(building_at(pool, scn.goal)) == np.asarray(building_at(pool, scn.pose[:, :2]))).all()
    assert (np.asarray(building_at(pool, state.crowd.pos)) == start[:, None]).all()
    if task == "pf":
        on_path = np.asarray(building_at(pool, scn.path))
        assert (on_path == on_path[:, :1]).all()


@pytest.mark.parametrize("task", ["p2p", "pf"])
def test_a_step_in_the_pool_is_the_step_in_the_building_alone(buildings, task):
    worlds, pool = buildings
    b = 2
    env = NavEnv(make_config(task, n_pedestrians=3))
    params = make_params(task, ped_count=3)
    shift = jnp.asarray(offset_m(worlds, b))
    alone = env.sample_scenario(jax.random.key(5), params, worlds[b])
    moved = alone._replace(pose=alone.pose.at[:2].add(shift), goal=alone.goal + shift, path=alone.path + shift)
    key = jax.random.key(9)
    s1, o1 = env.reset_to(key, params, worlds[b], alone)
    s2, o2 = env.reset_to(key, params, pool, moved)
    lidar = np.zeros(env.cfg.obs_dim, bool).reshape(env.cfg.history, -1)
    lidar[:, :env.cfg.n_beams] = True
    lidar = lidar.reshape(-1)
    beams_apart = []
    actions = jax.random.uniform(jax.random.key(3), (25, 2), minval=jnp.array([-0.2, -1.0]), maxval=1.0)
    for t, a in enumerate(actions):
        k = jax.random.fold_in(key, t)
        s1, o1, r1, d1, _, i1 = env.step(k, s1, a, params, worlds[b])
        s2, o2, r2, d2, _, i2 = env.step(k, s2, a, params, pool)
        np.testing.assert_allclose(np.asarray(o1)[~lidar], np.asarray(o2)[~lidar], atol=1e-3)
        beams_apart.append(np.abs(np.asarray(o1) - np.asarray(o2))[lidar] > 2e-3)
        np.testing.assert_allclose(s1.pose[:2] + shift, s2.pose[:2], atol=1e-3)
        np.testing.assert_allclose(s1.crowd.pos + shift, s2.crowd.pos, atol=1e-3)
        np.testing.assert_allclose(r1, r2, rtol=1e-3, atol=1e-3)
        assert bool(i1.collision) == bool(i2.collision) and bool(d1) == bool(d2)
    # the ranges agree but where a ray grazes a cell corner: float32 rounding, which the offset changes, decides
    # whether it slips past (the lidar's, in any one building too)
    assert np.mean(beams_apart) < 0.01, np.mean(beams_apart)


def test_one_building_is_its_own_pool(buildings):
    worlds, _ = buildings
    assert pool_world(worlds[:1]) is worlds[0]


def test_mismatched_buildings_are_refused(buildings):
    worlds, _ = buildings
    coarse = build_world(empty_room(12, 12, resolution=0.1))
    with pytest.raises(PoolError, match="resolution 0.1 m differs"):
        pool_world([worlds[0], coarse], ["a", "coarse room"])
    other = build_world(empty_room(12, 12), WorldConfig(max_path_vertices=32))
    with pytest.raises(PoolError, match="paths of shape"):
        pool_world([worlds[0], other], ["a", "b"])
    with pytest.raises(PoolError, match="is itself a pool"):
        pool_world([pool_world(worlds[:2]), worlds[2]])
