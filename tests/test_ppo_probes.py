"""PPO's core on probe environments with known optimal returns: a one-step bandit and a two-step discounted chain."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from autorl_nav.policies.networks import actor_apply, mlp
from autorl_nav.train.ppo import (ObsStats, PPOConfig, PPOHparams, Rollout, Task, chunk, deterministic_actor, gae,
                                  init_ppo, make_ppo_hparams, normalize, update_stats)

TARGET = jnp.array([0.5, -0.3])  # the optimal normalized action


class ProbeState(NamedTuple):
    t: jax.Array  # () int32 step of the episode
    done: jax.Array  # () bool


def probe_task(length: int) -> Task:
    """An episode of `length` steps, observation one_hot(t); reward 0 but at the last step 1 - |u - TARGET|^2
    (the optimal return from step t is gamma ** (length - 1 - t)); next-step autoreset."""

    def reset(key, params):
        return ProbeState(jnp.int32(0), jnp.bool_(False)), jax.nn.one_hot(0, length)

    def step(key, s, u, params):
        last = s.t == length - 1
        reward = jnp.where(last, 1.0 - jnp.sum((u - TARGET) ** 2), 0.0)
        nxt = ProbeState(jnp.where(last, 0, s.t + 1), last)
        fresh = ProbeState(jnp.int32(0), jnp.bool_(False))
        s2 = jax.tree.map(lambda a, b: jnp.where(s.done, a, b), fresh, nxt)
        no = jnp.bool_(False)
        return (s2, jax.nn.one_hot(s2.t, length), jnp.where(s.done, 0.0, reward), jnp.where(s.done, no, last), no,
                jnp.where(s.done, no, last))

    return Task(obs_dim=length, act_dim=2, reset=reset, step=step)


CFG = PPOConfig(n_envs=32, n_steps=8, epochs=4, minibatches=4, actor_widths=(16,), critic_widths=(16,),
                iters_per_chunk=150)


def trained(task: Task, hp: PPOHparams, seed: int = 0):
    """The state after one chunk of CFG on task."""
    st = init_ppo(CFG, task, hp, jax.random.key(seed))
    return jax.jit(lambda s: chunk(CFG, task, hp, s))(st)


def values(st, obs):
    """(N,) the critic's values of raw observations."""
    return mlp(st.net.critic, normalize(st.obs_stats, obs))[:, 0]


def test_bandit_finds_the_optimal_action_and_return():
    task = probe_task(1)
    st, stats = trained(task, make_ppo_hparams(lr=3e-3, gamma=0.9))
    layers, scale = deterministic_actor(st)
    u = actor_apply(layers, jnp.ones((1, 1)), scale)[0]
    np.testing.assert_allclose(u, TARGET, atol=0.05)
    assert float(values(st, jnp.ones((1, 1)))[0]) == pytest.approx(1.0, abs=0.1)
    assert int(stats.episodes) > 0 and not bool(st.diverged)


def test_chain_learns_the_discounted_values():
    task, gamma = probe_task(2), 0.8
    st, _ = trained(task, make_ppo_hparams(lr=3e-3, gamma=gamma, gae_lambda=0.9))
    v = values(st, jnp.eye(2))
    np.testing.assert_allclose(v, [gamma, 1.0], atol=0.1)  # bootstrapped across the first step, not the episode's end
    layers, scale = deterministic_actor(st)
    np.testing.assert_allclose(actor_apply(layers, jnp.eye(2)[1:], scale)[0], TARGET, atol=0.1)


def test_gae_stops_at_episode_ends_and_bootstraps_truncations():
    t, e = 4, 1
    z = jnp.zeros((t, e))
    roll = Rollout(obs=jnp.zeros((t, e, 1)), z=jnp.zeros((t, e, 2)), logp=z, value=jnp.full((t, e), 0.5),
                   reward=jnp.array([[1.0], [2.0], [0.0], [3.0]]),
                   terminated=jnp.array([[False], [True], [False], [False]]),
                   done=jnp.array([[False], [True], [False], [True]]), real=jnp.array([[True], [True], [False], [True]]))
    hp = make_ppo_hparams(gamma=0.5, gae_lambda=1.0)
    adv, ret = gae(hp, roll, last_value=jnp.array([10.0]))
    # lambda = 1: returns are discounted sums; the terminated step 1 does not bootstrap, the truncated step 3
    # bootstraps from the next value (10), and step 0's return stops at the episode's end (step 2 is masked)
    np.testing.assert_allclose(np.asarray(ret[:, 0])[[0, 1, 3]], [1.0 + 0.5 * 2.0, 2.0, 3.0 + 0.5 * 10.0], rtol=1e-6)
    np.testing.assert_allclose(adv[:, 0], ret[:, 0] - 0.5, rtol=1e-6)


def test_obs_stats_match_numpy_over_weighted_batches():
    rng = np.random.default_rng(0)
    a, b = rng.normal(3.0, 2.0, (50, 3)), rng.normal(-1.0, 0.5, (30, 3))
    w_b = np.r_[np.ones(20), np.zeros(10)]
    s = ObsStats(jnp.zeros(3), jnp.ones(3), jnp.float32(0.0))
    s = update_stats(update_stats(s, jnp.asarray(a), jnp.ones(50)), jnp.asarray(b), jnp.asarray(w_b))
    seen = np.concatenate([a, b[:20]])
    np.testing.assert_allclose(s.mean, seen.mean(0), rtol=1e-5)
    np.testing.assert_allclose(s.var, seen.var(0), rtol=1e-4)
    assert float(s.count) == 70


def test_same_key_same_bits_and_population_matches_separate_runs():
    task, hp = probe_task(2), make_ppo_hparams(lr=1e-3)
    cfg = PPOConfig(n_envs=8, n_steps=4, epochs=2, minibatches=2, actor_widths=(8,), critic_widths=(8,),
                    iters_per_chunk=2)
    run = jax.jit(lambda k: chunk(cfg, task, hp, init_ppo(cfg, task, hp, k))[0].net)
    keys = jax.random.split(jax.random.key(1), 2)
    one, again = run(keys[0]), run(keys[0])
    assert all(np.array_equal(x, y) for x, y in zip(jax.tree.leaves(one), jax.tree.leaves(again)))
    pop = jax.jit(jax.vmap(run))(keys)
    for i in range(2):
        sep = run(keys[i])
        for x, y in zip(jax.tree.leaves(sep), jax.tree.leaves(pop)):
            np.testing.assert_allclose(x, y[i], rtol=1e-5, atol=1e-6)


def test_bad_settings_name_the_field():
    with pytest.raises(ValueError, match="PPOConfig.minibatches"):
        PPOConfig(n_envs=10, n_steps=3, minibatches=4)
    with pytest.raises(ValueError, match="PPOHparams.clip_eps"):
        make_ppo_hparams(clip_eps=0.0)
