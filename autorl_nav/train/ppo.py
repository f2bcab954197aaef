"""PPO (Schulman et al. 2017) for one agent over many vmapped environments, in the PureJaxRL style: one rollout
and its update are one jitted function, and a population is a vmap of it.

The environment is any `Task`: pure reset/step functions with next-step autoreset (a state whose episode ended
returns a fresh episode's first observation at the next step, with reward 0: NavEnv.autoreset_step's contract),
taking a normalized action u in [-1, 1]^A. The policy is a Gaussian on the pre-tanh action z, squashed by tanh into
the bounds; its deterministic action tanh(mean) is the DDPG actor's form, so a PPO policy saves and deploys as one
(`deterministic_actor` folds the observation normalization into the first layer).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import optax

from autorl_nav.env.env import NavEnv
from autorl_nav.policies.networks import init_mlp, mlp, to_env_action
from autorl_nav.sim.grid import World

_ADAM = optax.scale_by_adam()
_LOG_2PI_E = math.log(2 * math.pi * math.e)


class Task(NamedTuple):
    """Pure environment functions for PPO; `params` is traced (vmapped over a population), the rest static."""

    obs_dim: int
    act_dim: int
    reset: Callable  # (key, params) -> (state, obs (obs_dim,))
    step: Callable  # (key, state, u (act_dim,) in [-1, 1], params) -> (state, obs, reward, terminated, truncated,
    #                 success): next-step autoreset; every output a () scalar but state and obs


def nav_task(env: NavEnv, world: World) -> Task:
    """The navigation env as a Task: params are its EnvParams; u maps linearly onto (v [m/s], omega [rad/s])."""
    low, high = (jnp.asarray(b) for b in env.cfg.action_bounds)

    def step(key, state, u, params):
        action = to_env_action(u, low, high)
        state, obs, reward, term, trunc, info = env.autoreset_step(key, state, action, params, world)
        return state, obs, reward, term, trunc, info.success

    return Task(obs_dim=env.cfg.obs_dim, act_dim=2, reset=lambda key, params: env.reset(key, params, world), step=step)


@dataclass(frozen=True)
class PPOConfig:
    """Shapes and loop lengths of PPO: one compile per distinct value."""

    n_envs: int = 512  # parallel environments per agent
    n_steps: int = 64  # steps of every environment per rollout
    epochs: int = 4  # passes over each rollout
    minibatches: int = 8  # per epoch
    actor_widths: tuple[int, ...] = (128, 128)
    critic_widths: tuple[int, ...] = (128, 128)
    value_clip: bool = False  # clip the value loss around the rollout's values (PPO2's option)
    iters_per_chunk: int = 10  # rollouts and updates per compiled chunk

    def __post_init__(self) -> None:
        """Reject values out of range, naming the field."""
        checks = {"n_envs": self.n_envs >= 1, "n_steps": self.n_steps >= 1, "epochs": self.epochs >= 1,
                  "minibatches": self.minibatches >= 1 and (self.n_envs * self.n_steps) % self.minibatches == 0,
                  "actor_widths": len(self.actor_widths) >= 1 and min(self.actor_widths) >= 1,
                  "critic_widths": len(self.critic_widths) >= 1 and min(self.critic_widths) >= 1,
                  "iters_per_chunk": self.iters_per_chunk >= 1}
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"PPOConfig.{name} out of range: {getattr(self, name)!r}")

    @property
    def steps_per_iter(self) -> int:
        """Env steps per rollout (all environments)."""
        return self.n_envs * self.n_steps


class PPOHparams(NamedTuple):
    """Traced hyperparameters of one agent (a leading axis makes a population)."""

    env: object  # the Task's params (EnvParams for navigation: the reward weights and shaping)
    lr: jax.Array  # () Adam learning rate
    gamma: jax.Array  # () discount per step
    gae_lambda: jax.Array  # () GAE's lambda
    clip_eps: jax.Array  # () PPO's ratio clip (and the value clip)
    vf_coef: jax.Array  # () weight of the value loss
    ent_coef: jax.Array  # () weight of the entropy bonus
    max_grad_norm: jax.Array  # () global gradient norm clip
    init_log_std: jax.Array  # () initial log standard deviation of the pre-tanh action


def make_ppo_hparams(env=None, lr: float = 3e-4, gamma: float = 0.99, gae_lambda: float = 0.95, clip_eps: float = 0.2,
                     vf_coef: float = 0.5, ent_coef: float = 0.0, max_grad_norm: float = 0.5,
                     init_log_std: float = -0.5) -> PPOHparams:
    """PPOHparams with documented defaults (PureJaxRL's continuous-control ones); ValueError naming a bad field."""
    for name, value, ok in (("lr", lr, 0 < lr <= 1), ("gamma", gamma, 0 < gamma <= 1),
                            ("gae_lambda", gae_lambda, 0 <= gae_lambda <= 1), ("clip_eps", clip_eps, 0 < clip_eps <= 1),
                            ("vf_coef", vf_coef, 0 <= vf_coef <= 10), ("ent_coef", ent_coef, 0 <= ent_coef <= 1),
                            ("max_grad_norm", max_grad_norm, 0 < max_grad_norm <= 1e3),
                            ("init_log_std", init_log_std, -5 <= init_log_std <= 2)):
        if not ok:
            raise ValueError(f"PPOHparams.{name} out of range: {value!r}")
    f = lambda v: jnp.asarray(v, jnp.float32)
    return PPOHparams(env=env, lr=f(lr), gamma=f(gamma), gae_lambda=f(gae_lambda), clip_eps=f(clip_eps),
                      vf_coef=f(vf_coef), ent_coef=f(ent_coef), max_grad_norm=f(max_grad_norm),
                      init_log_std=f(init_log_std))


class ObsStats(NamedTuple):
    """Running mean and variance of the observations (Chan et al.'s parallel update)."""

    mean: jax.Array  # (obs_dim,)
    var: jax.Array  # (obs_dim,)
    count: jax.Array  # () observations seen (float32)


class Net(NamedTuple):
    """The trained parameters."""

    actor: list  # obs -> actor_widths -> act_dim: the mean of the pre-tanh action
    log_std: jax.Array  # (act_dim,) state-independent log standard deviation
    critic: list  # obs -> critic_widths -> 1


class PPOState(NamedTuple):
    """Everything one agent carries from rollout to rollout."""

    net: Net
    opt: optax.OptState
    obs_stats: ObsStats
    env: object  # (E, ...) environment states
    obs: jax.Array  # (E, obs_dim) current raw observations
    done: jax.Array  # (E,) bool: the episode ended at the last step (the environment resets at the next)
    ep_return: jax.Array  # (E,) shaped return of each current episode so far
    key: jax.Array
    steps: jax.Array  # () int32 env steps taken (all environments)
    updates: jax.Array  # () int32 rollouts learned from
    diverged: jax.Array  # () bool: a loss or parameter became NaN/inf; the agent stopped learning


class Rollout(NamedTuple):
    """(T, E, ...) one rollout; `real` is False on the autoreset steps, which carry no transition."""

    obs: jax.Array  # (T, E, obs_dim) normalized observations
    z: jax.Array  # (T, E, act_dim) pre-tanh actions
    logp: jax.Array  # (T, E) their log-probabilities under the rollout's policy
    value: jax.Array  # (T, E)
    reward: jax.Array  # (T, E)
    terminated: jax.Array  # (T, E) bool
    done: jax.Array  # (T, E) bool: terminated or truncated
    real: jax.Array  # (T, E) bool


class ChunkStats(NamedTuple):
    """Sums over one compiled chunk (divide by the counts)."""

    episodes: jax.Array  # () int32 training episodes finished
    successes: jax.Array  # () int32 of them successful
    return_sum: jax.Array  # () their shaped returns, summed
    policy_loss: jax.Array  # () mean over the chunk's minibatches
    value_loss: jax.Array  # ()
    entropy: jax.Array  # ()


def normalize(stats: ObsStats, obs: jax.Array) -> jax.Array:
    """(..., obs_dim) observations standardized by the running statistics."""
    return (obs - stats.mean) / jnp.sqrt(stats.var + 1e-8)


def update_stats(stats: ObsStats, batch: jax.Array, weight: jax.Array) -> ObsStats:
    """Statistics after the (N, obs_dim) batch rows with weight 1 (rows with weight 0 are ignored)."""
    n = weight.sum()
    mean_b = (batch * weight[:, None]).sum(0) / jnp.maximum(n, 1.0)
    var_b = (((batch - mean_b) ** 2) * weight[:, None]).sum(0) / jnp.maximum(n, 1.0)
    total = stats.count + n
    delta = mean_b - stats.mean
    mean = stats.mean + delta * n / jnp.maximum(total, 1.0)
    m2 = stats.var * stats.count + var_b * n + delta**2 * stats.count * n / jnp.maximum(total, 1.0)
    return ObsStats(mean=mean, var=m2 / jnp.maximum(total, 1.0), count=total)


def gaussian_logp(z: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    """(...,) log-density of z (..., A) under independent normals; the tanh squash's Jacobian depends on z only, so
    it cancels in PPO's ratio and is left out."""
    return jnp.sum(-0.5 * ((z - mean) / jnp.exp(log_std)) ** 2 - log_std - 0.5 * math.log(2 * math.pi), -1)


def init_ppo(cfg: PPOConfig, task: Task, hp: PPOHparams, key: jax.Array) -> PPOState:
    """Fresh networks (policy head scaled 0.01, value head 1), optimizer, environments and statistics."""
    k_a, k_c, k_env, k_run = jax.random.split(key, 4)
    net = Net(actor=init_mlp(k_a, (task.obs_dim, *cfg.actor_widths, task.act_dim), final_scale=0.01),
              log_std=jnp.full(task.act_dim, hp.init_log_std),
              critic=init_mlp(k_c, (task.obs_dim, *cfg.critic_widths, 1), final_scale=1.0 / cfg.critic_widths[-1] ** 0.5))
    env_state, obs = jax.vmap(task.reset, in_axes=(0, None))(jax.random.split(k_env, cfg.n_envs), hp.env)
    stats = ObsStats(mean=jnp.zeros(task.obs_dim), var=jnp.ones(task.obs_dim), count=jnp.float32(0.0))
    return PPOState(net=net, opt=_ADAM.init(net), obs_stats=stats, env=env_state, obs=obs,
                    done=jnp.zeros(cfg.n_envs, bool), ep_return=jnp.zeros(cfg.n_envs), key=k_run,
                    steps=jnp.int32(0), updates=jnp.int32(0),
                    diverged=jnp.bool_(False))


def collect(cfg: PPOConfig, task: Task, hp: PPOHparams, st: PPOState) -> tuple[PPOState, Rollout, jax.Array, tuple]:
    """n_steps of every environment with the stochastic policy. Returns (state, rollout, (E,) value of the final
    observations, (episodes ended, successes, their returns))."""

    def step(carry, key):
        st = carry
        k_act, k_env = jax.random.split(key)
        x = normalize(st.obs_stats, st.obs)
        mean = mlp(st.net.actor, x)
        z = mean + jnp.exp(st.net.log_std) * jax.random.normal(k_act, mean.shape)
        value = mlp(st.net.critic, x)[:, 0]
        env_state, obs, reward, term, trunc, success = jax.vmap(task.step, in_axes=(0, 0, 0, None))(
            jax.random.split(k_env, cfg.n_envs), st.env, jnp.tanh(z), hp.env)
        real = ~st.done
        ended = real & (term | trunc)
        ep_return = st.ep_return + jnp.where(real, reward, 0.0)
        out = Rollout(obs=x, z=z, logp=gaussian_logp(z, mean, st.net.log_std), value=value, reward=reward,
                      terminated=term & real, done=(term | trunc) & real, real=real)
        counts = (ended.sum(), (ended & success).sum(), jnp.where(ended, ep_return, 0.0).sum())
        st = st._replace(env=env_state, obs=obs, done=ended, ep_return=jnp.where(ended | st.done, 0.0, ep_return))
        return st, (out, counts, carry.obs)

    key, k_roll = jax.random.split(st.key)
    st, (roll, counts, raw) = jax.lax.scan(step, st, jax.random.split(k_roll, cfg.n_steps))
    last_value = mlp(st.net.critic, normalize(st.obs_stats, st.obs))[:, 0]
    stats = update_stats(st.obs_stats, raw.reshape(-1, task.obs_dim), roll.real.reshape(-1).astype(jnp.float32))
    st = st._replace(key=key, obs_stats=stats, steps=st.steps + cfg.steps_per_iter)
    return st, roll, last_value, tuple(c.sum() for c in counts)


def gae(hp: PPOHparams, roll: Rollout, last_value: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(T, E) advantages and value targets: GAE over each environment's steps, bootstrapping from the next
    observation's value unless the episode terminated, and not across an episode's end (an autoreset step's
    advantage is computed but masked out of the loss)."""
    next_value = jnp.concatenate([roll.value[1:], last_value[None]])

    def back(adv_next, t):
        delta = roll.reward[t] + hp.gamma * next_value[t] * (1.0 - roll.terminated[t]) - roll.value[t]
        adv = delta + hp.gamma * hp.gae_lambda * (1.0 - roll.done[t]) * adv_next
        return adv, adv

    _, adv = jax.lax.scan(back, jnp.zeros_like(last_value), jnp.arange(roll.reward.shape[0]), reverse=True)
    return adv, adv + roll.value


def loss(cfg: PPOConfig, hp: PPOHparams, net: Net, b: Rollout, adv: jax.Array, ret: jax.Array):
    """PPO's clipped surrogate + value loss - entropy bonus over a minibatch (flat (N, ...) fields of a Rollout),
    real steps only. Returns (total, (policy loss, value loss, entropy))."""
    w = b.real.astype(jnp.float32)
    n = jnp.maximum(w.sum(), 1.0)
    mean = lambda x: jnp.sum(x * w) / n
    a_mean = mean(adv)
    adv = (adv - a_mean) / (jnp.sqrt(mean((adv - a_mean) ** 2)) + 1e-8)
    ratio = jnp.exp(gaussian_logp(b.z, mlp(net.actor, b.obs), net.log_std) - b.logp)
    policy = -mean(jnp.minimum(ratio * adv, jnp.clip(ratio, 1.0 - hp.clip_eps, 1.0 + hp.clip_eps) * adv))
    v = mlp(net.critic, b.obs)[:, 0]
    v_err = (v - ret) ** 2
    if cfg.value_clip:
        v_err = jnp.maximum(v_err, (b.value + jnp.clip(v - b.value, -hp.clip_eps, hp.clip_eps) - ret) ** 2)
    value = 0.5 * mean(v_err)
    entropy = jnp.sum(net.log_std + 0.5 * _LOG_2PI_E)
    return policy + hp.vf_coef * value - hp.ent_coef * entropy, (policy, value, entropy)


def _finite(tree) -> jax.Array:
    """() bool: every leaf is finite."""
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree)]))


def learn(cfg: PPOConfig, hp: PPOHparams, st: PPOState, roll: Rollout,
          last_value: jax.Array) -> tuple[PPOState, jax.Array]:
    """epochs x minibatches Adam steps on one rollout (each applied only while losses and parameters stay finite;
    else the agent is marked diverged). Returns (state, (3,) mean policy loss, value loss, entropy)."""
    adv, ret = gae(hp, roll, last_value)
    flat = jax.tree.map(lambda x: x.reshape(-1, *x.shape[2:]), (roll, adv, ret))
    n = cfg.steps_per_iter
    size = n // cfg.minibatches
    key, k_perm = jax.random.split(st.key)

    def epoch(carry, k):
        order = jax.random.permutation(k, n).reshape(cfg.minibatches, size)

        def minibatch(carry, idx):
            net, opt, diverged = carry
            b, a, r = jax.tree.map(lambda x: x[idx], flat)
            (_, parts), grad = jax.value_and_grad(lambda p: loss(cfg, hp, p, b, a, r), has_aux=True)(net)
            norm = jnp.sqrt(sum(jnp.sum(g**2) for g in jax.tree.leaves(grad)))
            grad = jax.tree.map(lambda g: g * jnp.minimum(1.0, hp.max_grad_norm / (norm + 1e-6)), grad)
            step, new_opt = _ADAM.update(grad, opt)
            new_net = jax.tree.map(lambda p, u: p - hp.lr * u, net, step)
            ok = _finite((parts, new_net)) & ~diverged
            keep = lambda new, old: jax.tree.map(lambda x, y: jnp.where(ok, x, y), new, old)
            return (keep(new_net, net), keep(new_opt, opt), diverged | ~ok), jnp.stack(parts)

        return jax.lax.scan(minibatch, carry, order)

    start = (st.net, st.opt, st.diverged)
    (net, opt, diverged), parts = jax.lax.scan(epoch, start, jax.random.split(k_perm, cfg.epochs))
    st = st._replace(net=net, opt=opt, diverged=diverged, key=key, updates=st.updates + ~diverged)
    return st, parts.reshape(-1, 3).mean(0)


def iteration(cfg: PPOConfig, task: Task, hp: PPOHparams, st: PPOState) -> tuple[PPOState, tuple]:
    """One rollout of every environment, then the update on it."""
    st, roll, last_value, counts = collect(cfg, task, hp, st)
    st, parts = learn(cfg, hp, st, roll, last_value)
    return st, (counts, parts)


def chunk(cfg: PPOConfig, task: Task, hp: PPOHparams, st: PPOState) -> tuple[PPOState, ChunkStats]:
    """iters_per_chunk iterations as one scan."""
    st, (counts, parts) = jax.lax.scan(lambda s, _: iteration(cfg, task, hp, s), st, None, length=cfg.iters_per_chunk)
    mean = parts.mean(0)
    return st, ChunkStats(episodes=counts[0].sum(), successes=counts[1].sum(), return_sum=counts[2].sum(),
                          policy_loss=mean[0], value_loss=mean[1], entropy=mean[2])


def deterministic_actor(st: PPOState) -> tuple[list, jax.Array]:
    """(layers, obs_scale): the deterministic policy tanh(mean) in the DDPG actor's form
    tanh(mlp(layers, obs * obs_scale)) (networks.actor_apply), the observation normalization folded into the
    scale and the first layer's bias."""
    std = jnp.sqrt(st.obs_stats.var + 1e-8)
    first = st.net.actor[0]
    folded = {"w": first["w"], "b": first["b"] - (st.obs_stats.mean / std) @ first["w"]}
    return [folded, *st.net.actor[1:]], 1.0 / std
