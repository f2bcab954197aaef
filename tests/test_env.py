"""NavEnv contracts: jit once, vmap, determinism, spaces, termination vs truncation, collisions, rewards."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from autorl_nav.env.config import eval_params, make_config, make_params, reward_terms
from autorl_nav.env.env import NavEnv
from autorl_nav.env.state import Scenario
from autorl_nav.sim.lidar import obstacle_distance

TASKS = ["p2p", "pf"]


def _env(task, **params):
    return NavEnv(make_config(task)), make_params(task, **params)


def _batched_reset(env, params, world, n, seed=0):
    return jax.vmap(env.reset, in_axes=(0, None, None))(jax.random.split(jax.random.key(seed), n), params, world)


@pytest.mark.parametrize("task", TASKS)
def test_step_traces_once_and_is_deterministic(task, office_world):
    env, params = _env(task)
    traces = []

    def step(key, state, action):
        traces.append(1)
        return env.autoreset_step(key, state, action, params, office_world)

    f = jax.jit(step)
    state, _ = env.reset(jax.random.key(0), params, office_world)
    outs = []
    for run in range(2):
        s = state
        for i in range(20):
            s, obs, r, te, tr, info = f(jax.random.key(i), s, jnp.array([0.5, 0.3]))
        outs.append((np.asarray(obs), float(r)))
    assert len(traces) == 1
    assert np.array_equal(outs[0][0], outs[1][0]) and outs[0][1] == outs[1][1]


@pytest.mark.parametrize("task", TASKS)
def test_vmapped_rollout_is_finite_and_inside_observation_bounds(task, office_world):
    env, params = _env(task)
    n = 64
    state, obs = _batched_reset(env, params, office_world, n)
    lo, hi = env.observation_bounds(100.0)
    step = jax.jit(jax.vmap(env.autoreset_step, in_axes=(0, 0, 0, None, None)))
    key = jax.random.key(1)
    for _ in range(60):
        key, ka, ks = jax.random.split(key, 3)
        act = jax.random.uniform(ka, (n, 2), minval=jnp.array([-0.2, -1.0]), maxval=jnp.array([1.0, 1.0]))
        state, obs, r, te, tr, info = step(jax.random.split(ks, n), state, act, params, office_world)
        o = np.asarray(obs)
        assert o.shape == (n, env.cfg.obs_dim)
        assert np.isfinite(o).all() and np.isfinite(np.asarray(r)).all()
        assert (o >= lo - 1e-5).all() and (o <= hi + 1e-5).all()
        # the robot is never inside an obstacle
        d = jax.vmap(lambda p: obstacle_distance(office_world, p[:2]))(state.pose)
        assert float(d.min()) >= env.cfg.robot_radius - 1e-4


def test_p2p_goals_are_5_to_10_m_away_in_the_start_region(office_world):
    env, params = _env("p2p")
    scn = jax.vmap(env.sample_scenario, in_axes=(0, None, None))(jax.random.split(jax.random.key(3), 256), params, office_world)
    dist = np.linalg.norm(np.asarray(scn.goal - scn.pose[:, :2]), axis=-1)
    assert (dist >= 5.0 - 1e-5).all() and (dist <= 10.0 + 1e-5).all()
    clear = jax.vmap(lambda p: obstacle_distance(office_world, p))
    assert float(clear(scn.goal).min()) >= 0.15 and float(clear(scn.pose[:, :2]).min()) >= 0.15


@pytest.mark.parametrize("task", TASKS)
def test_time_limit_truncates_and_does_not_terminate(task, room_world):
    env, params = _env(task, max_steps=5, sigma_v=0.0, sigma_omega=0.0)
    state, _ = env.reset(jax.random.key(0), params, room_world)
    for i in range(5):
        state, obs, r, te, tr, info = env.step(jax.random.key(i), state, jnp.zeros(2), params, room_world)
    assert bool(tr) and not bool(te) and bool(state.done)


def _facing_wall(room_world, env, params):
    """A state 0.4 m in front of the room's east wall, facing it."""
    x_wall = 12.0 + float(room_world.origin[0]) + float(room_world.resolution)  # inner face of the east wall
    y = 6.0 + float(room_world.origin[1])
    pose = jnp.array([x_wall - 0.15 - 0.15 - 0.4, y, 0.0])
    scn = Scenario(pose=pose, goal=pose[:2] - jnp.array([6.0, 0.0]),
                   path=jnp.tile(pose[:2], (room_world.paths.shape[1], 1)).at[1:].set(pose[:2] - jnp.array([6.0, 0.0])),
                   path_len=jnp.int32(2))
    return env.reset_to(jax.random.key(0), params, room_world, scn)[0]


