"""Task logic: PF densification and waypoint order, the true objectives, and reward shaping vs hacking."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from autorl_nav.env.config import make_config, make_params
from autorl_nav.env.env import NavEnv
from autorl_nav.env.state import Scenario
from autorl_nav.env.tasks import path_following as pf_task
from autorl_nav.env.tasks.path_following import densify
from autorl_nav.eval.rollout import rollout
from autorl_nav.policies.scripted import into_nearest_wall, spin_in_place, stand_still, straight_to_goal


def test_densify_spacing_ends_and_arc_lengths():
    path = jnp.array([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0], [3.0, 4.0]])
    pts, n, arc = densify(path, jnp.int32(3), jnp.float32(1.8), 32)
    n = int(n)
    pts, arc = np.asarray(pts), np.asarray(arc)
    assert n == 5  # 7 m at <= 1.8 m spacing: 4 gaps of 1.75 m
    assert np.allclose(pts[0], [0, 0]) and np.allclose(pts[n - 1], [3, 4]) and np.allclose(pts[n:], [3, 4])
    along = np.array([0, 1.75, 3.5, 5.25, 7.0])
    assert np.allclose(arc[:n], 7.0 - along, atol=1e-5)
    assert np.allclose(pts[1], [1.75, 0]) and np.allclose(pts[2], [3.0, 0.5])


def test_densify_caps_the_waypoint_count():
    path = jnp.array([[0.0, 0.0], [100.0, 0.0]])
    pts, n, _ = densify(path, jnp.int32(2), jnp.float32(1.0), 16)
    assert int(n) == 16 and np.allclose(np.asarray(pts)[-1], [100, 0])


def _pf_scenario(world, pts):
    v = world.paths.shape[1]
    path = jnp.tile(jnp.asarray(pts[-1]), (v, 1)).at[: len(pts)].set(jnp.asarray(pts))
    return Scenario(pose=jnp.array([pts[0][0], pts[0][1], 0.0]), goal=jnp.asarray(pts[-1]), path=path,
                    path_len=jnp.int32(len(pts)))


def test_pf_waypoints_are_reached_in_order_and_objective_counts_them(room_world):
    env = NavEnv(make_config("pf"))
    params = make_params("pf", sigma_v=0.0, sigma_omega=0.0, sigma_localize=0.0)
    o = np.asarray(room_world.origin)
    scn = _pf_scenario(room_world, [o + [2.0, 6.0], o + [9.0, 6.0]])
    state, _ = env.reset_to(jax.random.key(0), params, room_world, scn)
    assert int(state.task.next_wp) == 1 and int(state.task.n_eval) == 8  # 7 m at 1 m: 8 evaluation waypoints
    # jump the robot beyond waypoint 2 without passing waypoint 1: nothing past the first unreached counts
    far = state._replace(pose=jnp.array([o[0] + 4.0, o[1] + 6.0, 0.0]))
    far, *_ , info = env.step(jax.random.key(1), far, jnp.zeros(2), params, room_world)
    assert int(far.task.next_eval) == 1 and float(info.objective) == 0.0
    # drive along the path: objective rises to 1 and the episode ends at the last waypoint
    objectives = []
    for i in range(60):
        state, obs, r, te, tr, info = env.step(jax.random.key(i), state, jnp.array([1.0, 0.0]), params, room_world)
        objectives.append(float(info.objective))
        if bool(te):
            break
    assert bool(te) and bool(info.success) and objectives[-1] == 1.0
    assert np.all(np.diff(objectives) >= 0)


def _returns(task, world, policy_fn, ends, n=16):
    cfg = make_config(task)
    env, params = NavEnv(cfg), make_params(task, collision_ends_episode=ends)
    keys = jax.random.split(jax.random.key(7), n)
    scn = jax.vmap(env.sample_scenario, in_axes=(0, None, None))(keys, params, world)
    pol = policy_fn(cfg)
    tr = jax.jit(jax.vmap(lambda s, k: rollout(env, pol, params, world, s, k, 500)))(scn, keys)
    return np.asarray(tr.rewards.sum(-1)), np.asarray(tr.success)


@pytest.mark.parametrize("task", ["p2p", "pf"])
@pytest.mark.parametrize("ends", [True, False])
def test_reaching_the_goal_beats_standing_still_and_crashing(task, ends, room_world):
    goal, ok = _returns(task, room_world, straight_to_goal, ends)
    still, _ = _returns(task, room_world, stand_still, ends)
    crash, _ = _returns(task, room_world, into_nearest_wall, ends)
    assert ok.mean() >= 0.9  # the scripted policy does reach the goal in a free room
    assert goal.mean() > still.mean() and goal.mean() > crash.mean()
    assert goal.min() > np.median(still) and goal.min() > np.median(crash)


def test_the_hand_tuned_p2p_reward_makes_spinning_in_place_cost_more_than_standing_still(room_world):
    # the turning term is -|omega|: a positive weight penalizes it (a negative one paid for spinning)
    spin, _ = _returns("p2p", room_world, spin_in_place, True)
    still, _ = _returns("p2p", room_world, stand_still, True)
    assert np.all(spin < still - 1.0)  # 500 steps at 1 rad/s cost 0.01 each on top of the time penalty


def test_pf_vertex_targets_are_the_path_vertices_with_their_remaining_length():
    cfg = make_config("pf", pf_targets="vertices", max_waypoints=8)
    verts = jnp.array([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0], [3.0, 4.0], [3.0, 4.0]])
    scn = Scenario(pose=jnp.array([0.0, 0.0, 0.0]), goal=verts[2], path=verts, path_len=jnp.int32(3))
    ts = pf_task.init(cfg, make_params("pf"), scn)
    assert int(ts.n_waypoints) == 3 and np.allclose(ts.waypoints[:3], verts[:3])
    assert np.allclose(ts.waypoints[3:], verts[2]) and np.allclose(ts.arc[:3], [7.0, 4.0, 0.0])
    assert int(ts.next_wp) == 1  # the start counts as reached; the first target is vertex 1, 3 m ahead
    goal = pf_task.observe_goal(cfg, ts, scn.pose)
    assert np.allclose(goal[:2], [3.0, 0.0], atol=1e-6) and np.allclose(goal[2:], [5.0, np.arctan2(4.0, 3.0)], atol=1e-6)
    with pytest.raises(ValueError, match="pf_targets"):
        make_config("pf", pf_targets="nodes")
