"""Held-out evaluation of an actor: the true objective under evaluation rules, and the shaped return, rolled out
through the one evaluation path (eval/episodes.py)."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from autorl_nav.env.config import EnvParams, eval_params
from autorl_nav.env.env import NavEnv
from autorl_nav.env.state import Scenario
from autorl_nav.eval.episodes import episode_keys, outcomes, rollout_batch, scenarios
from autorl_nav.eval.rollout import Trajectory
from autorl_nav.policies.networks import actor_policy, obs_scale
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
    reversals: jax.Array  # () forward/reverse switches per episode under evaluation rules (the paper's twirling)


def eval_scenarios(cfg: TrainConfig, params: EnvParams, world: World, seed: int = EVAL_SEED) -> Scenario:
    """(n, ...) the fixed evaluation episodes, from a held-out seed."""
    return scenarios(NavEnv(cfg.env), params, world, cfg.eval_episodes, seed)


def rollouts(cfg: TrainConfig, actor: list, rules: EnvParams, world: World, scenarios: Scenario,
             seed: int = EVAL_SEED, scale: jax.Array | None = None) -> Trajectory:
    """(n, ...) the actor's trajectories on every evaluation scenario under one rule set (its time limit for every
    episode), with the evaluation's noise keys; scale is the actor's (obs_dim,) input scale (None: obs_scale's)."""
    env = cfg.env
    scale = obs_scale(env) if scale is None else scale
    policy = actor_policy(actor, scale, *(jnp.asarray(b) for b in env.action_bounds), "actor")
    n = cfg.eval_episodes
    return rollout_batch(NavEnv(env), policy, rules, world, scenarios, episode_keys(n, seed),
                         jnp.broadcast_to(rules.max_steps, (n,)), cfg.eval_max_steps)


def evaluate(cfg: TrainConfig, actor: list, params: EnvParams, world: World, scenarios: Scenario,
             seed: int = EVAL_SEED, scale: jax.Array | None = None) -> EvalStats:
    """Run the actor (input scale as in rollouts) on every evaluation scenario twice: under eval_params (objective)
    and training rules (return); the two runs are one rollout vmapped over both rule sets (one loop to compile)."""
    rules = jax.tree.map(lambda a, b: jnp.stack([a, b]), eval_params(params, cfg.eval_max_steps),
                         params._replace(max_steps=jnp.minimum(params.max_steps, cfg.eval_max_steps)))
    both = jax.vmap(lambda p: rollouts(cfg, actor, p, world, scenarios, seed, scale))(rules)
    ev, tr = (outcomes(jax.tree.map(lambda a: a[i], both)) for i in (0, 1))
    n = cfg.eval_episodes
    return EvalStats(objective=ev.objective.mean(), objective_se=ev.objective.std() / jnp.sqrt(n),
                     success=ev.success.mean(), collision=ev.collision.mean(), shaped_return=tr.shaped_return.mean(),
                     reversals=ev.reversals.mean())
