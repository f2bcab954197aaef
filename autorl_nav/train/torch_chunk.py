"""A training chunk whose DDPG updates run in PyTorch: JAX steps the environments, stores and samples (the same
keys as the all-JAX chunk), PyTorch updates the whole population; the AgentState is written back at the end."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import torch

from autorl_nav.policies.networks import obs_scale
from autorl_nav.sim.grid import World
from autorl_nav.train import torch_update as tu
from autorl_nav.train.config import Hparams, TrainConfig
from autorl_nav.train.ddpg import AgentState, ChunkStats, collect_and_sample

_collect = jax.jit(jax.vmap(collect_and_sample, in_axes=(None, 0, None, 0)), static_argnums=0, donate_argnums=3)


def _jax_layers(layers: list) -> list:
    """JAX layers [{"w": (K, n_in, n_out), "b": (K, n_out)}] (copies) from torch (w, b (K, 1, n_out))."""
    return [{k: jnp.asarray(v) for k, v in lay.items()} for lay in tu.to_numpy_layers(layers)]


def _jax_critic(embed: list, joint: list) -> dict:
    """The JAX critic tree."""
    return {"embed": _jax_layers(embed), "joint": _jax_layers(joint)}


def _optax_adam_state(template, mu: list, nu: list, count: torch.Tensor, tree):
    """An optax ScaleByAdamState like template with moments mu, nu (flat tensors) shaped by tree(pairs)."""
    return template._replace(count=jnp.asarray(count.numpy().astype(np.int32)), mu=tree(mu), nu=tree(nu))


def write_back(st: AgentState, pop: tu.TorchPopulation) -> AgentState:
    """st with the networks, targets, Adam states, update counts and divergence flags of pop."""
    critic_tree = lambda flat: _jax_critic(*tu.split_critic(flat, len(pop.nets.embed)))
    actor_tree = lambda flat: _jax_layers(tu._pairs(flat))
    return st._replace(
        actor=_jax_layers(pop.nets.actor), critic=_jax_critic(pop.nets.embed, pop.nets.joint),
        actor_target=_jax_layers(pop.target.actor), critic_target=_jax_critic(pop.target.embed, pop.target.joint),
        actor_opt=_optax_adam_state(st.actor_opt, pop.actor_mu, pop.actor_nu, pop.actor_count, actor_tree),
        critic_opt=_optax_adam_state(st.critic_opt, pop.critic_mu, pop.critic_nu, pop.critic_count, critic_tree),
        updates=jnp.asarray(pop.critic_count.numpy().astype(np.int32)), diverged=jnp.asarray(pop.diverged.numpy()))


def _tensor(x: jax.Array) -> torch.Tensor:
    """A float32 torch tensor sharing a float32 JAX array's memory (copied for other dtypes)."""
    return torch.from_dlpack(x) if x.dtype == jnp.float32 else torch.from_numpy(np.array(x, np.float32))


def torch_chunk(cfg: TrainConfig, hp: Hparams, world: World, st: AgentState) -> tuple[AgentState, ChunkStats]:
    """iters_per_chunk iterations of a (K, ...) population, updates in PyTorch; returns (state, (K,) ChunkStats)."""
    pop, thp = tu.from_agents(st), tu.torch_hparams(hp)
    scale = torch.from_numpy(obs_scale(cfg.env))
    k = pop.diverged.shape[0]
    counts, loss_sum, n_learn = np.zeros((3, k)), np.zeros((k, 3)), np.zeros(k)
    for _ in range(cfg.iters_per_chunk):
        st = st._replace(actor=_jax_layers(pop.nets.actor))  # act with the latest actor
        st, stats, learn, batch, noise = _collect(cfg.for_chunk(), hp, world, st)
        counts += np.stack([np.asarray(x) for x in stats])
        active = torch.from_numpy(np.array(learn))
        if cfg.updates_per_iter == 0 or not bool(active.any()):
            continue
        obs, actions, rewards, next_obs, terminated, weight, horizon = (_tensor(x) for x in batch)
        noise = _tensor(noise)
        losses = torch.stack([tu.update(pop, thp, obs[:, u], actions[:, u], rewards[:, u], next_obs[:, u],
                                        terminated[:, u], weight[:, u], scale, active, noise[:, u], horizon[:, u])
                              for u in range(cfg.updates_per_iter)]).mean(0).numpy()
        on = active.numpy()
        loss_sum[on] += losses[on]
        n_learn += on
    mean_loss = loss_sum / np.maximum(n_learn, 1)[:, None]
    stats = ChunkStats(episodes=jnp.asarray(counts[0], jnp.int32), successes=jnp.asarray(counts[1], jnp.int32),
                       return_sum=jnp.asarray(counts[2], jnp.float32), critic_loss=jnp.asarray(mean_loss[:, 0]),
                       actor_loss=jnp.asarray(mean_loss[:, 1]), q_mean=jnp.asarray(mean_loss[:, 2]))
    return write_back(st, pop), stats
