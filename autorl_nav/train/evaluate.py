"""Held-out evaluation of an actor: the true objective under evaluation rules, and the shaped return."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from autorl_nav.env.config import EnvParams, eval_params
from autorl_nav.env.env import NavEnv
from autorl_nav.env.state import Scenario
from autorl_nav.eval.episodes import scenarios
from autorl_nav.eval.rollout import Trajectory, rollout
from autorl_nav.policies.base import Policy
from autorl_nav.policies.networks import actor_apply, obs_scale, to_env_action
from autorl_nav.sim.grid import World
from autorl_nav.train.config import TrainConfig

EVAL_SEED = 2_000_003  # root of evaluation scenarios and noise; training keys never derive from it


class EvalStats(NamedTuple):
    """Means over the evaluation episodes (one value per agent)."""

    objective: jax.Array  # () true objective under evaluation rules
    objective_se: jax.Array  # () its standard error
    success: jax.Array  # () success rate
    collision: jax.Array  # () fraction that ended in a collision
    shaped_return: jax.Array  # () shaped return under the training rules


def actor_policy(cfg: TrainConfig, actor: list) -> Policy:
    """The deterministic actor as a Policy."""
    scale = jnp.asarray(obs_scale(cfg.env))
    low = jnp.array([cfg.env.v_min, -cfg.env.w_max])
    high = jnp.array([cfg.env.v_max, cfg.env.w_max])
    act = lambda carry, obs, key: (to_env_action(actor_apply(actor, obs, scale), low, high), carry)
    return Policy(name="ddpg", init=lambda key: jnp.zeros(()), act=act)


def eval_scenarios(cfg: TrainConfig, params: EnvParams, world: World, seed: int = EVAL_SEED) -> Scenario:
    """(n, ...) the fixed evaluation episodes, from a held-out seed."""
    return scenarios(NavEnv(cfg.env), params, world, cfg.eval_episodes, seed)


def rollouts(cfg: TrainConfig, actor: list, rules: EnvParams, world: World, scenarios: Scenario,
             seed: int = EVAL_SEED) -> Trajectory:
    """(n, ...) the actor's trajectories on every evaluation scenario under one rule set, with the evaluation's
    noise keys."""
    env, policy = NavEnv(cfg.env), actor_policy(cfg, actor)
    keys = jax.random.split(jax.random.fold_in(jax.random.key(seed), 1), cfg.eval_episodes)
    return jax.vmap(lambda s, k: rollout(env, policy, rules, world, s, k, cfg.eval_max_steps))(scenarios, keys)


def evaluate(cfg: TrainConfig, actor: list, params: EnvParams, world: World, scenarios: Scenario,
             seed: int = EVAL_SEED) -> EvalStats:
    """Run the actor on every evaluation scenario twice: under eval_params (objective) and training rules (return);
    the two runs are one rollout vmapped over both rule sets (one loop to compile, not two)."""
    rules = jax.tree.map(lambda a, b: jnp.stack([a, b]), eval_params(params, cfg.eval_max_steps),
                         params._replace(max_steps=jnp.minimum(params.max_steps, cfg.eval_max_steps)))
    both = jax.vmap(lambda p: rollouts(cfg, actor, p, world, scenarios, seed))(rules)
    ev, tr = (jax.tree.map(lambda a: a[i], both) for i in (0, 1))
    n = cfg.eval_episodes
    return EvalStats(objective=ev.objective.mean(), objective_se=ev.objective.std() / jnp.sqrt(n),
                     success=ev.success.mean(), collision=ev.collision.any(-1).mean(),
                     shaped_return=tr.rewards.sum(-1).mean())
