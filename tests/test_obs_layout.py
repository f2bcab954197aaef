"""The observation's layout helper picks the right numbers out of real observations (docs/observations.md)."""

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from autorl_nav.env import ObservationLayout, observation_layout
from autorl_nav.env.config import make_config, make_params
from autorl_nav.env.env import NavEnv
from autorl_nav.env.state import Scenario
from autorl_nav.sim.beams import beam_angles
from autorl_nav.sim.lidar import obstacle_distance
from autorl_nav.sim.procedural import empty_room

NOISE_FREE = dict(sigma_lidar=0.0, sigma_localize=0.0, sigma_v=0.0, sigma_omega=0.0)


def _scenario(world, start, heading, path):
    """A scenario at start [m] facing heading [rad], with P2P goal path[-1] and PF guidance path `path` [m]."""
    path = jnp.asarray(path, jnp.float32)
    padded = jnp.tile(path[-1], (world.paths.shape[1], 1)).at[: len(path)].set(path)
    return Scenario(pose=jnp.array([*start, heading], jnp.float32), goal=path[-1], path=padded,
                    path_len=jnp.int32(len(path)))


@pytest.fixture(scope="module")
def p2p():
    """(env, noise-free params, layout, jitted reset_to) of the default P2P config."""
    cfg = make_config("p2p")
    env = NavEnv(cfg)
    return env, make_params("p2p", **NOISE_FREE), observation_layout(cfg), jax.jit(env.reset_to)


@pytest.mark.parametrize(("task", "obs_dim"), [("p2p", 198), ("pf", 272)])
def test_layout_sizes_match_the_config_and_the_gym_space(task, obs_dim):
    cfg = make_config(task)
    layout = observation_layout(cfg)
    assert layout.obs_dim == cfg.obs_dim == obs_dim
    covered = np.concatenate([np.arange(obs_dim)[layout.frame(i)] for i in range(cfg.history)])
    assert (covered == np.arange(obs_dim)).all()
    for i in range(cfg.history):
        parts = np.concatenate([np.arange(obs_dim)[s] for s in (layout.lidar(i), layout.targets(i))])
        assert (parts == np.arange(obs_dim)[layout.frame(i)]).all()
        pairs = np.arange(obs_dim)[layout.targets(i)].reshape(-1, 2)
        assert (pairs[:, 0] == np.arange(obs_dim)[layout.distances(i)]).all()
        assert (pairs[:, 1] == np.arange(obs_dim)[layout.bearings(i)]).all()
    env = gym.make(f"autorl_nav/{task.upper()}-v0", map=empty_room(12, 12))
    assert env.unwrapped.observation_layout == layout
    venv = gym.make_vec(f"autorl_nav/{task.upper()}-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        map=empty_room(12, 12))
    assert venv.unwrapped.observation_layout == layout
    assert env.observation_space.shape == (layout.obs_dim,)
    hi = env.observation_space.high
    assert (hi[layout.lidar(-1)] == cfg.max_range).all() and np.allclose(hi[layout.bearings(0)], np.pi)


def test_frame_index_out_of_range_is_a_clear_error():
    layout = observation_layout(make_config("p2p"))
    assert layout.lidar(-1) == layout.lidar(2)
    with pytest.raises(IndexError, match="frame 3 .*3 frames"):
        layout.lidar(3)
    with pytest.raises(IndexError, match="frame -4"):
        layout.targets(-4)


def test_p2p_target_is_the_goal_distance_and_a_left_positive_bearing(room_world, p2p):
    env, params, layout, reset_to = p2p
    cfg = env.cfg
    start, goal = np.array([3.0, 6.0]), np.array([8.0, 8.0])  # ahead and to the left of a robot facing +x
    state, obs = reset_to(jax.random.key(0), params, room_world, _scenario(room_world, start, 0.0, [start, goal]))
    obs = np.asarray(obs)
    assert obs[layout.distances(-1)] == pytest.approx([np.hypot(*(goal - start))], abs=1e-5)
    bearing0 = float(obs[layout.bearings(-1)][0])
    assert bearing0 == pytest.approx(np.arctan2(2.0, 5.0), abs=1e-5) and bearing0 > 0
    state, obs, *_ = jax.jit(env.step)(jax.random.key(1), state, jnp.array([0.0, 1.0]), params, room_world)  # turn left
    obs = np.asarray(obs)
    assert float(obs[layout.bearings(-1)][0]) == pytest.approx(bearing0 - cfg.dt * 1.0, abs=1e-5)
    assert float(obs[layout.bearings(0)][0]) == pytest.approx(bearing0, abs=1e-5)  # frame 0: the oldest
    assert np.array_equal(obs[layout.lidar(-1)], np.asarray(jax.jit(env.lidar)(state, room_world)))
    split = layout.unstack(obs)
    assert split["lidar"].shape == (cfg.history, cfg.n_beams) and split["bearing"].shape == (cfg.history, 1)
    assert np.array_equal(split["lidar"][-1], obs[layout.lidar(-1)])
    assert np.array_equal(split["distance"][:, 0], obs[[layout.distances(i).start for i in range(cfg.history)]])
    batch = layout.unstack(np.stack([obs, obs]))
    assert batch["bearing"].shape == (2, cfg.history, 1)


def test_lidar_beams_run_from_the_right_to_the_left(room_world, p2p):
    env, params, layout, reset_to = p2p
    cfg = env.cfg
    start = np.array([6.0, 1.0])  # near the south wall, facing +x (east): the wall is on the robot's right
    _, obs = reset_to(jax.random.key(0), params, room_world, _scenario(room_world, start, 0.0, [start, [6.0, 7.0]]))
    ranges = np.asarray(obs)[layout.lidar(-1)]
    angles = beam_angles(cfg.n_beams, cfg.fov)
    nearest = int(np.argmin(ranges))
    assert abs(angles[nearest] - (-np.pi / 2)) <= (angles[1] - angles[0])  # the nearest wall: 90 degrees right
    assert ranges.min() == pytest.approx(float(obstacle_distance(room_world, jnp.asarray(start))), abs=0.06)
    right, left = np.argmin(abs(angles + np.pi / 2)), np.argmin(abs(angles - np.pi / 2))
    assert ranges[right] < 1.5 < cfg.max_range * 0.9 < ranges[left]


def test_pf_targets_are_the_next_waypoints_in_path_order(room_world):
    cfg = make_config("pf")
    env, params, layout = NavEnv(cfg), make_params("pf", wp_spacing=1.0, **NOISE_FREE), observation_layout(cfg)
    start = np.array([3.0, 3.0])  # facing +x; the path runs north, to the robot's left
    _, obs = jax.jit(env.reset_to)(jax.random.key(0), params, room_world,
                          _scenario(room_world, start, 0.0, [start, [3.0, 9.0]]))
    obs = np.asarray(obs)
    assert layout.n_targets == cfg.n_partial == 2
    assert obs[layout.distances(-1)] == pytest.approx([1.0, 2.0], abs=1e-4)
    assert obs[layout.bearings(-1)] == pytest.approx([np.pi / 2, np.pi / 2], abs=1e-4)
    assert isinstance(layout, ObservationLayout) and layout.history == cfg.history == 4
