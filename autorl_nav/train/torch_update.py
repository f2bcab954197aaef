"""The DDPG update of `autorl_nav.train.ddpg.update` for a whole population in PyTorch (bmm over the agent axis).

On this CPU PyTorch's batched matmuls run the update's small layers about 2.4 times faster than XLA
(bench/experiments/update_backends.py). Same math as the JAX update: the critic step (with TD3's target smoothing, drawn in
JAX), then the actor step on the updated critic with the tanh-input penalty, Adam (optax's scale_by_adam), soft
target updates, and a per-agent divergence guard. Params are (K, ...) tensors converted from and to the JAX
AgentState.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

ADAM_B1, ADAM_B2, ADAM_EPS = 0.9, 0.999, 1e-8  # optax.scale_by_adam defaults


class Nets(NamedTuple):
    """A population's networks: lists of (w (K, n_in, n_out), b (K, 1, n_out)) float32 tensors."""

    actor: list
    embed: list
    joint: list


class TorchPopulation(NamedTuple):
    """Everything the update changes, for K agents."""

    nets: Nets
    target: Nets
    actor_mu: list  # Adam first moments, one tensor per actor tensor (flattened order of Nets.actor)
    actor_nu: list
    critic_mu: list  # embed then joint tensors
    critic_nu: list
    actor_count: torch.Tensor  # (K,) int64 Adam step counts
    critic_count: torch.Tensor
    diverged: torch.Tensor  # (K,) bool


class TorchHparams(NamedTuple):
    """(K, 1, 1) float32 per-agent hyperparameters, shaped to broadcast over (K, ...) tensors."""

    actor_lr: torch.Tensor
    critic_lr: torch.Tensor
    gamma: torch.Tensor
    tau: torch.Tensor
    preact_penalty: torch.Tensor


def _layers(tree) -> list:
    """[(w, b)] torch tensors (K, n_in, n_out), (K, 1, n_out) from JAX layers [{"w", "b"}] with a leading K axis."""
    return [(torch.from_numpy(np.array(lay["w"], np.float32)),
             torch.from_numpy(np.array(lay["b"], np.float32))[:, None, :]) for lay in tree]


def _flat(layers: list) -> list:
    """[w0, b0, w1, b1, ...]."""
    return [t for pair in layers for t in pair]


def _pairs(flat: list) -> list:
    """Inverse of _flat."""
    return list(zip(flat[0::2], flat[1::2]))


def split_critic(flat: list, n_embed_layers: int) -> tuple[list, list]:
    """(embed pairs, joint pairs) of critic tensors in embed-then-joint flat order."""
    return _pairs(flat[:2 * n_embed_layers]), _pairs(flat[2 * n_embed_layers:])


def _adam_state(opt_state, flatten) -> tuple[list, list, torch.Tensor]:
    """(mu, nu, count) of an optax ScaleByAdamState (leading K axis), moments flattened like the params."""
    return flatten(opt_state.mu), flatten(opt_state.nu), torch.from_numpy(np.array(opt_state.count, np.int64))


def _critic_flat(tree) -> list:
    """Critic tensors in embed-then-joint order."""
    return _flat(_layers(tree["embed"])) + _flat(_layers(tree["joint"]))


def from_agents(st) -> TorchPopulation:
    """A TorchPopulation from a JAX AgentState with a leading K axis."""
    a_mu, a_nu, a_count = _adam_state(st.actor_opt, lambda t: _flat(_layers(t)))
    c_mu, c_nu, c_count = _adam_state(st.critic_opt, _critic_flat)
    return TorchPopulation(
        nets=Nets(_layers(st.actor), _layers(st.critic["embed"]), _layers(st.critic["joint"])),
        target=Nets(_layers(st.actor_target), _layers(st.critic_target["embed"]), _layers(st.critic_target["joint"])),
        actor_mu=a_mu, actor_nu=a_nu, critic_mu=c_mu, critic_nu=c_nu, actor_count=a_count, critic_count=c_count,
        diverged=torch.from_numpy(np.array(st.diverged, bool)))


def to_numpy_layers(layers: list) -> list:
    """[{"w": (K, n_in, n_out), "b": (K, n_out)}] NumPy arrays, the JAX layout."""
    return [{"w": w.detach().numpy().copy(), "b": b.detach().numpy()[:, 0, :].copy()} for w, b in layers]


def torch_hparams(hp) -> TorchHparams:
    """Per-agent (K, 1, 1) tensors from JAX Hparams with a leading K axis."""
    f = lambda x: torch.from_numpy(np.array(x, np.float32)).reshape(-1, 1, 1)
    return TorchHparams(actor_lr=f(hp.actor_lr), critic_lr=f(hp.critic_lr), gamma=f(hp.gamma), tau=f(hp.tau),
                        preact_penalty=f(hp.preact_penalty))


def _mlp(layers: list, x: torch.Tensor) -> torch.Tensor:
    """(K, B, n_out): ReLU between layers, linear output, for x (K, B, n_in)."""
    for w, b in layers[:-1]:
        x = torch.relu(torch.baddbmm(b, x, w))
    w, b = layers[-1]
    return torch.baddbmm(b, x, w)


