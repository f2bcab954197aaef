"""Artificial potential fields (Khatib 1986) on lidar clearance, for P2P goals and PF waypoints (path-guided APF,
Chiang et al. 2015: the attractive target is the next guidance waypoint).

In the robot frame, the attraction is a unit vector toward the target (strength `attract`). Each lidar return
closer than `influence` (d0) [m] pushes with Khatib's gradient `repulse * (1/r - 1/d0) / r^2` along its beam,
away from the obstacle, scaled by min(1, d_target / d0)^2 so that a target near a wall stays reachable (Ge & Cui
2000). A vortex term (De Luca & Oriolo 1994) adds the repulsion turned 90 degrees toward the target's side, so
that an obstacle straight ahead is skirted instead of stalling the robot where attraction and repulsion cancel
(weight 0: Khatib's field). The robot turns toward the net force (omega = turn_gain * angle) and drives forward
when the force lies ahead (v = v_max cos(angle), slower near the target and near obstacles); within
`stop_radius` of the target it stands.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from autorl_nav.env.config import EnvConfig
from autorl_nav.policies.base import Policy, latest_frame
from autorl_nav.sim.lidar import beam_angles


class APFParams(NamedTuple):
    """Traced gains, () float32 each (searchable, vmappable)."""

    attract: jax.Array  # strength of the unit attraction [1]
    repulse: jax.Array  # Khatib's eta [m^3]
    influence: jax.Array  # d0: returns beyond it do not push [m]
    turn_gain: jax.Array  # omega per radian of force angle [1/s]
    slow_radius: jax.Array  # speed fades inside this distance of the target [m]
    stop_radius: jax.Array  # stand within this distance of the target [m]
    clearance_slow: jax.Array  # speed scales with the nearest return / clearance_slow, up to 1 [m]
    vortex: jax.Array  # weight of the repulsion turned 90 degrees toward the target's side [1]


# Tuned on train_gdc3_wing by bench/tune_baselines.py (docs/baselines.md has the search and its result).
APF_DEFAULTS = dict(attract=1.14, repulse=0.0487, influence=1.81, turn_gain=1.00, slow_radius=1.42, stop_radius=0.1,
                    clearance_slow=0.429, vortex=0.211)


def apf_params(**overrides: float) -> APFParams:
    """APFParams from the tuned defaults with named overrides (unknown names raise)."""
    unknown = set(overrides) - set(APF_DEFAULTS)
    if unknown:
        raise ValueError(f"unknown APF parameter(s) {sorted(unknown)}; known: {sorted(APF_DEFAULTS)}")
    return APFParams(**{k: jnp.float32(v) for k, v in {**APF_DEFAULTS, **overrides}.items()})


def apf_force(lidar: jax.Array, angles: jax.Array, target: jax.Array, p: APFParams) -> jax.Array:
    """(2,) net force in the robot frame from ranges (n_beams,) [m] at angles (n_beams,) [rad] and the target
    (distance [m], bearing [rad])."""
    attraction = p.attract * jnp.stack([jnp.cos(target[1]), jnp.sin(target[1])])
    r = jnp.maximum(lidar, 1e-3)
    near_goal = jnp.minimum(1.0, target[0] / p.influence) ** 2  # Ge & Cui 2000: obstacles near the goal push less
    push = jnp.where(r < p.influence, near_goal * p.repulse * (1.0 / r - 1.0 / p.influence) / r**2, 0.0)
    repulsion = -jnp.stack([jnp.sum(push * jnp.cos(angles)), jnp.sum(push * jnp.sin(angles))])
    obstacle = jnp.sum(push * angles) / jnp.maximum(jnp.sum(push), 1e-9)  # mean bearing of what pushes [rad]
    side = jnp.where(jnp.sin(target[1] - obstacle) < 0, -1.0, 1.0)  # the target lies left (+1) or right of it
    vortex = p.vortex * side * jnp.stack([-repulsion[1], repulsion[0]])  # the repulsion turned 90 deg that way
    return attraction + repulsion + vortex


def apf_action(cfg: EnvConfig, lidar: jax.Array, angles: jax.Array, target: jax.Array, p: APFParams) -> jax.Array:
    """(2,) (v [m/s], omega [rad/s]) within the robot's bounds toward the net force."""
    force = apf_force(lidar, angles, target, p)
    angle = jnp.arctan2(force[1], force[0])
    omega = jnp.clip(p.turn_gain * angle, -cfg.w_max, cfg.w_max)
    ahead = jnp.maximum(jnp.cos(angle), 0.0)
    slow = jnp.minimum(1.0, target[0] / p.slow_radius) * jnp.minimum(1.0, jnp.min(lidar) / p.clearance_slow)
    v = cfg.v_max * ahead * slow
    stand = target[0] < p.stop_radius
    return jnp.where(stand, jnp.zeros(2), jnp.stack([jnp.clip(v, cfg.v_min, cfg.v_max), omega]))


def apf_policy(cfg: EnvConfig, p: APFParams | None = None) -> Policy:
    """APF toward the first observed target: the P2P goal, or the PF task's next waypoint (prm-apf)."""
    p = apf_params() if p is None else p
    angles = jnp.asarray(beam_angles(cfg.n_beams, cfg.fov))

    def act(carry, obs, key):
        lidar, goal = latest_frame(cfg, obs)
        return apf_action(cfg, lidar, angles, goal[:2], p), carry
    return Policy(name="apf" if cfg.task == "p2p" else "prm-apf", init=lambda key: jnp.zeros(()), act=act)
