"""The paper's baselines through the common policy interface: goal reaching, obstacle avoidance, DWA's window,
PRM-RL's observation, BC's fit, and the registry."""

import dataclasses
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from autorl_nav.env.config import eval_params, make_config, make_params
from autorl_nav.env.env import NavEnv
from autorl_nav.env.state import Scenario
from autorl_nav.env.world_cache import get_world
from autorl_nav.eval.rollout import rollout
from autorl_nav.policies.apf import apf_policy
from autorl_nav.policies.bc import Transitions, collect, fit, imitation_error
from autorl_nav.policies.dwa import DWA_DEFAULTS, dwa_action, dwa_params, dynamic_window
from autorl_nav.policies.guided import p2p_observation
from autorl_nav.policies.registry import make_policy, policy_names
from autorl_nav.sim.grid import WorldConfig
from autorl_nav.sim.lidar import beam_angles
from autorl_nav.sim.maps import OccupancyMap
from autorl_nav.sim.procedural import empty_room

START, GOAL = (2.0, 6.0), (10.0, 6.0)  # 8 m apart in the 12 x 12 m room
QUIET = dict(sigma_lidar=0.0, sigma_v=0.0, sigma_omega=0.0, sigma_localize=0.0)


def _room(wall: bool):
    """The empty 12 x 12 m room, optionally with a 3 m wall segment across the line from START to GOAL."""
    room = empty_room(12.0, 12.0)
    if wall:
        occ = np.array(room.occupied)
        occ[int(4.5 / 0.05) : int(7.5 / 0.05), int(5.9 / 0.05) : int(6.1 / 0.05)] = True
        room = OccupancyMap(occupied=occ, resolution=room.resolution, origin=room.origin, name="room_with_wall")
    return get_world(room, WorldConfig(path_min_m=5.0, path_max_m=10.0, n_paths=16))


def _scenario(cfg):
    """START facing +x; P2P goal GOAL, or a 2-vertex guidance path to it."""
    path = jnp.zeros((48, 2)).at[:].set(jnp.array(GOAL)).at[0].set(jnp.array(START))
    return Scenario(pose=jnp.array([*START, 0.0]), goal=jnp.array(GOAL), path=path, path_len=jnp.int32(2))


def _drive(name: str, wall: bool, steps: int = 300, **params):
    """(trajectory, cfg) of the named policy from START toward GOAL without noise; the episode does not end at the
    goal (goal radius 0) unless the task's own end is reached."""
    cfg, policy = make_policy(name)
    p = make_params(cfg.task, **QUIET, **params)
    p = p._replace(goal_radius=jnp.float32(0.0)) if cfg.task == "p2p" else p
    env, world = NavEnv(cfg), _room(wall)
    traj = jax.jit(lambda k: rollout(env, policy, p, world, _scenario(cfg), k, steps))(jax.random.key(0))
    return traj, cfg


@pytest.mark.parametrize("name", ["apf", "dwa"])
def test_p2p_baselines_reach_the_goal_from_8_m_and_stop_there(name):
    traj, _ = _drive(name, wall=False)
    dist = np.linalg.norm(np.asarray(traj.poses)[:, :2] - np.array(GOAL), axis=1)
    assert not np.asarray(traj.collision).any()
    assert dist[-60:].max() < 0.25  # arrived and stays
    assert np.abs(np.asarray(traj.actions)[-30:, 0]).max() < 0.05  # standing, not circling


