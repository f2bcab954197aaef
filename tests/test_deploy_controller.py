"""The NumPy deployment controller against the simulator: on recorded episodes its observations and commands
equal the JAX policy's within 1e-5."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from autorl_nav.deploy.controller import Controller
from autorl_nav.env.config import eval_params, make_params
from autorl_nav.env.env import NavEnv
from autorl_nav.env.state import Scenario
from autorl_nav.env.world_cache import get_world
from autorl_nav.policies.registry import BUNDLED, saved_policy
from autorl_nav.sim.grid import WorldConfig
from autorl_nav.sim.procedural import empty_room

QUIET = dict(sigma_lidar=0.0, sigma_v=0.0, sigma_omega=0.0, sigma_localize=0.0)  # the controller sees the truth


def _world(task: str):
    """P2P: the training building; PF: an empty room (the bundled PF policy crashes in buildings, and the waypoint
    bookkeeping needs an episode that follows its path)."""
    if task == "p2p":
        return get_world("train_gdc3_wing")
    return get_world(empty_room(12.0, 12.0), WorldConfig(path_min_m=5.0, path_max_m=10.0, n_paths=16))


def _episode(name: str, seed: int, steps: int = 120):
    """A simulated episode of a bundled policy: (true pose, the newest frame's ranges, observation, action) per
    step, and its scenario and params. (The ranges come from the observation itself: the same lidar compiled in
    another program rounds differently, by up to 1e-5 m.)"""
    cfg, policy = saved_policy(BUNDLED / name)
    env, world = NavEnv(cfg), _world(cfg.task)
    params = eval_params(make_params(cfg.task, **QUIET))
    scn = env.sample_scenario(jax.random.key(seed), params, world)
    if cfg.task == "pf":  # the room's 8 m straight path, which this policy follows to its end
        path = jnp.zeros_like(scn.path).at[:].set(jnp.array([10.0, 6.0])).at[0].set(jnp.array([2.0, 6.0]))
        scn = Scenario(pose=jnp.array([2.0, 6.0, 0.0]), goal=path[1], path=path, path_len=jnp.int32(2))
    state, obs = env.reset_to(jax.random.key(seed + 1), params, world, scn)
    step, act = jax.jit(env.step), jax.jit(policy.act)
    carry, out = policy.init(jax.random.key(0)), []
    for t in range(steps):
        action, carry = act(carry, obs, jax.random.key(t))
        newest = np.asarray(obs)[-cfg.frame_dim:]
        out.append((np.asarray(state.pose), newest[: cfg.n_beams], np.asarray(obs), np.asarray(action)))
        state, obs, _, term, trunc, _ = step(jax.random.key(1000 + t), state, action, params, world)
        if bool(term | trunc):
            break
    return out, scn, params


@pytest.mark.parametrize("name,seed", [("ddpg_hand_p2p", 3), ("ddpg_hand_p2p", 4), ("ddpg_hand_pf", 5)])
def test_the_controller_repeats_the_simulated_policy(name, seed):
    steps, scn, params = _episode(name, seed)
    seen, driver = (Controller(str(BUNDLED / name), wp_spacing=float(params.wp_spacing),
                               wp_radius=float(params.wp_radius)) for _ in range(2))
    for ctl in (seen, driver):
        if ctl.task == "p2p":
            ctl.set_goal(np.asarray(scn.goal))
        else:
            ctl.set_path(np.asarray(scn.path)[: int(scn.path_len)])
    assert len(steps) > 10
    for pose, ranges, obs, action in steps:
        assert np.abs(seen.observation(ranges, pose) - obs).max() < 1e-5
        assert np.abs(np.array(driver.command(ranges, pose)) - action).max() < 1e-5
    if seen.task == "pf":
        assert seen.next_wp >= 4  # the waypoint bookkeeping was exercised


def test_the_controller_refuses_what_it_cannot_drive():
    p2p = Controller(str(BUNDLED / "ddpg_hand_p2p"))
    with pytest.raises(ValueError, match="no goal or path yet"):
        p2p.command(np.full(64, 5.0), np.zeros(3))
    with pytest.raises(ValueError, match="set_goal is for a P2P policy"):
        Controller(str(BUNDLED / "ddpg_hand_pf"), 1.0, 0.5).set_goal([1.0, 2.0])
    p2p.set_goal([3.0, 0.0])
    with pytest.raises(ValueError, match="takes 64 ranges, got 10"):
        p2p.command(np.full(10, 5.0), np.zeros(3))
    v, w = p2p.command(np.full(64, 10.0), np.zeros(3))  # open space, goal 3 m straight ahead
    assert v > 0.3 and abs(w) < 0.5
