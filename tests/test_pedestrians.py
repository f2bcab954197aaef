"""Pedestrians: the social force terms against a NumPy reference and against pysocialforce, liveness in every
bundled evaluation building, and how the robot sees and hits them."""

import importlib.util
import math
import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from autorl_nav.env.config import PED_DEFAULTS, make_config, make_params
from autorl_nav.env.env import NavEnv, social_force_params
from autorl_nav.env.state import Scenario
from autorl_nav.env.world_cache import get_world
from autorl_nav.eval.crowd import crowd_liveness
from autorl_nav.sim.pedestrians import Crowd, clear_start, crowd_reset, crowd_step, social_accelerations
from tests.reference.social_force_ref import accelerations

ROOT = Path(__file__).resolve().parents[1]
EVAL_BUILDINGS = ("willow_garage", "radish_aces", "radish_intel", "utexas_gdc_1")
FAR = jnp.array([1e4, 1e4])  # a robot far away


def _scene(seed: int, m: int = 12):
    """A random scene: positions in an 8 x 8 m square, velocities, desired directions, wall vectors, the robot."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0, 8, (m, 2))
    vel = rng.normal(0, 0.7, (m, 2))
    direction = rng.normal(size=(m, 2))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    walls = rng.normal(size=(m, 2))
    walls *= rng.uniform(0.15, 1.5, (m, 1)) / np.linalg.norm(walls, axis=1, keepdims=True)
    return dict(pos=pos, vel=vel, speed0=rng.uniform(0.6, 1.4, m), active=rng.uniform(size=m) < 0.8,
                direction=direction, walls=walls, robot_xy=rng.uniform(0, 8, 2), robot_vel=rng.normal(0, 0.5, 2))


def _crowd(pos, vel, speed0, active) -> Crowd:
    """A Crowd of these (M, 2), (M, 2), (M,), (M,) arrays with 0.3 m discs; routes unused (node 0, waypoint 1)."""
    m = len(pos)
    return Crowd(pos=jnp.asarray(pos), vel=jnp.asarray(vel), speed0=jnp.asarray(speed0), radius=jnp.full(m, 0.3),
                 src=jnp.zeros(m, jnp.int32), dst=jnp.zeros(m, jnp.int32), wp=jnp.ones(m, jnp.int32),
                 active=jnp.asarray(active))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_accelerations_match_the_numpy_reference(seed):
    s = _scene(seed)
    p = social_force_params(make_params("p2p"))
    with jax.enable_x64(True):
        p64 = jax.tree.map(lambda x: jnp.asarray(x, jnp.float64), p)
        crowd = _crowd(s["pos"], s["vel"], s["speed0"], s["active"])
        ours = social_accelerations(crowd, jnp.asarray(s["direction"]), jnp.asarray(s["walls"]),
                                    jnp.asarray(s["robot_xy"]), jnp.asarray(s["robot_vel"]), p64)
        ours = {k: np.asarray(v) for k, v in ours.items()}
    ref = accelerations(s["pos"], s["vel"], s["speed0"], s["active"], s["direction"], s["walls"], s["robot_xy"],
                        s["robot_vel"], {k: float(v) for k, v in p._asdict().items()})
    for term in ref:
        assert np.abs(ref[term]).max() > 1e-3, term  # every term acts in this scene
        np.testing.assert_allclose(ours[term], ref[term], atol=1e-5, rtol=0, err_msg=term)
    total = sum(ours.values())
    assert np.all(np.isfinite(total))


def test_the_shared_terms_match_pysocialforce(tmp_path):
    """pysocialforce (Helbing & Molnar 1995 terms: GoalAttractiveForce, PedRepulsiveForce, SpaceRepulsiveForce) on a
    scene without groups, parameters matched. Where the models differ, by design:
    - walls: pysocialforce sums the term over every boundary (its nearest point on each); we take only the nearest
      wall point of the map's distance field (one boundary here, so the two agree);
    - pysocialforce's default Simulator uses Moussaid et al.'s SocialForce and an ObstacleForce instead of these
      1995 terms; we follow the 1995 paper, whose terms are these;
    - pysocialforce differentiates the potential with forward differences (step 1e-3 m), hence the tolerance;
    - we add a fluctuation term (the paper's random variations) and a hard wall stop, which pysocialforce lacks."""
    if importlib.util.find_spec("pysocialforce") is None:  # never import it here: numba's LLVM stays out
        pytest.skip("pysocialforce is not installed (it is in the test extra)")
    rng = np.random.default_rng(5)
    m = 8
    pos = rng.uniform(0, 6, (m, 2))
    goal = rng.uniform(0, 6, (m, 2))
    vel = rng.normal(0, 0.6, (m, 2))
    speed0 = np.linalg.norm(vel, axis=1)  # pysocialforce: the speed at its first state
    wall = np.stack([np.linspace(-1, 7, 801), np.full(801, -0.6)], 1)  # one boundary, points 1 cm apart
    params = dict(tau=0.5, step_time=1.0, v0=8.0, sigma=0.3, phi_deg=100.0, out_of_view=0.5, u0=10.0, wall_range=0.4)
    np.savez(tmp_path / "in.npz", pos=pos, vel=vel, goal=goal, speed0=speed0, obstacle=wall, **params)
    # in tmp_path: pysocialforce writes a file.log into its working directory
    done = subprocess.run([sys.executable, "-m", "tests.reference.pysocialforce_forces", str(tmp_path / "in.npz"),
                           str(tmp_path / "out.npz")], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.returncode == 0, done.stderr[-3000:]
    theirs = dict(np.load(tmp_path / "out.npz"))
    direction = (goal - pos) / np.linalg.norm(goal - pos, axis=1, keepdims=True)
    nearest = wall[np.argmin(np.linalg.norm(pos[:, None] - wall[None], axis=-1), axis=1)]
    p = social_force_params(make_params("p2p", ped_tau=0.5, ped_step_time=1.0, ped_v0=8.0, ped_sigma=0.3,
                                        ped_view_angle=math.radians(100.0), ped_out_of_view=0.5, ped_wall_u0=10.0,
                                        ped_wall_range=0.4))
    crowd = _crowd(pos.astype(np.float32), vel.astype(np.float32), speed0.astype(np.float32), np.ones(m, bool))
    ours = social_accelerations(crowd, jnp.asarray(direction, jnp.float32), jnp.asarray(pos - nearest, jnp.float32),
                                FAR, jnp.zeros(2), p)
    for term in ("driving", "pedestrians", "walls"):
        scale = np.abs(theirs[term]).max()
        assert scale > 1e-2, term
        np.testing.assert_allclose(np.asarray(ours[term]), theirs[term], atol=0.02 * scale, rtol=0.02, err_msg=term)


@pytest.mark.parametrize("name", EVAL_BUILDINGS)
def test_forty_pedestrians_keep_walking_in_every_evaluation_building(name):
    p = social_force_params(make_params("p2p"))
    live = crowd_liveness(get_world(name), p, n=40, steps=500, substeps=make_config("p2p").ped_substeps)
    assert live["median_speed"] >= 0.5
    assert live["min_wall_distance"] >= 0.5 * PED_DEFAULTS["ped_wall_stop"]  # no centre ever inside (or at) a wall
    assert live["overlap_fraction"] < 0.01
    assert live["max_speed"] <= PED_DEFAULTS["ped_vmax_factor"] * (PED_DEFAULTS["ped_speed_mean"] + 5 * PED_DEFAULTS["ped_speed_std"])


def _room_env(n: int, **params):
    """(env, params, world) of the empty 12 x 12 m room with n pedestrian slots."""
    from autorl_nav.sim.grid import WorldConfig
    from autorl_nav.sim.procedural import empty_room

    world = get_world(empty_room(12.0, 12.0), WorldConfig(path_min_m=5.0, path_max_m=10.0, n_paths=16))
    return NavEnv(make_config("p2p", n_pedestrians=n)), make_params("p2p", sigma_lidar=0.0, **params), world


def test_inactive_slots_change_nothing():
    bare, params, world = _room_env(0)
    slots, params0, _ = _room_env(8, ped_count=0)
    key = jax.random.key(3)
    s1, o1 = bare.reset(key, params, world)
    s2, o2 = slots.reset(key, params0, world)
    assert np.array_equal(np.asarray(o1), np.asarray(o2))
    for i in range(5):
        k = jax.random.fold_in(key, i)
        s1, o1, r1, *_ = bare.step(k, s1, jnp.array([0.5, 0.2]), params, world)
        s2, o2, r2, *_ = slots.step(k, s2, jnp.array([0.5, 0.2]), params0, world)
        assert np.array_equal(np.asarray(o1), np.asarray(o2)) and float(r1) == float(r2)


def _facing(env, params, world, gap: float, ped_vel=(0.0, 0.0)):
    """A state with the robot at (3, 6) heading +x and one pedestrian `gap` [m] ahead of its disc, moving at
    ped_vel and wanting to stand (desired speed 0)."""
    scn = Scenario(pose=jnp.array([3.0, 6.0, 0.0]), goal=jnp.array([9.0, 6.0]), path=jnp.zeros((48, 2)),
                   path_len=jnp.int32(2))
    state, _ = env.reset_to(jax.random.key(0), params, world, scn)
    x = 3.0 + env.cfg.robot_radius + gap + float(params.ped_radius)
    c = state.crowd
    crowd = c._replace(pos=c.pos.at[0].set(jnp.array([x, 6.0])), vel=c.vel.at[0].set(jnp.asarray(ped_vel)),
                       speed0=jnp.zeros_like(c.speed0), active=jnp.arange(c.pos.shape[0]) < 1)
    return state._replace(crowd=crowd)


def test_the_lidar_sees_a_pedestrian_at_its_disc():
    env, params, world = _room_env(4, ped_count=1)
    state = _facing(env, params, world, gap=1.0)
    ranges = np.asarray(env.lidar(state, world))
    centre = len(ranges) // 2  # 64 beams: the two middle ones straddle the heading
    assert ranges[centre] == pytest.approx(env.cfg.robot_radius + 1.0, abs=0.02)
    walls = np.asarray(env.lidar(state._replace(crowd=state.crowd._replace(active=jnp.zeros(4, bool))), world))
    assert walls[centre] > 4.0  # without it the beam reaches the far wall


def test_driving_into_a_pedestrian_is_a_pedestrian_collision_not_a_wall_collision():
    env, params, world = _room_env(4, ped_count=1, ped_v0=0.0, ped_robot_v0=0.0, ped_fluctuation=0.0,
                                   sigma_v=0.0, sigma_omega=0.0)
    state = _facing(env, params, world, gap=0.1)
    state, _, reward, terminated, _, info = env.step(jax.random.key(1), state, jnp.array([1.0, 0.0]), params, world)
    assert bool(info.collision) and bool(info.ped_collision) and not bool(info.wall_collision)
    assert bool(terminated)  # default params end the episode at a collision
    assert float(info.terms["collision"]) == 1.0
    far = _facing(env, params, world, gap=2.0)
    _, _, _, terminated, _, info = env.step(jax.random.key(1), far, jnp.array([1.0, 0.0]), params, world)
    assert not bool(info.collision) and not bool(terminated)


def test_a_pedestrian_walking_at_the_robot_gives_way():
    """Pedestrians react to the robot only through the repulsive term: one walking straight at a standing robot
    turns or stops before contact; with that term off, it walks into it."""
    for robot_v0, contact in ((8.0, False), (0.0, True)):
        env, params, world = _room_env(4, ped_count=1, ped_v0=0.0, ped_fluctuation=0.0, ped_robot_v0=robot_v0)
        state = _facing(env, params, world, gap=3.0, ped_vel=(-1.0, 0.0))
        # its route: from where it stands straight through the robot to the room's far side
        routes = world.ped_routes.at[0, 1, :2].set(jnp.array([[8.0, 6.0], [0.8, 6.0]]))
        w = world._replace(ped_routes=routes, ped_route_len=world.ped_route_len.at[0, 1].set(2))
        state = state._replace(crowd=state.crowd._replace(src=jnp.zeros(4, jnp.int32), dst=jnp.ones(4, jnp.int32),
                                                          wp=jnp.ones(4, jnp.int32), speed0=jnp.ones(4)))
        gaps, step = [], jax.jit(env.step)
        for i in range(30):
            state, _, _, _, _, info = step(jax.random.key(i), state, jnp.zeros(2), params, w)
            gaps.append(float(jnp.linalg.norm(state.crowd.pos[0] - state.pose[:2])) - 0.3 - env.cfg.robot_radius)
        assert (min(gaps) <= 0.0) == contact, (robot_v0, min(gaps))


def test_the_same_key_gives_the_same_crowd():
    world = get_world("train_gdc3_wing")
    p = social_force_params(make_params("p2p"))
    run = jax.jit(lambda k: crowd_step(k, crowd_reset(k, 40, jnp.int32(25), world, FAR[None], 1.0, p), world,
                                       FAR, jnp.zeros(2), p, 0.2, 4))
    a, b, c = run(jax.random.key(7)), run(jax.random.key(7)), run(jax.random.key(8))
    assert all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(a, b))
    assert not np.array_equal(np.asarray(a.pos), np.asarray(c.pos))
    assert int(a.active.sum()) == 25


@pytest.mark.parametrize("task", ["p2p", "pf"])
def test_gym_envs_run_and_render_pedestrians(task):
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    from autorl_nav.env.render import PED

    env = gym.make(f"autorl_nav/{task.upper()}-v0", config={"n_pedestrians": 40}, params={"ped_count": 20},
                   render_mode="rgb_array").unwrapped
    check_env(env, skip_render_check=True)
    env.reset(seed=0)
    _, _, _, _, info = env.step(env.action_space.sample())
    assert {"wall_collision", "ped_collision"} <= set(info)
    frame = env.render()
    assert np.all(frame == np.array(PED, np.uint8), axis=-1).sum() > 20  # red discs are drawn


def test_a_new_episode_moves_only_the_pedestrians_near_its_start_and_goal():
    world = get_world("train_gdc3_wing")
    p = social_force_params(make_params("p2p"))
    crowd = crowd_reset(jax.random.key(2), 40, jnp.int32(40), world, FAR[None], 1.0, p)
    avoid = crowd.pos[:2] + 0.2  # a start and a goal right next to pedestrians 0 and 1
    near = np.asarray(jnp.min(jnp.linalg.norm(crowd.pos[:, None] - avoid, axis=-1), axis=-1) < 1.0)
    assert near[:2].all() and not near.all()
    after = clear_start(jax.random.key(3), crowd, world, avoid, 1.0)
    gap = np.asarray(jnp.min(jnp.linalg.norm(after.pos[:, None] - avoid, axis=-1), axis=-1))
    assert (gap[near] >= 1.0).mean() > 0.5  # one try each: most of the near ones land clear
    assert np.array_equal(np.asarray(after.pos)[~near], np.asarray(crowd.pos)[~near])  # the others walk on
    assert np.array_equal(np.asarray(after.active), np.asarray(crowd.active))
    assert np.array_equal(np.asarray(after.dst), np.asarray(crowd.dst))  # moved along their own routes


def test_a_training_crowd_draws_its_size_per_episode(room_world):
    env = NavEnv(make_config("p2p", n_pedestrians=6, ped_count_min=2))
    params = make_params("p2p")
    keys = jax.random.split(jax.random.key(1), 300)
    state, _ = jax.vmap(lambda k: env.reset(k, params, room_world))(keys)
    counts = np.asarray(state.crowd.active.sum(-1))
    assert set(counts.tolist()) == set(range(2, 7))
    ended = state._replace(done=jnp.ones_like(state.done))
    step = jax.vmap(lambda k, s: env.autoreset_step(k, s, jnp.zeros(2), params, room_world))
    again = np.asarray(step(jax.random.split(jax.random.key(2), 300), ended)[0].crowd.active.sum(-1))
    assert (again != counts).mean() > 0.5  # every new episode draws its own
    with pytest.raises(ValueError, match="ped_count_min"):
        make_config("p2p", n_pedestrians=3, ped_count_min=4)
