"""DDPG's options beyond the paper (TD3's twin critics and delayed actor, LayerNorm in the critic): they pass the
probe environments with known Q, do what they say, stay out of the paper's runs, and are refused where they do not
apply."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from autorl_nav.env.config import make_config
from autorl_nav.policies.networks import critic_apply, critic_features_first, init_critic, obs_scale
from autorl_nav.train.config import DDPG_OPTIONS, TrainConfig, make_hparams, make_train_config
from autorl_nav.train.ddpg import draw_batch, gradient_step, network_inputs, q_values, update
from autorl_nav.train.run_dir import config_dict
from tests.test_ddpg import TINY, _train_updates, probe_chain

OPTIONS = {"td3": dict(twin_critics=True, policy_delay=2),  # LayerNorm alone: test_a_layer_normalized_critic...
           "all": dict(twin_critics=True, policy_delay=2, critic_layernorm=True)}


def _q(cfg, critic, obs, actions, scale) -> np.ndarray:
    """(C, B) every critic's Q (C = 2 with twin critics)."""
    q = lambda c: critic_apply(c, obs, actions, scale, cfg.critic_layernorm)
    return np.asarray(jax.vmap(q)(critic) if cfg.twin_critics else q(critic)[None])


@pytest.mark.parametrize("options", [pytest.param("td3", marks=pytest.mark.slow), "all"])  # all: TD3 and LayerNorm
@pytest.mark.parametrize("case", ["one_step", "two_step"])
def test_the_options_learn_the_known_q_of_probe_environments(case, options, room_world):
    """DDPG's probes (tests/test_ddpg.py): every critic learns Q = 1 of a one-step episode, and gamma, 1 of a
    two-step chain."""
    cfg = TrainConfig(env=make_config("p2p", history=1), **{**TINY, "buffer_size": 3 * 4 * 50, "batch_size": 128},
                      **OPTIONS[options])
    hp = make_hparams("p2p", gamma=0.9, critic_lr=3e-3, actor_lr=1e-6, target_noise=0.2)
    st, checks = probe_chain(cfg, hp, room_world, case)
    st = _train_updates(cfg, hp, st, 3000 * cfg.policy_delay)  # as many target updates as the paper's DDPG makes
    actions = jnp.zeros((16, 2))  # the replay's: off them, the normalized critics extrapolate further
    for obs, q in checks:
        got = _q(cfg, st.critic, jnp.tile(jnp.asarray(obs), (16, 1)), actions, jnp.asarray(obs_scale(cfg.env)))
        assert got.shape[0] == (2 if cfg.twin_critics else 1)
        assert np.allclose(got, q, atol=0.05), (case, q, got)


def _same(x, y) -> bool:
    return all(np.array_equal(np.asarray(p), np.asarray(q)) for p, q in zip(jax.tree.leaves(x), jax.tree.leaves(y)))


def test_a_delayed_actor_and_the_targets_change_every_policy_delay_th_update(room_world):
    cfg = TrainConfig(env=make_config("p2p", history=1), **{**TINY, "buffer_size": 3 * 4 * 50}, policy_delay=3)
    hp = make_hparams("p2p", actor_lr=1e-2, critic_lr=1e-2)
    st = probe_chain(cfg, hp, room_world, "two_step")[0]
    step = jax.jit(lambda s, k: update(cfg, hp, s, k))
    for i in range(7):
        new, _ = step(st, jax.random.key(i))
        assert not _same(new.critic, st.critic)  # the critic learns at every update
        moved = int(st.updates) % 3 == 0
        assert _same(new.actor, st.actor) != moved and _same(new.actor_target, st.actor_target) != moved, i
        assert _same(new.critic_target, st.critic_target) != moved, i
        st = new


def test_twin_critics_bootstrap_from_the_smaller_target_q(room_world):
    """Raising the second target critic's Q leaves the critic loss as it is (the first is smaller everywhere);
    lowering it below the first changes the loss."""
    cfg = TrainConfig(env=make_config("p2p", history=1), **{**TINY, "buffer_size": 3 * 4 * 50, "n_step": 1},
                      twin_critics=True)  # one-step targets: A's bootstraps from B
    hp = make_hparams("p2p")
    st = probe_chain(cfg, hp, room_world, "two_step")[0]
    batch = draw_batch(cfg, hp, st, jax.random.key(0))

    def shifted(delta):
        last = st.critic_target["joint"][-1]
        bias = last["b"].at[1].add(delta)
        target = {**st.critic_target, "joint": [*st.critic_target["joint"][:-1], {**last, "b": bias}]}
        return st._replace(critic_target=target)

    _, next_obs = network_inputs(cfg, batch)
    q = np.asarray(q_values(cfg, st.critic_target, next_obs, batch.actions.T))
    assert q.shape == (2, cfg.batch_size) and not np.allclose(q[0], q[1])  # two critics, initialized apart
    assert np.abs(q).max() < 1.0  # so a shift of 100 puts the second above or below the first everywhere
    step = jax.jit(lambda s: gradient_step(cfg, hp, s, batch, jax.random.key(1))[1])
    loss = lambda delta: float(step(shifted(delta))[0])
    assert loss(100.0) == loss(200.0)
    assert loss(-100.0) > 10 * loss(100.0)


def test_a_layer_normalized_critic_standardizes_every_hidden_layer():
    critic = init_critic(jax.random.key(0), 12, (16, 8), (8, 4))
    obs, act = jax.random.normal(jax.random.key(1), (32, 12)), jax.random.uniform(jax.random.key(2), (32, 2))
    plain, normed = (critic_apply(critic, obs, act, 1.0, norm) for norm in (False, True))
    assert not np.allclose(plain, normed)
    # a constant shift of the embedding's first pre-activations is normalized away
    shifted = {**critic, "embed": [{**critic["embed"][0], "b": critic["embed"][0]["b"] + 5.0}, *critic["embed"][1:]]}
    np.testing.assert_allclose(critic_apply(shifted, obs, act, 1.0, True), normed, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(critic_features_first(critic, obs.T, act.T, True), normed, rtol=1e-5, atol=1e-5)


def test_the_paper_runs_files_do_not_name_the_options_and_other_runs_do():
    paper = config_dict(make_train_config("p2p", "paper"))
    assert not set(DDPG_OPTIONS) & set(paper)
    doc = config_dict(make_train_config("p2p", twin_critics=True, policy_delay=2))
    assert (doc["twin_critics"], doc["policy_delay"]) == (True, 2) and "critic_layernorm" not in doc


@pytest.mark.parametrize("options, words", [
    (dict(policy_delay=0), "TrainConfig.policy_delay out of range"),
    (dict(algo="ppo", twin_critics=True), "twin_critics is an option of DDPG's JAX update only"),
    (dict(update_backend="torch", critic_layernorm=True), "critic_layernorm is an option of DDPG's JAX update"),
])
def test_options_that_do_not_apply_are_refused_naming_the_field(options, words):
    with pytest.raises(ValueError, match=words):
        make_train_config("p2p", **options)
