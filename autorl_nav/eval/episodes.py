"""Fixed evaluation episodes for any Policy: draw held-out scenarios, run them under evaluation rules, summarize."""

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

EPISODE_SEED = 3_000_017  # root of the scenarios and noise of policy evaluations; training never derives from it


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


def run_episodes(env: NavEnv, policy: Policy, params: EnvParams, world: World, scns: Scenario, n_steps: int,
                 seed: int = EPISODE_SEED) -> Trajectory:
    """(n, ...) trajectories of policy on every scenario under evaluation rules (the first collision ends it)."""
    n = jax.tree.leaves(scns)[0].shape[0]
    keys = jax.random.split(jax.random.fold_in(jax.random.key(seed), 1), n)
    strict = eval_params(params, n_steps)
    run = jax.jit(jax.vmap(lambda s, k: rollout(env, policy, strict, world, s, k, n_steps)))
    return run(scns, keys)


def summarize(traj: Trajectory) -> Summary:
    """Summary of a batch of trajectories."""
    success = np.asarray(traj.success, np.float64)
    n = success.size
    return Summary(episodes=n, success=float(success.mean()), success_se=float(success.std() / np.sqrt(n)),
                   collision=float(np.asarray(jnp.any(traj.collision, -1)).mean()),
                   objective=float(np.asarray(traj.objective).mean()), steps=float(np.asarray(traj.length).mean()))