def _q(embed: list, joint: list, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """(K, B) critic values of scaled observations and normalized actions."""
    h = torch.relu(_mlp(embed, obs)) if embed else obs
    return _mlp(joint, torch.cat([h, action], -1))[..., 0]


def _adam(params: list, grads: list, mu: list, nu: list, count: torch.Tensor, lr: torch.Tensor):
    """New (params, mu, nu) lists after one Adam step (optax scale_by_adam, then -lr (K, 1, 1)); count (K,) steps so far."""
    t = (count + 1).to(torch.float32).reshape(-1, 1, 1)
    c1, c2 = 1 - ADAM_B1**t, 1 - ADAM_B2**t
    new_p, new_m, new_v = [], [], []
    for p, g, m, v in zip(params, grads, mu, nu):
        m = ADAM_B1 * m + (1 - ADAM_B1) * g
        v = ADAM_B2 * v + (1 - ADAM_B2) * g * g
        new_p.append(p - lr * (m / c1) / (torch.sqrt(v / c2) + ADAM_EPS))
        new_m.append(m)
        new_v.append(v)
    return new_p, new_m, new_v


def _finite_per_agent(*tensors: torch.Tensor) -> torch.Tensor:
    """(K,) bool: every element of every (K, ...) tensor is finite for that agent."""
    return torch.stack([torch.isfinite(t).reshape(t.shape[0], -1).all(1) for t in tensors]).all(0)


@torch.no_grad()
def update(pop: TorchPopulation, hp: TorchHparams, obs, actions, rewards, next_obs, terminated, weight,
           scale: torch.Tensor, active: torch.Tensor | None = None,
           target_noise: torch.Tensor | None = None, horizon: torch.Tensor | None = None) -> torch.Tensor:
    """One DDPG step for every agent where active (K,) bool (default all), in place. Inputs (K, B, ...) as
    autorl_nav.train.replay.Batch, scale (obs_dim,), target_noise (K, B, 2) added to the target action
    (ddpg.target_smoothing; default none), horizon (K, B) the n-step returns' steps (default one step). Returns
    (K, 3) (critic loss, actor loss, mean Q)."""
    obs, next_obs = obs * scale, next_obs * scale
    norm = torch.clamp(weight.sum(1, keepdim=True), min=1.0)  # (K, 1)
    gamma = hp.gamma[:, :, 0] if horizon is None else hp.gamma[:, :, 0] ** horizon
    next_a = torch.tanh(_mlp(pop.target.actor, next_obs))
    if target_noise is not None:
        next_a = torch.clamp(next_a + target_noise, -1.0, 1.0)
    next_q = _q(pop.target.embed, pop.target.joint, next_obs, next_a)
    target = rewards + gamma * (1.0 - terminated) * next_q
    live = ~pop.diverged if active is None else ~pop.diverged & active

    critic = _flat(pop.nets.embed) + _flat(pop.nets.joint)
    n_embed = len(pop.nets.embed)
    with torch.enable_grad():
        c_params = [p.detach().requires_grad_() for p in critic]
        q = _q(*split_critic(c_params, n_embed), obs, actions)
        c_loss = (weight * (q - target) ** 2).sum(1) / norm[:, 0]  # (K,)
        c_grads = torch.autograd.grad(c_loss.sum(), c_params)
    new_critic, c_mu, c_nu = _adam(critic, c_grads, pop.critic_mu, pop.critic_nu, pop.critic_count, hp.critic_lr)
    embed, joint = split_critic(new_critic, n_embed)

    actor = _flat(pop.nets.actor)
    with torch.enable_grad():
        a_params = [p.detach().requires_grad_() for p in actor]
        pre = _mlp(_pairs(a_params), obs)
        qa = _q(embed, joint, obs, torch.tanh(pre))
        a_loss = -(weight * qa).sum(1) / norm[:, 0] + hp.preact_penalty[:, 0, 0] * (pre**2).mean((1, 2))
        a_grads = torch.autograd.grad(a_loss.sum(), a_params)
    new_actor, a_mu, a_nu = _adam(actor, a_grads, pop.actor_mu, pop.actor_nu, pop.actor_count, hp.actor_lr)

    ok = live & _finite_per_agent(c_loss[:, None], a_loss[:, None], *new_actor, *new_critic)
    if bool(ok.all()):  # the common case: take the new tensors as they are
        pick = lambda new, old: new
    else:
        keep = ok.reshape(-1, 1, 1)
        pick = lambda new, old: torch.where(keep, new, old)
    actor, critic = [pick(n, o) for n, o in zip(new_actor, actor)], [pick(n, o) for n, o in zip(new_critic, critic)]
    pop.nets.actor[:] = _pairs(actor)
    pop.nets.embed[:], pop.nets.joint[:] = split_critic(critic, n_embed)
    pop.actor_mu[:], pop.actor_nu[:] = [pick(n, o) for n, o in zip(a_mu, pop.actor_mu)], [
        pick(n, o) for n, o in zip(a_nu, pop.actor_nu)]
    pop.critic_mu[:], pop.critic_nu[:] = [pick(n, o) for n, o in zip(c_mu, pop.critic_mu)], [
        pick(n, o) for n, o in zip(c_nu, pop.critic_nu)]
    pop.actor_count.add_(ok.to(pop.actor_count.dtype))
    pop.critic_count.add_(ok.to(pop.critic_count.dtype))
    tau = hp.tau * ok.reshape(-1, 1, 1)  # agents that did not update keep their targets
    for t, s in zip(_flat(pop.target.actor) + _flat(pop.target.embed) + _flat(pop.target.joint), actor + critic):
        t.lerp_(s, tau)
    pop.diverged.copy_(pop.diverged | (live & ~ok))
    return torch.stack([c_loss, a_loss, q.mean(1)], 1)
