"""The learners train() runs, behind one interface: init and chunk of one agent (vmapped over a population by the
loop), its deterministic actor for evaluation and saving, and the statistics a chunk reports."""

from __future__ import annotations

import jax.numpy as jnp

from autorl_nav.env.env import NavEnv
from autorl_nav.policies.networks import obs_scale
from autorl_nav.sim.grid import World
from autorl_nav.train import ddpg, ppo
from autorl_nav.train.config import TrainConfig

LOSS_COLUMNS = {"ddpg": ("critic_loss", "actor_loss", "q_mean"),  # ChunkStats fields after the episode counts
                "ppo": ("policy_loss", "value_loss", "entropy")}


def ppo_config(cfg: TrainConfig) -> ppo.PPOConfig:
    """PPO's core settings of a TrainConfig; the critic is one MLP over the critic_embed then critic_joint widths."""
    return ppo.PPOConfig(n_envs=cfg.n_envs, n_steps=cfg.rollout_steps, epochs=cfg.epochs, minibatches=cfg.minibatches,
                         actor_widths=cfg.actor_widths, critic_widths=(*cfg.critic_embed, *cfg.critic_joint),
                         value_clip=cfg.value_clip, iters_per_chunk=cfg.iters_per_chunk)


def init(cfg: TrainConfig, hp, world: World, key):
    """A fresh agent of cfg's learner (hp: Hparams for DDPG, PPOHparams for PPO)."""
    if cfg.algo == "ppo":
        return ppo.init_ppo(ppo_config(cfg), ppo.nav_task(NavEnv(cfg.env), world), hp, key)
    return ddpg.init_agent(cfg, hp, world, key)


def chunk(cfg: TrainConfig, hp, world: World, state):
    """iters_per_chunk iterations of one agent: (state, ChunkStats of that learner)."""
    if cfg.algo == "ppo":
        return ppo.chunk(ppo_config(cfg), ppo.nav_task(NavEnv(cfg.env), world), hp, state)
    return ddpg.chunk(cfg, hp, world, state)


def actor(cfg: TrainConfig, state) -> tuple[list, jnp.ndarray]:
    """(layers, (obs_dim,) input scale) of one agent's deterministic actor, tanh(mlp(layers, obs * scale))."""
    if cfg.algo == "ppo":
        return ppo.deterministic_actor(state)
    return state.actor, jnp.asarray(obs_scale(cfg.env))


def replay_memory(state):
    """The agent's replay memory (DDPG), or None (PPO keeps none)."""
    return getattr(state, "replay", None)