@pytest.mark.parametrize("task", TASKS)
def test_collision_ends_episode_or_blocks_the_move(task, room_world):
    for ends in (True, False):
        env, params = _env(task, collision_ends_episode=ends, sigma_v=0.0, sigma_omega=0.0)
        state = _facing_wall(room_world, env, params)
        hits = 0
        for i in range(6):
            before = state.pose
            state, obs, r, te, tr, info = env.step(jax.random.key(i), state, jnp.array([1.0, 0.0]), params, room_world)
            if bool(info.collision):
                hits += 1
                assert np.allclose(np.asarray(state.pose), np.asarray(before))  # the move was not executed
                assert np.allclose(np.asarray(state.velocity), 0.0)
                assert float(info.terms["collision"]) == 1.0
                assert bool(te) == ends
                if ends:
                    break
        assert hits >= 1
        assert bool(state.collided)


@pytest.mark.parametrize("task", TASKS)
def test_reward_is_the_weighted_sum_of_reported_terms(task, office_world):
    env, params = _env(task)
    params = params._replace(reward=jnp.arange(1.0, 1.0 + len(reward_terms(task))))
    state, _ = env.reset(jax.random.key(0), params, office_world)
    for i in range(10):
        state, obs, r, te, tr, info = env.step(jax.random.key(i), state, jnp.array([0.6, -0.4]), params, office_world)
        expect = sum(w * float(info.terms[k]) for w, k in zip(np.asarray(params.reward), reward_terms(task)))
        assert float(r) == pytest.approx(expect, rel=1e-5, abs=1e-5)


@pytest.mark.parametrize("task", TASKS)
def test_autoreset_starts_a_new_episode_on_the_next_step(task, room_world):
    env, params = _env(task, max_steps=3)
    state, _ = env.reset(jax.random.key(0), params, room_world)
    rewards, dones = [], []
    for i in range(8):
        state, obs, r, te, tr, info = env.autoreset_step(jax.random.key(i), state, jnp.array([0.3, 0.2]), params, room_world)
        rewards.append(float(r)); dones.append(bool(te | tr))
    assert dones == [False, False, True, False, False, False, True, False] and int(state.t) == 0
    assert rewards[3] == 0.0 and rewards[7] == 0.0  # the reset steps: no reward
    assert rewards[4] != 0.0
    frames = np.asarray(state.frames)
    assert frames.shape == (env.cfg.history, env.cfg.frame_dim)


def test_noise_free_observations_match_the_lidar_and_goal(room_world):
    env, params = _env("p2p", sigma_lidar=0.0, sigma_localize=0.0)
    state, obs = env.reset(jax.random.key(5), params, room_world)
    frame = np.asarray(obs).reshape(env.cfg.history, -1)[-1]
    assert np.allclose(frame[:64], np.asarray(env.lidar(state, room_world)))
    rel = np.asarray(state.task.goal - state.pose[:2])
    assert frame[64] == pytest.approx(np.hypot(*rel), abs=1e-4)


def test_eval_params_use_the_evaluation_radius_and_end_at_collisions():
    params = make_params("p2p", goal_radius=1.0, collision_ends_episode=False)
    ev = eval_params(params, max_steps=900)
    assert float(ev.goal_radius) == 0.25 and bool(ev.collision_ends_episode) and int(ev.max_steps) == 900


def test_p2p_success_needs_the_evaluation_radius(room_world):
    env, params = _env("p2p", goal_radius=1.0, sigma_v=0.0, sigma_omega=0.0, sigma_localize=0.0)
    state, _ = env.reset(jax.random.key(0), params, room_world)
    goal = np.asarray(state.task.goal)
    scn = Scenario(pose=jnp.array([goal[0] - 1.15, goal[1], 0.0]), goal=jnp.asarray(goal),
                   path=jnp.tile(jnp.asarray(goal), (room_world.paths.shape[1], 1)), path_len=jnp.int32(2))
    state, _ = env.reset_to(jax.random.key(0), params, room_world, scn)
    state, obs, r, te, tr, info = env.step(jax.random.key(1), state, jnp.array([1.0, 0.0]), params, room_world)
    assert bool(info.goal_reached) and bool(te)  # inside d_P2P = 1 m: the training episode ends
    assert not bool(info.success) and float(info.objective) == 0.0  # but 0.95 m is not a success at 0.25 m


def test_params_out_of_range_name_the_field():
    with pytest.raises(ValueError, match="sigma_lidar"):
        make_params("p2p", sigma_lidar=-1.0)
    with pytest.raises(ValueError, match="reward"):
        make_params("pf", reward=(1.0, 2.0))
    with pytest.raises(ValueError, match="history"):
        make_config("p2p", history=0)
    with pytest.raises(ValueError, match="task"):
        make_config("maze")
