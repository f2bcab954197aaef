"""Stable-Baselines3 DDPG set up as ours, for the benchmarks: our networks (autorl_nav.policies.networks:
observations scaled as ours, a critic that embeds the observation before the action joins, output layers that
start within +-3e-3) and our batch, buffer, update ratio, gamma, tau, learning rate, n-step returns and exploration.

Stock SB3 (nets="stock") feeds raw observations, joins the action at the critic's input and initializes every
layer +-1/sqrt(fan-in)."""

from __future__ import annotations

from typing import Callable

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import DDPG
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp
from stable_baselines3.td3.policies import TD3Policy
from torch import nn

from autorl_nav.policies.networks import FINAL_SCALE, obs_scale
from autorl_nav.train.config import Hparams, TrainConfig


class ScaledObs(BaseFeaturesExtractor):
    """(batch, obs_dim) observations times our fixed input scale (lidar / max_range, distance / 10 m, bearing / pi)."""

    def __init__(self, observation_space, scale: np.ndarray):
        super().__init__(observation_space, features_dim=len(scale))
        self.register_buffer("scale", torch.as_tensor(np.asarray(scale, np.float32)))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return obs * self.scale


class EmbedJoinQ(nn.Module):
    """Q(features, action): ReLU embedding of the features, then [embedding, action] through the joint MLP to 1."""

    def __init__(self, features_dim: int, action_dim: int, embed: tuple[int, ...], joint: list[int]):
        super().__init__()
        self.embed = nn.Sequential(*create_mlp(features_dim, embed[-1], list(embed[:-1])), nn.ReLU()) if embed \
            else nn.Identity()
        self.joint = nn.Sequential(*create_mlp((embed[-1] if embed else features_dim) + action_dim, 1, joint))

    def forward(self, features: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return self.joint(torch.cat([self.embed(features), actions], dim=1))


class EmbedJoinCritic(ContinuousCritic):
    """SB3's critic interface over EmbedJoinQ networks (net_arch is the joint part)."""

    def __init__(self, observation_space, action_space, net_arch: list[int], features_extractor, features_dim: int,
                 embed: tuple[int, ...] = (), n_critics: int = 1, **kwargs):
        super().__init__(observation_space, action_space, net_arch, features_extractor, features_dim,
                         n_critics=0, **kwargs)
        self.n_critics = n_critics
        for idx in range(n_critics):
            q_net = EmbedJoinQ(features_dim, action_space.shape[0], embed, net_arch)
            self.add_module(f"qf{idx}", q_net)
            self.q_networks.append(q_net)

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, ...]:
        with torch.set_grad_enabled(not self.share_features_extractor):
            features = self.extract_features(obs, self.features_extractor)
        return tuple(q_net(features, actions) for q_net in self.q_networks)

    def q1_forward(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            features = self.extract_features(obs, self.features_extractor)
        return self.q_networks[0](features, actions)


class _PenalizedTanhFn(torch.autograd.Function):
    """tanh whose backward adds the gradient of weight * mean(x**2): the actor loss plus our tanh-input penalty."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, weight: float) -> torch.Tensor:
        y = torch.tanh(x)
        ctx.save_for_backward(x, y)
        ctx.weight = weight
        return y

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        x, y = ctx.saved_tensors
        return grad * (1 - y**2) + 2 * ctx.weight * x / x.numel(), None


class PenalizedTanh(nn.Module):
    """The actor's tanh head with our tanh-input penalty (Hparams.preact_penalty); SB3 differentiates the actor only
    in its actor loss, so the penalty enters that loss alone."""

    def __init__(self, weight: float):
        super().__init__()
        self.weight = weight

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return _PenalizedTanhFn.apply(x, self.weight)


def _shrink_last_linear(module: nn.Module) -> None:
    """Re-draw the last Linear layer's weights and biases uniform +-FINAL_SCALE."""
    last = [m for m in module.modules() if isinstance(m, nn.Linear)][-1]
    with torch.no_grad():
        last.weight.uniform_(-FINAL_SCALE, FINAL_SCALE)
        last.bias.uniform_(-FINAL_SCALE, FINAL_SCALE)


class SameNetsPolicy(TD3Policy):
    """TD3Policy (SB3's DDPG policy) whose actor and critic are laid out and initialized as ours."""

    def __init__(self, *args, critic_embed: tuple[int, ...] = (), obs_scale: np.ndarray | None = None,
                 preact_penalty: float = 0.0, **kwargs):
        self.critic_embed, self.preact_penalty = tuple(critic_embed), preact_penalty
        super().__init__(*args, features_extractor_class=ScaledObs, features_extractor_kwargs={"scale": obs_scale},
                         **kwargs)

    def make_actor(self, features_extractor=None):
        actor = super().make_actor(features_extractor)
        _shrink_last_linear(actor.mu)
        if self.preact_penalty:
            assert isinstance(actor.mu[-1], nn.Tanh)
            actor.mu[-1] = PenalizedTanh(self.preact_penalty)
        return actor

    def make_critic(self, features_extractor=None):
        kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        critic = EmbedJoinCritic(embed=self.critic_embed, **kwargs).to(self.device)
        for q_net in critic.q_networks:
            _shrink_last_linear(q_net)
        return critic


def same_nets_kwargs(cfg: TrainConfig, preact_penalty: float = 0.0) -> dict:
    """policy_kwargs of SameNetsPolicy for a TrainConfig: its widths, its environment's input scale and the
    tanh-input penalty's weight (0: none, as SB3)."""
    return {"net_arch": {"pi": list(cfg.actor_widths), "qf": list(cfg.critic_joint)},
            "critic_embed": tuple(cfg.critic_embed), "obs_scale": obs_scale(cfg.env), "preact_penalty": preact_penalty}


def sb3_ddpg(cfg: TrainConfig, hp: Hparams, make_env: Callable[[], gym.Env], n_envs: int | None = None,
             nets: str = "ours", seed: int = 0, preact_penalty: bool = False) -> DDPG:
    """SB3 DDPG on n_envs copies of make_env() (default: cfg.n_envs) with cfg's batch, buffer, learning start,
    n-step returns and update ratio and hp's learning rate (the critic's, for both nets: SB3 has one), gamma, tau
    and exploration; nets "ours" (SameNetsPolicy) or "stock" (SB3's MlpPolicy of the same widths); preact_penalty
    adds hp's tanh-input penalty to the actor loss (ours only; stock SB3 DDPG has none)."""
    n_envs = n_envs or cfg.n_envs
    if (cfg.updates_per_iter * n_envs) % cfg.n_envs:
        raise ValueError(f"n_envs {n_envs}: the update ratio {cfg.updates_per_iter}/{cfg.n_envs} needs whole updates "
                         "per vector step")
    if nets == "ours":
        policy, policy_kwargs = SameNetsPolicy, same_nets_kwargs(cfg, float(hp.preact_penalty) * preact_penalty)
    elif nets == "stock" and not preact_penalty:
        policy = "MlpPolicy"
        policy_kwargs = {"net_arch": {"pi": list(cfg.actor_widths), "qf": [*cfg.critic_embed, *cfg.critic_joint]}}
    else:
        raise ValueError(f"nets must be 'ours' or 'stock' (the latter without the tanh-input penalty), not {nets!r}")
    noise = NormalActionNoise(np.zeros(2), np.full(2, float(hp.explore_sigma)))  # SB3 adds it in [-1, 1], as ours
    model = DDPG(policy, make_vec_env(make_env, n_envs=n_envs, seed=seed), learning_rate=float(hp.critic_lr),
                 batch_size=cfg.batch_size, buffer_size=cfg.buffer_size, learning_starts=cfg.learning_starts,
                 gamma=float(hp.gamma), tau=float(hp.tau), n_steps=cfg.n_step, train_freq=1,
                 gradient_steps=cfg.updates_per_iter * n_envs // cfg.n_envs, action_noise=noise,
                 policy_kwargs=policy_kwargs, seed=seed, device="cpu", verbose=0)
    model.set_logger(Logger(folder=None, output_formats=[]))  # else every learn() leaves an empty /tmp/SB3-<date>
    return model
