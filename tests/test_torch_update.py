"""The PyTorch population update computes what the JAX update computes, and guards divergence per agent."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

torch = pytest.importorskip("torch")

from autorl_nav.env.config import make_config  # noqa: E402
from autorl_nav.policies.networks import obs_scale  # noqa: E402
from autorl_nav.train import torch_update as tu  # noqa: E402
from autorl_nav.train.config import TrainConfig, make_hparams, stack_hparams  # noqa: E402
from autorl_nav.train.ddpg import init_agent, iteration, target_smoothing, update  # noqa: E402
from autorl_nav.train.replay import sample  # noqa: E402

CFG = TrainConfig(env=make_config("p2p"), n_envs=4, buffer_size=4_000, batch_size=64, updates_per_iter=0,
                  learning_starts=10**6, total_steps=4_000, iters_per_chunk=20)
K = 3


def _population(room_world):
    """K agents with different learning rates, penalties, target smoothing (none for agent 0) and seeds, after 60
    steps of random actions."""
    hp = stack_hparams([make_hparams("p2p", actor_lr=3e-4 * (i + 1), critic_lr=1e-3 / (i + 1),
                                     preact_penalty=0.1 * i, gamma=0.99 - 0.01 * i, target_noise=0.2 * i,
                                     target_noise_clip=0.3) for i in range(K)])
    st = jax.vmap(lambda h, k: init_agent(CFG, h, room_world, k))(hp, jax.random.split(jax.random.key(0), K))
    step = jax.jit(jax.vmap(lambda h, s: iteration(CFG, h, room_world, s)[0]))
    for _ in range(60):
        st = step(hp, st)
    return hp, st


def _batch(st, keys, gamma=None, n_step=1):
    """(K, B, ...) torch tensors of the batch each agent's JAX update draws with its key (its horizon last)."""
    gamma = jnp.ones(keys.shape[0]) if gamma is None else gamma
    b = jax.vmap(lambda rb, k, g: sample(rb, k, CFG.batch_size, CFG.env.history, n_step, g))(st.replay, keys, gamma)
    t = lambda x: torch.from_numpy(np.array(x, np.float32))
    return t(b.obs), t(b.actions), t(b.rewards), t(b.next_obs), t(b.terminated), t(b.weight), t(b.horizon)


@pytest.mark.parametrize("n_step", [1, 3])
def test_torch_update_matches_the_jax_update(room_world, n_step):
    hp, st = _population(room_world)
    pop, thp = tu.from_agents(st), tu.torch_hparams(hp)
    scale = torch.from_numpy(obs_scale(CFG.env))
    cfg = dataclasses.replace(CFG, n_step=n_step)
    jax_update = jax.jit(jax.vmap(lambda h, s, k: update(cfg, h, s, k)))
    for i in range(3):
        keys = jax.random.split(jax.random.key(10 + i), K)
        noise = jax.vmap(lambda h, k: target_smoothing(h, k, (CFG.batch_size, 2)))(hp, keys)
        assert np.abs(np.asarray(noise[0])).max() == 0 and 0 < np.abs(np.asarray(noise[1:])).max() <= 0.3
        *batch, horizon = _batch(st, keys, hp.gamma, n_step)
        assert horizon.max() == n_step  # n-step sums where the episode goes on
        losses_t = tu.update(pop, thp, *batch, scale, None, torch.from_numpy(np.array(noise)), horizon)
        st, losses_j = jax_update(hp, st, keys)
        assert np.allclose(losses_t.numpy(), np.asarray(losses_j), rtol=1e-4, atol=1e-5)
    for ours, ref in ((pop.nets.actor, st.actor), (pop.nets.embed, st.critic["embed"]),
                      (pop.target.joint, st.critic_target["joint"])):
        for got, want in zip(tu.to_numpy_layers(ours), ref):
            assert np.allclose(got["w"], np.asarray(want["w"]), atol=2e-5)
            assert np.allclose(got["b"], np.asarray(want["b"]), atol=2e-5)
    assert pop.actor_count.tolist() == np.asarray(st.actor_opt.count).tolist() == [3] * K


def test_a_diverging_agent_stops_and_the_others_go_on(room_world):
    hp, st = _population(room_world)
    pop, thp = tu.from_agents(st), tu.torch_hparams(hp)
    before = [w.clone() for w, _ in pop.nets.actor]
    obs, actions, rewards, next_obs, terminated, weight, _ = _batch(st, jax.random.split(jax.random.key(1), K))
    rewards[1] = float("nan")
    tu.update(pop, thp, obs, actions, rewards, next_obs, terminated, weight, torch.from_numpy(obs_scale(CFG.env)))
    assert pop.diverged.tolist() == [False, True, False]
    for w, w0 in zip((w for w, _ in pop.nets.actor), before):
        assert torch.equal(w[1], w0[1]) and not torch.equal(w[0], w0[0])
    assert all(torch.isfinite(w).all() for w, _ in pop.nets.actor)


def _chunk_pair(room_world):
    """One chunk of the same population from the same state, all-JAX and with PyTorch updates."""
    from autorl_nav.train.loop import _chunk, run_chunk

    cfg_j = dataclasses.replace(CFG, updates_per_iter=2, learning_starts=40, iters_per_chunk=25)
    cfg_t = dataclasses.replace(cfg_j, update_backend="torch")
    hp, st = _population(room_world)
    copy = lambda s: jax.tree.map(lambda a: jnp.array(a, copy=True), s)
    return _chunk(cfg_j, hp, room_world, copy(st)), run_chunk(cfg_t, hp, room_world, copy(st)), run_chunk(
        cfg_t, hp, room_world, copy(st))


def test_a_torch_chunk_follows_the_jax_chunk_and_repeats_bit_for_bit(room_world):
    (st_j, stats_j), (st_t, stats_t), (st_t2, _) = _chunk_pair(room_world)
    assert np.asarray(st_t.updates).tolist() == np.asarray(st_j.updates).tolist() == [2 * 25] * K  # learning from the first iteration (240 steps taken)
    assert np.array_equal(np.asarray(stats_t.episodes), np.asarray(stats_j.episodes))
    for a, b, c in zip(jax.tree.leaves(st_t.actor), jax.tree.leaves(st_j.actor), jax.tree.leaves(st_t2.actor)):
        assert np.allclose(np.asarray(a), np.asarray(b), atol=1e-4)  # same batches, same math, float rounding apart
        assert np.array_equal(np.asarray(a), np.asarray(c))  # same key, same result
    assert np.allclose(np.asarray(stats_t.critic_loss), np.asarray(stats_j.critic_loss), rtol=1e-3)
    for a, b in zip(jax.tree.leaves(st_t.critic_opt), jax.tree.leaves(st_j.critic_opt)):
        assert np.asarray(a).dtype == np.asarray(b).dtype and np.allclose(np.asarray(a), np.asarray(b), atol=1e-4)
