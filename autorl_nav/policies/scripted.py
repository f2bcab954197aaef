"""Scripted reference controllers: random, stand still, straight to the goal, into the nearest wall."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from autorl_nav.env.config import EnvConfig
from autorl_nav.policies.base import Policy, latest_frame
from autorl_nav.sim.lidar import beam_angles


def _stateless(name: str, fn) -> Policy:
    """A Policy from fn(obs, key) -> action, with an empty carry."""
    return Policy(name=name, init=lambda key: jnp.zeros(()), act=lambda carry, obs, key: (fn(obs, key), carry))


def random_policy(cfg: EnvConfig) -> Policy:
    """Uniform random (v, omega) within the robot's bounds."""
    lo, hi = (jnp.asarray(b) for b in cfg.action_bounds)
    return _stateless("random", lambda obs, key: jax.random.uniform(key, (2,), minval=lo, maxval=hi))


def stand_still(cfg: EnvConfig) -> Policy:
    """Always (0, 0)."""
    return _stateless("stand-still", lambda obs, key: jnp.zeros(2))


def spin_in_place(cfg: EnvConfig) -> Policy:
    """Always (0, w_max): turning on the spot at full rate."""
    return _stateless("spin-in-place", lambda obs, key: jnp.array([0.0, cfg.w_max]))


def _steer(cfg: EnvConfig, bearing: jax.Array, speed: jax.Array) -> jax.Array:
    """(v, omega): turn toward bearing [rad], drive forward at speed [m/s] only when roughly facing it."""
    omega = jnp.clip(2.0 * bearing, -cfg.w_max, cfg.w_max)
    v = jnp.where(jnp.abs(bearing) < 0.5, speed, 0.0)
    return jnp.stack([jnp.clip(v, cfg.v_min, cfg.v_max), omega])


def straight_to_goal(cfg: EnvConfig) -> Policy:
    """Turn toward the first observed target (P2P goal, PF next waypoint) and drive at it, ignoring obstacles."""
    def act(obs, key):
        _, goal = latest_frame(cfg, obs)
        return _steer(cfg, goal[1], jnp.minimum(cfg.v_max, 1.5 * goal[0]))
    return _stateless("straight-to-goal", act)


def into_nearest_wall(cfg: EnvConfig) -> Policy:
    """Turn toward the shortest lidar beam and drive into it at full speed (a reward-hacking probe)."""
    angles = jnp.asarray(beam_angles(cfg.n_beams, cfg.fov))

    def act(obs, key):
        lidar, _ = latest_frame(cfg, obs)
        return _steer(cfg, angles[jnp.argmin(lidar)], jnp.float32(cfg.v_max))
    return _stateless("into-nearest-wall", act)
