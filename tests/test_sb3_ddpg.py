"""bench/sb3_ddpg.py: SB3 DDPG set up as ours; its actor and critic compute what ours compute from the same weights."""

import sys
from pathlib import Path

import gymnasium as gym
import jax
import numpy as np
import pytest

import autorl_nav  # noqa: F401
from autorl_nav.policies.networks import actor_apply, critic_apply, init_actor, init_critic, obs_scale
from autorl_nav.sim.procedural import empty_room
from autorl_nav.train.config import make_hparams, make_train_config

sb3 = pytest.importorskip("stable_baselines3")
import torch  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from sb3_ddpg import FINAL_SCALE, PenalizedTanh, sb3_ddpg  # noqa: E402

CFG = make_train_config("p2p", actor_widths=(7, 6, 5), critic_embed=(9, 4), critic_joint=(8, 3))


def _model(cfg, n_envs=4, nets="ours", preact_penalty=False):
    """SB3 DDPG set up as ours in an empty 10 x 10 m room."""
    return sb3_ddpg(cfg, make_hparams("p2p", explore_sigma=0.3, preact_penalty=0.5),
                    lambda: gym.make("autorl_nav/P2P-v0", map=empty_room(10, 10)), n_envs, nets,
                    preact_penalty=preact_penalty)


def _load(linears, layers):
    """Copy our (n_in, n_out) weights into torch Linear layers, in order."""
    assert [tuple(m.weight.shape[::-1]) for m in linears] == [layer["w"].shape for layer in layers]
    with torch.no_grad():
        for m, layer in zip(linears, layers):
            m.weight.copy_(torch.from_numpy(np.array(layer["w"]).T))
            m.bias.copy_(torch.from_numpy(np.array(layer["b"])))


def _linears(module):
    return [m for m in module.modules() if isinstance(m, torch.nn.Linear)]


@pytest.mark.parametrize("embed", [(9, 4), ()])
def test_sb3_networks_match_ours_given_the_same_weights(embed):
    cfg = make_train_config("p2p", actor_widths=(7, 6, 5), critic_embed=embed, critic_joint=(8, 3))
    model = _model(cfg)
    actor = init_actor(jax.random.key(0), cfg.env.obs_dim, cfg.actor_widths)
    critic = init_critic(jax.random.key(1), cfg.env.obs_dim, cfg.critic_embed, cfg.critic_joint)
    _load(_linears(model.actor.mu), actor)
    _load(_linears(model.critic.q_networks[0]), critic["embed"] + critic["joint"])
    rng = np.random.default_rng(0)
    obs = rng.uniform(0, 8, (5, cfg.env.obs_dim)).astype(np.float32)  # raw metres, as the env gives them
    act = rng.uniform(-1, 1, (5, 2)).astype(np.float32)
    scale = obs_scale(cfg.env)
    with torch.no_grad():
        u = model.actor(torch.from_numpy(obs)).numpy()
        q = model.critic.q1_forward(torch.from_numpy(obs), torch.from_numpy(act)).numpy()[:, 0]
    np.testing.assert_allclose(u, actor_apply(actor, obs, scale), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(q, critic_apply(critic, obs, act, scale), rtol=1e-5, atol=1e-6)


def test_sb3_output_layers_start_small_and_targets_equal_the_nets():
    model = _model(CFG)
    for net, target in ((model.actor.mu, model.actor_target.mu), (model.critic, model.critic_target)):
        last = _linears(net)[-1]
        assert last.weight.abs().max() <= FINAL_SCALE and last.bias.abs().max() <= FINAL_SCALE
        assert _linears(net)[0].weight.abs().max() > 10 * FINAL_SCALE  # hidden layers keep +-1/sqrt(fan-in)
        for a, b in zip(net.parameters(), target.parameters()):
            assert torch.equal(a, b)
    assert len(model.critic.q_networks) == 1  # DDPG: one critic


def test_sb3_ddpg_takes_our_settings_and_update_ratio():
    cfg = make_train_config("p2p", batch_size=32, buffer_size=4096, learning_starts=100, n_step=2, n_envs=8,
                            updates_per_iter=2)
    model = _model(cfg)  # 4 envs: one update per vector step, 2 per 8 env steps as ours
    assert (model.n_envs, model.gradient_steps, model.train_freq.frequency) == (4, 1, 1)
    assert (model.batch_size, model.buffer_size, model.learning_starts, model.n_steps) == (32, 4096, 100, 2)
    np.testing.assert_allclose(model.action_noise._sigma, [0.3, 0.3])
    stock = _model(cfg, n_envs=8, nets="stock")
    assert stock.gradient_steps == 2
    assert [m.in_features for m in _linears(stock.critic)][0] == cfg.env.obs_dim + 2  # the action at the input
    with pytest.raises(ValueError, match="n_envs 3"):
        _model(cfg, n_envs=3)
    with pytest.raises(ValueError, match="nets"):
        _model(cfg, nets="wide")
    with pytest.raises(ValueError, match="stock"):
        _model(cfg, nets="stock", preact_penalty=True)


def test_the_penalized_tanh_adds_our_tanh_input_penalty_to_the_actor_loss():
    model = _model(CFG, preact_penalty=True)
    assert isinstance(model.actor.mu[-1], PenalizedTanh) and model.actor.mu[-1].weight == 0.5
    obs = torch.from_numpy(np.random.default_rng(1).uniform(0, 8, (6, CFG.env.obs_dim)).astype(np.float32))

    def grads(loss):
        model.actor.zero_grad()
        loss().backward()
        return [p.grad.clone() for p in model.actor.parameters()]

    pre = lambda: model.actor.mu[:-1](model.actor.extract_features(obs, model.actor.features_extractor))
    penalized = grads(lambda: -model.critic.q1_forward(obs, model.actor(obs)).mean())
    explicit = grads(lambda: -model.critic.q1_forward(obs, torch.tanh(pre())).mean() + 0.5 * (pre() ** 2).mean())
    plain = grads(lambda: -model.critic.q1_forward(obs, torch.tanh(pre())).mean())
    for a, b in zip(penalized, explicit):
        torch.testing.assert_close(a, b)
    assert not all(torch.allclose(a, b) for a, b in zip(penalized, plain))


def test_learning_writes_no_log_folder(tmp_path, monkeypatch):
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))  # where SB3 puts its SB3-<date> folder when unconfigured
    cfg = make_train_config("p2p", batch_size=16, buffer_size=512, learning_starts=8, n_envs=4, updates_per_iter=4,
                            actor_widths=(7, 6, 5), critic_embed=(9, 4), critic_joint=(8, 3))
    model = _model(cfg)
    model.learn(32)
    assert model.num_timesteps == 32
    assert list(tmp_path.glob("SB3-*")) == []