@pytest.mark.parametrize("name", ["bc", "ddpg-hand", "prm-rl", "ddpg-hand-pf", "p2p", "pf"])
def test_learned_baselines_reach_the_goal_from_8_m_where_their_episode_ends(name):
    """A learned policy never saw a state past its goal (training episodes end there), so its 'stop there' is the
    episode's end: it ends within the task's goal radius (P2P 0.25 m, PF the last waypoint's 0.5 m) without a
    collision, in all 8 episodes without noise and in at least 6 of 8 with the default noise. (PF success, every
    waypoint in order, is asked of none here: prm-rl's P2P driver swings up to 1.8 m off the line; see
    docs/baselines.md.)"""
    cfg, policy = make_policy(name)
    cfg = dataclasses.replace(cfg, n_pedestrians=0)  # the room alone (p2p and pf trained among pedestrians)
    env, world = NavEnv(cfg), _room(False)
    for params, need in ((make_params(cfg.task, **QUIET), 8), (make_params(cfg.task), 6)):
        strict = eval_params(params)
        radius = float(strict.goal_radius if cfg.task == "p2p" else strict.wp_radius)
        run = jax.jit(jax.vmap(lambda k: rollout(env, policy, strict, world, _scenario(cfg), k, 300)))
        traj = run(jax.random.split(jax.random.key(0), 8))
        end = np.asarray(traj.poses)[np.arange(8), np.asarray(traj.length), :2]
        arrived = np.asarray(traj.terminated) & (np.linalg.norm(end - np.array(GOAL), axis=1) <= radius + 1e-6)
        assert int(arrived.sum()) >= need and not bool(traj.collision.any()), (name, arrived)


@pytest.mark.parametrize("name", ["prm-apf", "prm-dwa"])
def test_guided_baselines_follow_a_path_to_its_end_in_the_empty_room(name):
    traj, cfg = _drive(name, wall=False)
    dist = np.linalg.norm(np.asarray(traj.poses)[:, :2] - np.array(GOAL), axis=1)
    reached = bool(traj.success) if cfg.task == "pf" else dist.min() < 0.25  # PF: its last waypoint, in d_wr
    assert not np.asarray(traj.collision).any() and reached, (name, dist.min())


@pytest.mark.parametrize("name", ["apf", "dwa"])
def test_apf_and_dwa_avoid_a_wall_across_the_straight_line(name):
    """A 3 m wall halfway, across the line to the goal; default noise, 8 seeded episodes. (Without any noise APF
    stalls in front of it: the exactly symmetric case where attraction and repulsion cancel.)"""
    cfg, policy = make_policy(name)
    env, world, p = NavEnv(cfg), _room(True), make_params("p2p")
    run = jax.jit(jax.vmap(lambda k: rollout(env, policy, p, world, _scenario(cfg), k, 400)))
    traj = run(jax.random.split(jax.random.key(0), 8))
    assert float(traj.success.mean()) >= 0.75 and float(jnp.any(traj.collision, -1).mean()) <= 0.125
    ys = np.asarray(traj.poses)[np.asarray(traj.success), :, 1]
    assert (np.abs(ys - 6.0).max(axis=1) > 1.5).all()  # the successful ones went round the wall, not through


@settings(max_examples=60, deadline=None)
@given(lidar=st.lists(st.floats(0.05, 10.0), min_size=64, max_size=64), dist=st.floats(0.0, 12.0),
       bearing=st.floats(-3.14, 3.14), v=st.floats(-0.2, 1.0), w=st.floats(-1.0, 1.0),
       accel_v=st.floats(0.1, 3.0), accel_w=st.floats(0.2, 6.0))
def test_dwa_never_commands_a_velocity_outside_its_dynamic_window(lidar, dist, bearing, v, w, accel_v, accel_w):
    cfg = make_config("p2p")
    p = dwa_params(accel_v=accel_v, accel_w=accel_w)
    last = jnp.array([v, w])
    act = np.asarray(dwa_action(cfg, jnp.asarray(lidar), jnp.asarray(beam_angles(64, cfg.fov)),
                                jnp.array([dist, bearing]), last, p))
    win = np.asarray(dynamic_window(cfg, last, p))
    assert win[0, 0] - 1e-5 <= act[0] <= win[0, 1] + 1e-5 and win[1, 0] - 1e-5 <= act[1] <= win[1, 1] + 1e-5
    assert abs(act[0] - v) <= accel_v * cfg.dt + 1e-5 or act[0] >= 0.0 > v  # within one period's acceleration
    assert set(DWA_DEFAULTS) == set(p._fields)


