"""DDPG (Lillicrap et al. 2016) for one agent, written so that a population is a vmap of it."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax

from autorl_nav.env.env import NavEnv
from autorl_nav.env.state import EnvState
from autorl_nav.policies.networks import (actor_apply, critic_features_first, init_actor, init_critic, mlp_features_first,
                                         obs_scale, to_env_action)
from autorl_nav.sim.grid import World
from autorl_nav.train.config import Hparams, TrainConfig
from autorl_nav.train.replay import Batch, Replay, add, init_replay, sample

_ADAM = optax.scale_by_adam()


class AgentState(NamedTuple):
    """Everything one agent carries from iteration to iteration."""

    actor: list  # actor layers
    critic: dict  # critic {"embed", "joint"}; with twin_critics each leaf has a leading (2,) axis
    actor_target: list
    critic_target: dict
    actor_opt: optax.OptState
    critic_opt: optax.OptState
    env: EnvState  # (E, ...) environment states
    obs: jax.Array  # (E, obs_dim) current observations
    ep_start: jax.Array  # (E,) int32 replay step number of each current episode's first frame
    ep_return: jax.Array  # (E,) shaped return of each current episode so far
    replay: Replay
    key: jax.Array  # () PRNG key
    steps: jax.Array  # () int32 env steps taken (all environments)
    updates: jax.Array  # () int32 gradient updates applied
    diverged: jax.Array  # () bool: a loss or parameter became NaN/inf; the agent stopped learning


class ChunkStats(NamedTuple):
    """Sums over one compiled chunk (divide by the counts)."""

    episodes: jax.Array  # () int32 training episodes finished
    successes: jax.Array  # () int32 of them successful (evaluation criterion)
    return_sum: jax.Array  # () their shaped returns, summed
    critic_loss: jax.Array  # () mean over the chunk's updates
    actor_loss: jax.Array  # ()
    q_mean: jax.Array  # ()


def _core(cfg: TrainConfig) -> NavEnv:
    """The environment of a config."""
    return NavEnv(cfg.env)


def init_agent(cfg: TrainConfig, hp: Hparams, world: World, key: jax.Array) -> AgentState:
    """Fresh networks, optimizers, environments and an empty replay memory."""
    env = _core(cfg)
    k_a, k_c, k_env, k_run = jax.random.split(key, 4)
    widths = cfg.widths
    actor = init_actor(k_a, cfg.env.obs_dim, widths.actor_widths, bias_init=cfg.bias_init)
    make_critic = lambda k: init_critic(k, cfg.env.obs_dim, widths.critic_embed, widths.critic_joint,
                                        bias_init=cfg.bias_init)
    critic = jax.vmap(make_critic)(jax.random.split(k_c, 2)) if cfg.twin_critics else make_critic(k_c)
    env_state, obs = jax.vmap(env.reset, in_axes=(0, None, None))(jax.random.split(k_env, cfg.n_envs), hp.env, world)
    return AgentState(actor=actor, critic=critic, actor_target=actor, critic_target=critic,
                      actor_opt=_ADAM.init(actor), critic_opt=_ADAM.init(critic), env=env_state, obs=obs,
                      ep_start=jnp.zeros(cfg.n_envs, jnp.int32), ep_return=jnp.zeros(cfg.n_envs),
                      replay=init_replay(cfg.n_envs, cfg.capacity_per_env, cfg.env.frame_dim, cfg.env.history,
                                         frame_dtype=cfg.replay_dtype),
                      key=k_run, steps=jnp.int32(0), updates=jnp.int32(0), diverged=jnp.bool_(False))


def _finite(tree) -> jax.Array:
    """() bool: every leaf is finite."""
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree)]))


def target_smoothing(hp: Hparams, key: jax.Array, shape: tuple) -> jax.Array:
    """(B, 2) TD3's noise on the target action: normal of std hp.target_noise clipped to +-hp.target_noise_clip;
    zeros when target_noise is 0 (the paper's DDPG). Drawn from the update's key folded with 1 (sampling uses key)."""
    noise = hp.target_noise * jax.random.normal(jax.random.fold_in(key, 1), shape)
    return jnp.clip(noise, -hp.target_noise_clip, hp.target_noise_clip)


def bootstrap_discount(cfg: TrainConfig, hp: Hparams, b: Batch) -> jax.Array:
    """(B,) factor of the next Q in the TD target: gamma ** horizon (gamma for one-step returns), 0 where the
    episode terminated within the horizon."""
    return (hp.gamma if cfg.n_step == 1 else hp.gamma**b.horizon) * (1.0 - b.terminated)


def network_inputs(cfg: TrainConfig, b: Batch) -> tuple[jax.Array, jax.Array]:
    """(..., obs_dim, B) scaled obs and next_obs of a batch (or a stack of them), features first. The barrier makes
    XLA write them transposed; else it folds the transpose into the products, whose batch-first operands run the
    first layers 1.2-1.5 x slower on the CPU."""
    scale = jnp.asarray(obs_scale(cfg.env))
    return jax.lax.optimization_barrier((jnp.swapaxes(b.obs * scale, -1, -2), jnp.swapaxes(b.next_obs * scale, -1, -2)))


def q_values(cfg: TrainConfig, critic: dict, obs_t: jax.Array, action_t: jax.Array) -> jax.Array:
    """Q for features-first inputs (critic_features_first): (2, B), one row per critic, with twin_critics; else (B,)."""
    q = lambda c: critic_features_first(c, obs_t, action_t, cfg.critic_layernorm)
    return jax.vmap(q)(critic) if cfg.twin_critics else q(critic)


def first_critic(cfg: TrainConfig, q: jax.Array) -> jax.Array:
    """(B,) the first critic's row of q_values (the one the actor climbs)."""
    return q[0] if cfg.twin_critics else q


def gradient_step(cfg: TrainConfig, hp: Hparams, st: AgentState, b: Batch, key: jax.Array,
                  learn: jax.Array | bool = True, inputs: tuple | None = None) -> tuple[AgentState, jax.Array]:
    """One DDPG gradient step on batch b (n-step returns when cfg.n_step > 1), with TD3's target-policy smoothing
    when hp.target_noise > 0 (noise from key), its clipped double Q with twin_critics (the smaller target Q; the
    actor climbs the first critic) and its delayed actor with policy_delay > 1 (the actor and the targets change at
    every policy_delay-th step, counted by st.updates); applied where learn, and where losses and parameters stay
    finite (else the agent is marked diverged); inputs, if given, are network_inputs(cfg, b) computed beforehand.
    Returns (state, (critic_loss, actor_loss, q_mean), zeros unless learn)."""
    obs, next_obs = network_inputs(cfg, b) if inputs is None else inputs
    norm = jnp.maximum(b.weight.sum(), 1.0)
    next_a = jnp.tanh(mlp_features_first(st.actor_target, next_obs)) + target_smoothing(hp, key, (cfg.batch_size, 2)).T
    next_q = q_values(cfg, st.critic_target, next_obs, jnp.clip(next_a, -1.0, 1.0))
    next_q = next_q.min(0) if cfg.twin_critics else next_q
    target = jax.lax.stop_gradient(b.rewards + bootstrap_discount(cfg, hp, b) * next_q)

    def critic_loss(c):
        q = q_values(cfg, c, obs, b.actions.T)
        return jnp.sum(b.weight * (q - target) ** 2) / norm, first_critic(cfg, q)

    (c_loss, q), c_grad = jax.value_and_grad(critic_loss, has_aux=True)(st.critic)
    c_step, c_opt = _ADAM.update(c_grad, st.critic_opt)
    critic = jax.tree.map(lambda p, u: p - hp.critic_lr * u, st.critic, c_step)

    def actor_loss(a):
        pre = mlp_features_first(a, obs)  # (2, B) tanh input: penalized so that the actor does not saturate
        q = first_critic(cfg, q_values(cfg, critic, obs, jnp.tanh(pre)))
        return -jnp.sum(b.weight * q) / norm + hp.preact_penalty * jnp.mean(pre**2)

    a_loss, a_grad = jax.value_and_grad(actor_loss)(st.actor)
    a_step, a_opt = _ADAM.update(a_grad, st.actor_opt)
    actor = jax.tree.map(lambda p, u: p - hp.actor_lr * u, st.actor, a_step)
    soft = lambda t, s: jax.tree.map(lambda x, y: (1.0 - hp.tau) * x + hp.tau * y, t, s)
    finite = _finite((c_loss, a_loss, actor, critic))
    apply = learn & finite & ~st.diverged
    keep = lambda new, old, on=apply: jax.tree.map(lambda n, o: jnp.where(on, n, o), new, old)  # learned leaves only
    # policy_delay 1 keeps the paper's program: the always-true test changes its float rounding (measured)
    delayed = apply if cfg.policy_delay == 1 else apply & (st.updates % cfg.policy_delay == 0)
    st = st._replace(actor=keep(actor, st.actor, delayed), critic=keep(critic, st.critic),
                     actor_target=keep(soft(st.actor_target, actor), st.actor_target, delayed),
                     critic_target=keep(soft(st.critic_target, critic), st.critic_target, delayed),
                     actor_opt=keep(a_opt, st.actor_opt, delayed), critic_opt=keep(c_opt, st.critic_opt),
                     updates=st.updates + apply, diverged=st.diverged | (learn & ~finite))
    return st, jnp.where(learn, jnp.stack([c_loss, a_loss, jnp.mean(q)]), 0.0)


def draw_batch(cfg: TrainConfig, hp: Hparams, st: AgentState, key: jax.Array) -> Batch:
    """The batch an update with key samples from the replay memory."""
    return sample(st.replay, key, cfg.batch_size, cfg.env.history, cfg.n_step, hp.gamma)


def update(cfg: TrainConfig, hp: Hparams, st: AgentState, key: jax.Array) -> tuple[AgentState, jax.Array]:
    """Sample a batch with key, then one gradient_step on it; returns (state, (critic_loss, actor_loss, q_mean))."""
    return gradient_step(cfg, hp, st, draw_batch(cfg, hp, st, key), key)


def collect(cfg: TrainConfig, hp: Hparams, world: World, st: AgentState) -> tuple[AgentState, tuple, jax.Array, jax.Array]:
    """Step every environment once with the exploring actor and store the step.
    Returns (state, (episodes ended, successes, their returns), learn (), update key)."""
    env = _core(cfg)
    key, k_noise, k_rand, k_env, k_upd = jax.random.split(st.key, 5)
    scale = jnp.asarray(obs_scale(cfg.env))
    low, high = (jnp.asarray(b) for b in cfg.env.action_bounds)
    u = actor_apply(st.actor, st.obs, scale)
    u = jnp.clip(u + hp.explore_sigma * jax.random.normal(k_noise, u.shape), -1.0, 1.0)
    u = jnp.where(st.steps < cfg.learning_starts, jax.random.uniform(k_rand, u.shape, minval=-1.0, maxval=1.0), u)
    prev_done = st.env.done
    env_state, obs, reward, term, trunc, info = jax.vmap(env.autoreset_step, in_axes=(0, 0, 0, None, None))(
        jax.random.split(k_env, cfg.n_envs), st.env, to_env_action(u, low, high), hp.env, world)
    replay = add(st.replay, st.obs[:, -cfg.env.frame_dim:], u, reward, term, ~prev_done, st.ep_start)
    real = ~prev_done
    ended = real & (term | trunc)
    ep_return = st.ep_return + jnp.where(real, reward, 0.0)
    stats = (ended.sum(), (ended & info.success).sum(), jnp.where(ended, ep_return, 0.0).sum())
    st = st._replace(env=env_state, obs=obs, replay=replay, key=key, steps=st.steps + cfg.n_envs,
                     ep_start=jnp.where(prev_done, replay.count, st.ep_start),
                     ep_return=jnp.where(ended | prev_done, 0.0, ep_return))
    learn = (st.steps >= cfg.learning_starts) & ~st.diverged
    return st, stats, learn, k_upd


def collect_and_draw(cfg: TrainConfig, hp: Hparams, world: World, st: AgentState):
    """collect, then the (updates_per_iter,) update keys and the Batch each draws (leading axis updates_per_iter):
    the replay memory does not change between an iteration's updates. Returns (state, stats, learn, keys, batches)."""
    st, stats, learn, k_upd = collect(cfg, hp, world, st)
    keys = jax.random.split(k_upd, cfg.updates_per_iter)
    return st, stats, learn, keys, jax.vmap(lambda k: draw_batch(cfg, hp, st, k))(keys)


def iteration(cfg: TrainConfig, hp: Hparams, world: World, st: AgentState) -> tuple[AgentState, tuple]:
    """Step every environment once, store the step, then run updates_per_iter gradient updates on the batches
    collect_and_draw drew together before the first (those update() would draw with the same keys)."""
    st, stats, learn, keys, batches = collect_and_draw(cfg, hp, world, st)
    if cfg.updates_per_iter == 0:
        return st, (stats, jnp.zeros(3), learn)

    inputs = network_inputs(cfg, batches)  # every batch's, at once

    def step(j, carry):  # batch j read in place: as scan inputs, the batches would be transposed under the agents' vmap
        s, loss_sum = carry
        s, loss = gradient_step(cfg, hp, s, jax.tree.map(lambda x: x[j], batches), keys[j], learn,
                                jax.tree.map(lambda x: x[j], inputs))
        return s, loss_sum + loss

    st, loss_sum = jax.lax.fori_loop(0, cfg.updates_per_iter, step, (st, jnp.zeros(3)))
    return st, (stats, loss_sum / cfg.updates_per_iter, learn)


def collect_and_sample(cfg: TrainConfig, hp: Hparams, world: World, st: AgentState):
    """collect, then the updates_per_iter batches and target-action noises that iteration's updates would draw
    (same keys), for an update that runs outside JAX. Returns (state, stats, learn, Batch and (B, 2) noise, each
    with a leading (updates_per_iter,) axis)."""
    st, stats, learn, keys, batches = collect_and_draw(cfg, hp, world, st)
    noise = jax.vmap(lambda k: target_smoothing(hp, k, (cfg.batch_size, 2)))(keys)
    return st, stats, learn, batches, noise


def chunk(cfg: TrainConfig, hp: Hparams, world: World, st: AgentState) -> tuple[AgentState, ChunkStats]:
    """iters_per_chunk iterations as one scan."""
    st, (stats, losses, learn) = jax.lax.scan(lambda s, _: iteration(cfg, hp, world, s), st, None,
                                              length=cfg.iters_per_chunk)
    n_learn = jnp.maximum(learn.sum(), 1)
    mean_loss = (losses * learn[:, None]).sum(0) / n_learn
    return st, ChunkStats(episodes=stats[0].sum(), successes=stats[1].sum(), return_sum=stats[2].sum(),
                          critic_loss=mean_loss[0], actor_loss=mean_loss[1], q_mean=mean_loss[2])
