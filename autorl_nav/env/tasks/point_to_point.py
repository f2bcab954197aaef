"""Point to point (P2P): reach a goal 5-10 m away without collision (paper, Section III)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from autorl_nav.env.config import EnvConfig, EnvParams
from autorl_nav.env.state import P2PState, Scenario
from autorl_nav.env.tasks.base import in_region, polar, random_heading, sample_building, sample_free_points
from autorl_nav.sim.grid import World, building_at, n_buildings

GOAL_CANDIDATES = 32  # goals drawn per reset at a valid distance; the first inside the start region is taken


def sample_scenario(key: jax.Array, cfg: EnvConfig, params: EnvParams, world: World) -> Scenario:
    """A start pose and a goal in the start region of a random building of the world's pool, with goal_min_dist <=
    |goal - start| <= goal_max_dist."""
    k_start, k_dist, k_dir, k_head = jax.random.split(key, 4)
    b = sample_building(key, world)
    start, anywhere = sample_free_points(k_start, world, 2, b)
    dist = jax.random.uniform(k_dist, (GOAL_CANDIDATES,), minval=params.goal_min_dist, maxval=params.goal_max_dist)
    angle = jax.random.uniform(k_dir, (GOAL_CANDIDATES,), minval=-jnp.pi, maxval=jnp.pi)
    cands = start + dist[:, None] * jnp.stack([jnp.cos(angle), jnp.sin(angle)], -1)
    ok = in_region(world, cands)
    if n_buildings(world) > 1:  # a neighbour's region in the atlas is not this building's
        ok = ok & (building_at(world, cands) == b)
    goal = jnp.where(ok.any(), cands[jnp.argmax(ok)], anywhere)  # no candidate fits: any start-region point
    pose = jnp.concatenate([start, random_heading(k_head)[None]])
    path = jnp.zeros((world.paths.shape[1], 2)).at[:].set(goal)
    return Scenario(pose=pose, goal=goal, path=path.at[0].set(start), path_len=jnp.int32(2))


def init(cfg: EnvConfig, params: EnvParams, scenario: Scenario) -> P2PState:
    """Task state at the start pose."""
    dist = jnp.linalg.norm(scenario.goal - scenario.pose[:2])
    return P2PState(goal=scenario.goal, remaining=dist, reached_eval=dist <= params.eval_goal_radius)


def update(cfg: EnvConfig, params: EnvParams, ts: P2PState, pose: jax.Array, action: jax.Array,
           gap: jax.Array, collided: jax.Array) -> tuple[P2PState, dict, jax.Array, jax.Array, jax.Array]:
    """(task state, unweighted reward terms, goal reached, true objective, success) after a step to pose."""
    dist = jnp.linalg.norm(ts.goal - pose[:2])
    reached = dist <= params.goal_radius
    reached_eval = ts.reached_eval | ((dist <= params.eval_goal_radius) & ~collided)
    terms = {
        "step": jnp.float32(1.0),
        "goal_dist": -dist,
        "collision": collided.astype(jnp.float32),
        "turning": -jnp.abs(action[1]),
        "clearance": gap,
        "goal": reached.astype(jnp.float32),
        "progress": ts.remaining - dist,
    }
    ts = P2PState(goal=ts.goal, remaining=dist, reached_eval=reached_eval)
    objective = reached_eval.astype(jnp.float32)
    return ts, terms, reached, objective, reached_eval


def observe_goal(cfg: EnvConfig, ts: P2PState, pose_est: jax.Array) -> jax.Array:
    """(2,) goal (distance [m], bearing [rad]) from the estimated pose."""
    return polar(ts.goal[None], pose_est)[0]