def test_prm_rl_shows_the_p2p_policy_its_own_layout_with_the_next_waypoint():
    pf, p2p = make_config("pf"), make_config("p2p")
    frames = np.arange(pf.history * pf.frame_dim, dtype=np.float32).reshape(pf.history, pf.frame_dim)
    view = np.asarray(p2p_observation(pf, p2p, jnp.asarray(frames.reshape(-1)))).reshape(p2p.history, p2p.frame_dim)
    newest = frames[-p2p.history:] if pf.history >= p2p.history else None
    expected = np.concatenate([newest[:, : pf.n_beams], newest[:, pf.n_beams : pf.n_beams + 2]], 1)
    assert np.array_equal(view, expected)
    with pytest.raises(ValueError, match="lidar"):
        p2p_observation(make_config("pf", n_beams=32), p2p, jnp.zeros(make_config("pf", n_beams=32).obs_dim))


def test_bc_imitates_its_teacher_better_than_a_constant():
    cfg, world = make_config("p2p"), _room(False)
    data, episodes, success = collect(cfg, apf_policy(cfg), make_params("p2p"), world, 3000, seed=1, batch=64,
                                      n_steps=150)
    assert success > 0.5 and len(data.obs) == 3000
    train, test = Transitions(data.obs[:2500], data.action[:2500]), Transitions(data.obs[2500:], data.action[2500:])
    mse, _ = imitation_error(cfg, fit(cfg, (50, 20, 10), train, seed=0, epochs=40), test)
    untrained, _ = imitation_error(cfg, fit(cfg, (50, 20, 10), train, seed=0, epochs=0), test)
    assert mse < 0.5 * untrained, (mse, untrained)


def test_the_registry_builds_every_policy_and_runs_saved_files_by_path(tmp_path):
    for name in policy_names():
        cfg, policy = make_policy(name)
        action, _ = jax.jit(policy.act)(policy.init(jax.random.key(0)), jnp.ones(cfg.obs_dim), jax.random.key(1))
        assert action.shape == (2,) and np.isfinite(np.asarray(action)).all(), name
    from autorl_nav.policies.registry import BUNDLED

    cfg, policy = make_policy(BUNDLED / "bc_p2p.npz")
    assert cfg.task == "p2p"
    with pytest.raises(ValueError, match="unknown policy 'nope'"):
        make_policy("nope")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="bad"):
        make_policy(bad)


def test_the_policies_command_lists_every_name():
    out = subprocess.run([sys.executable, "-m", "autorl_nav.cli", "policies"], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    for name in policy_names():
        assert f"\n{name} " in out.stdout
    bad = subprocess.run([sys.executable, "-m", "autorl_nav.cli", "policies", "missing_file"], capture_output=True,
                         text=True, timeout=300)
    assert bad.returncode == 2 and "missing_file" in bad.stderr


def test_bundled_bc_succeeds_within_015_of_apf_in_the_training_building():
    """The stated margin for the bundled BC policy: its closed-loop success on 100 held-out P2P episodes of
    train_gdc3_wing is within 0.15 of its teacher's (bench/baselines.py measured APF 0.38, BC 0.28)."""
    from autorl_nav.eval.episodes import run_episodes, scenarios, summarize

    world = get_world("train_gdc3_wing")
    rates = {}
    for name in ("apf", "bc"):
        cfg, policy = make_policy(name)
        env, params = NavEnv(cfg), make_params("p2p")
        rates[name] = summarize(run_episodes(env, policy, params, world, scenarios(env, params, world, 100), 500)).success
    assert abs(rates["bc"] - rates["apf"]) <= 0.15, rates


def test_bc_command_rejects_bad_counts_before_any_work(capsys):
    from autorl_nav.cli import main

    assert main(["bc", "--transitions", "0"]) == 2
    assert "--transitions must be >= 1" in capsys.readouterr().err
