"""One rollout for every policy: a jitted scan over fixed-length episodes (vmap over episodes at the call site)."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from autorl_nav.env.config import EnvParams
from autorl_nav.env.env import NavEnv
from autorl_nav.env.state import EnvState, Scenario
from autorl_nav.policies.base import Policy
from autorl_nav.sim.grid import World


class Trajectory(NamedTuple):
    """One episode, padded to n_steps after it ends (alive is False there)."""

    poses: jax.Array  # (n_steps + 1, 3) true poses [m, m, rad], from the start
    actions: jax.Array  # (n_steps, 2) commanded (v, omega)
    rewards: jax.Array  # (n_steps,) shaped reward, 0 after the end
    alive: jax.Array  # (n_steps,) bool: the step happened inside the episode
    terms: dict  # name -> (n_steps,) unweighted reward terms
    collision: jax.Array  # (n_steps,) bool
    wall_clearance: jax.Array  # (n_steps,) gap from the robot's disc to the nearest wall after each step [m]
    ped_clearance: jax.Array  # (n_steps,) ... to the nearest pedestrian [m] (inf if none); both inf after the end
    objective: jax.Array  # () true objective at the end
    success: jax.Array  # () bool
    terminated: jax.Array  # () bool: ended by goal or collision (not by the time limit)
    length: jax.Array  # () int32 steps taken
    wall_collision: jax.Array  # () bool: a step inside the episode hit a wall
    ped_collision: jax.Array  # () bool: ... a pedestrian


def rollout(env: NavEnv, policy: Policy, params: EnvParams, world: World, scenario: Scenario, key: jax.Array,
            n_steps: int) -> Trajectory:
    """Run policy from scenario for up to n_steps; steps after the episode's end change nothing."""
    k_reset, k_pol, k_run = jax.random.split(key, 3)
    state, obs = env.reset_to(k_reset, params, world, scenario)

    class Carry(NamedTuple):
        state: EnvState
        obs: jax.Array
        pcarry: jax.Array
        ended: jax.Array
        term: jax.Array
        objective: jax.Array
        success: jax.Array

    def body(c: Carry, key):
        k_act, k_step = jax.random.split(key)
        action, pcarry = policy.act(c.pcarry, c.obs, k_act)
        state, obs, reward, term, trunc, info = env.step(k_step, c.state, action, params, world)
        alive = ~c.ended
        keep = lambda new, old: jax.tree.map(lambda a, b: jnp.where(alive, a, b), new, old)
        nxt = Carry(state=keep(state, c.state), obs=keep(obs, c.obs), pcarry=keep(pcarry, c.pcarry),
                    ended=c.ended | term | trunc, term=jnp.where(alive, term, c.term),
                    objective=jnp.where(alive, info.objective, c.objective),
                    success=jnp.where(alive, info.success, c.success))
        out = (nxt.state.pose, action, jnp.where(alive, reward, 0.0), alive,
               jax.tree.map(lambda v: jnp.where(alive, v, 0.0), info.terms), info.collision & alive,
               info.wall_collision & alive, info.ped_collision & alive,
               jnp.where(alive, info.wall_clearance, jnp.inf), jnp.where(alive, info.ped_clearance, jnp.inf))
        return nxt, out

    init = Carry(state=state, obs=obs, pcarry=policy.init(k_pol), ended=jnp.bool_(False), term=jnp.bool_(False),
                 objective=jnp.float32(0.0), success=jnp.bool_(False))
    last, out = jax.lax.scan(body, init, jax.random.split(k_run, n_steps))
    poses, actions, rewards, alive, terms, collision, wall_hit, ped_hit, wall_gap, ped_gap = out
    return Trajectory(poses=jnp.concatenate([state.pose[None], poses]), actions=actions, rewards=rewards, alive=alive,
                      terms=terms, collision=collision, wall_clearance=wall_gap, ped_clearance=ped_gap,
                      objective=last.objective, success=last.success, terminated=last.term,
                      length=alive.sum().astype(jnp.int32), wall_collision=wall_hit.any(), ped_collision=ped_hit.any())
