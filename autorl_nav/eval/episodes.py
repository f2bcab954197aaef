"""The one evaluation path for any Policy: draw held-out scenarios, roll the policy out over a batch of them with
given per-episode keys and time limits, and reduce the trajectories to per-episode outcomes and a summary.

Training's held-out evaluation (train/evaluate.py), the search's judging, the baselines benchmark and
`autorl-nav evaluate` (eval/evaluate.py) all roll out through rollout_batch."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from autorl_nav.env.config import EnvParams, eval_params
from autorl_nav.env.env import NavEnv
from autorl_nav.env.state import Scenario
from autorl_nav.eval.rollout import Trajectory, rollout
from autorl_nav.policies.base import Policy
from autorl_nav.sim.grid import World

REVERSAL_SPEED = 0.05  # |v| [m/s] below which a command counts as neither forward nor reverse

EPISODE_SEED = 3_000_017  # root of the scenarios and noise of policy evaluations; training never derives from it


class Outcomes(NamedTuple):
    """Per-episode results of a batch of trajectories (n,)."""

    success: jax.Array  # (n,) bool: reached the goal (P2P) or every waypoint (PF) without collision
    collision: jax.Array  # (n,) bool: a step collided
    objective: jax.Array  # (n,) true objective at the end (P2P: success; PF: waypoint fraction)
    steps: jax.Array  # (n,) int32 episode length [steps]
    shaped_return: jax.Array  # (n,) sum of the shaped rewards under the rules it ran with
    reversals: jax.Array  # (n,) int32 switches between forward and reverse commands (reversal_count)


class Summary(NamedTuple):
    """Success and its spread over a batch of episodes."""

    episodes: int
    success: float  # fraction of episodes that reached the goal (P2P) or every waypoint (PF) without collision
    success_se: float  # binomial standard error of success
    collision: float  # fraction that ended in a collision
    objective: float  # mean true objective (P2P: success; PF: waypoint fraction)
    steps: float  # mean episode length [steps]


def scenarios(env: NavEnv, params: EnvParams, world: World, n: int, seed: int = EPISODE_SEED) -> Scenario:
    """(n, ...) scenarios drawn from a held-out seed."""
    keys = jax.random.split(jax.random.key(seed), n)
    return jax.vmap(env.sample_scenario, in_axes=(0, None, None))(keys, params, world)


def episode_keys(n: int, seed: int = EPISODE_SEED) -> jax.Array:
    """(n,) rollout keys (noise, crowd) of the episodes drawn by scenarios(..., n, seed)."""
    return jax.random.split(jax.random.fold_in(jax.random.key(seed), 1), n)


def rollout_batch(env: NavEnv, policy: Policy, params: EnvParams, world: World, scns: Scenario, keys: jax.Array,
                  limits: jax.Array, n_steps: int) -> Trajectory:
    """(n, ...) trajectories of policy on scenarios scns (n, ...) with rollout keys (n,), each episode ending at its
    own time limit limits (n,) [steps] (at most n_steps); pure and not jitted: callers jit or vmap it."""
    one = lambda s, k, limit: rollout(env, policy, params._replace(max_steps=limit), world, s, k, n_steps)
    return jax.vmap(one)(scns, keys, limits)


def run_episodes(env: NavEnv, policy: Policy, params: EnvParams, world: World, scns: Scenario, n_steps: int,
                 seed: int = EPISODE_SEED) -> Trajectory:
    """(n, ...) trajectories of policy on every scenario under evaluation rules (the first collision ends it), n_steps
    long, with the keys of seed; jitted."""
    n = jax.tree.leaves(scns)[0].shape[0]
    strict = eval_params(params, n_steps)
    limits = jnp.broadcast_to(strict.max_steps, (n,))
    return jax.jit(lambda s, k: rollout_batch(env, policy, strict, world, s, k, limits, n_steps))(scns,
                                                                                              episode_keys(n, seed))


def reversal_count(v: jax.Array, alive: jax.Array) -> jax.Array:
    """(n,) int32 switches between forward and reverse commands (the paper's twirling): each command of
    |v| >= REVERSAL_SPEED compared with the previous such one; v [m/s], alive (n, T)."""
    sign = jnp.where(alive & (jnp.abs(v) >= REVERSAL_SPEED), jnp.sign(v), 0.0)

    def step(last, s):
        return jnp.where(s != 0, s, last), (s != 0) & (last != 0) & (s != last)

    _, switched = jax.lax.scan(step, jnp.zeros(v.shape[0], v.dtype), sign.T)
    return switched.sum(0, dtype=jnp.int32)


def outcomes(traj: Trajectory) -> Outcomes:
    """Per-episode outcomes of a batch of trajectories (n, ...)."""
    return Outcomes(success=traj.success, collision=jnp.any(traj.collision, -1), objective=traj.objective,
                    steps=traj.length, shaped_return=traj.rewards.sum(-1),
                    reversals=reversal_count(traj.actions[..., 0], traj.alive))


def summarize(traj: Trajectory) -> Summary:
    """Summary of a batch of trajectories."""
    out = outcomes(traj)
    success = np.asarray(out.success, np.float64)
    n = success.size
    return Summary(episodes=n, success=float(success.mean()), success_se=float(success.std() / np.sqrt(n)),
                   collision=float(np.asarray(out.collision).mean()),
                   objective=float(np.asarray(out.objective).mean()), steps=float(np.asarray(out.steps).mean()))
