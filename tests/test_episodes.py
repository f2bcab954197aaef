"""The one evaluation path (eval/episodes.py): per-episode time limits, the same episodes by either entry point,
and the one actor adapter (policies/networks.actor_policy)."""

import jax
import jax.numpy as jnp
import numpy as np

from autorl_nav.env.config import eval_params, make_config, make_params
from autorl_nav.env.env import NavEnv
from autorl_nav.eval.episodes import episode_keys, outcomes, rollout_batch, run_episodes, scenarios, summarize
from autorl_nav.policies.apf import apf_policy
from autorl_nav.policies.networks import actor_policy, init_actor, obs_scale
from autorl_nav.train.config import make_train_config
from autorl_nav.train.evaluate import rollouts


def test_each_episode_ends_at_its_own_limit_and_run_episodes_is_the_batch_at_the_full_limit(room_world):
    cfg = make_config("p2p")
    env, params = NavEnv(cfg), eval_params(make_params("p2p"), 40)
    scns = scenarios(env, params, room_world, 3)
    limits = jnp.array([5, 12, 40], params.max_steps.dtype)
    short = jax.jit(lambda s, k, lim: rollout_batch(env, apf_policy(cfg), params, room_world, s, k, lim, 40))(
        scns, episode_keys(3), limits)
    full = run_episodes(env, apf_policy(cfg), params, room_world, scns, 40)
    assert np.all(np.asarray(short.length) <= np.asarray(limits)) and int(short.length[0]) == 5
    np.testing.assert_array_equal(np.asarray(short.poses[0, :6]), np.asarray(full.poses[0, :6]))  # the same start
    np.testing.assert_array_equal(np.asarray(short.poses[2]), np.asarray(full.poses[2]))  # the full limit: the same
    s = summarize(full)
    assert s.episodes == 3 and s.steps == float(np.asarray(outcomes(full).steps).mean())


def test_the_trainers_rollouts_are_the_actor_policy_on_the_batch(room_world):
    cfg = make_train_config("p2p", eval_episodes=2, eval_max_steps=15)
    actor = init_actor(jax.random.key(1), cfg.env.obs_dim, cfg.actor_widths)
    params = eval_params(make_params("p2p"), 15)
    scns = scenarios(NavEnv(cfg.env), params, room_world, 2)
    policy = actor_policy(actor, obs_scale(cfg.env), [cfg.env.v_min, -cfg.env.w_max], [cfg.env.v_max, cfg.env.w_max],
                          "ddpg")
    want = run_episodes(NavEnv(cfg.env), policy, params, room_world, scns, 15, seed=77)
    got = jax.jit(lambda a: rollouts(cfg, a, params, room_world, scns, seed=77))(actor)
    np.testing.assert_array_equal(np.asarray(got.actions), np.asarray(want.actions))
    assert policy.name == "ddpg" and np.all(np.asarray(got.actions)[..., 0] >= cfg.env.v_min)
