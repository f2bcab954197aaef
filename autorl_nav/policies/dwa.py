"""The dynamic window approach (Fox, Burgard, Thrun 1997) on lidar returns, for P2P goals and PF waypoints.

Each control step: the dynamic window is the set of (v, omega) reachable from the last command within one period
under the acceleration limits, intersected with the robot's bounds (v >= 0: the 220 degree lidar cannot see
behind); a grid of n_v x n_w velocities in it is simulated as arcs over `horizon` seconds (robot frame). A
velocity's dist is how far its arc runs before the robot's disc (plus a margin) meets a lidar return (at most
`clearance_cap`); it is admissible when the robot can brake within it: |v| dt + v^2 / (2 accel_v) <= dist
(Fox's v <= sqrt(2 dist accel_v), plus the step it takes before braking starts). The chosen velocity maximizes

    heading * (1 - |bearing of the target from the arc's end| / pi) + clearance * min(gap, cap) / cap
    + velocity * v / v_max + progress * (how much closer the arc's end is to the target) / (v_max * horizon)

with gap the closest the disc comes to a return along the arc. The progress term (not in Fox et al., whose
targets were far) makes the robot slow down onto a near target instead of circling it; within `stop_radius` it
brakes to rest; when blocked it rotates (dwa_action). The carry is the last command (its velocity estimate).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from autorl_nav.env.config import EnvConfig
from autorl_nav.policies.base import Policy, latest_frame
from autorl_nav.sim.lidar import beam_angles

_N_V, _N_W, _N_SIM = 7, 15, 12  # velocity grid and arc samples (static: they set shapes; 12 samples of a 2 s arc at 1 m/s lie closer than the disc)


class DWAParams(NamedTuple):
    """Traced gains and limits, () float32 each (searchable, vmappable)."""

    accel_v: jax.Array  # linear acceleration limit [m/s^2]
    accel_w: jax.Array  # angular acceleration limit [rad/s^2]
    horizon: jax.Array  # arc simulation time [s]
    heading: jax.Array  # weight of the heading term [1]
    clearance: jax.Array  # weight of the clearance term [1]
    velocity: jax.Array  # weight of the velocity term [1]
    progress: jax.Array  # weight of the progress term [1]
    clearance_cap: jax.Array  # clearance beyond this counts as this [m]
    margin: jax.Array  # extra gap kept between the disc and a return [m]
    stop_radius: jax.Array  # within this distance of the target the robot brakes to rest [m]
    stuck_speed: jax.Array  # no admissible velocity above this, away from the target, means blocked: rotate [m/s]


# Tuned on train_gdc3_wing by bench/tune_baselines.py (docs/baselines.md has the search and its result).
DWA_DEFAULTS = dict(accel_v=2.02, accel_w=3.49, horizon=1.96, heading=1.05, clearance=0.622, velocity=0.734,
                    progress=1.12, clearance_cap=2.83, margin=0.0522, stop_radius=0.1, stuck_speed=0.219)


def dwa_params(**overrides: float) -> DWAParams:
    """DWAParams from the tuned defaults with named overrides (unknown names raise)."""
    unknown = set(overrides) - set(DWA_DEFAULTS)
    if unknown:
        raise ValueError(f"unknown DWA parameter(s) {sorted(unknown)}; known: {sorted(DWA_DEFAULTS)}")
    return DWAParams(**{k: jnp.float32(v) for k, v in {**DWA_DEFAULTS, **overrides}.items()})


def dynamic_window(cfg: EnvConfig, last: jax.Array, p: DWAParams) -> jax.Array:
    """(2, 2) [[v_lo, v_hi], [w_lo, w_hi]] reachable from the last command (2,) in one control period."""
    dv, dw = p.accel_v * cfg.dt, p.accel_w * cfg.dt
    v_lo = jnp.maximum(jnp.maximum(cfg.v_min, 0.0), last[0] - dv)  # no reversing: the lidar cannot see behind
    v_hi = jnp.minimum(cfg.v_max, jnp.maximum(last[0] + dv, v_lo))
    w_lo, w_hi = jnp.maximum(-cfg.w_max, last[1] - dw), jnp.minimum(cfg.w_max, last[1] + dw)
    return jnp.array([[v_lo, v_hi], [w_lo, w_hi]])


def _arcs(v: jax.Array, w: jax.Array, horizon: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Robot-frame points (C, S) x, y [m] and end headings (C,) [rad] of arcs at velocities v, w (C,)."""
    t = horizon * jnp.arange(1, _N_SIM + 1) / _N_SIM  # (S,)
    th = w[:, None] * t
    small = jnp.abs(w[:, None]) < 1e-3
    safe_w = jnp.where(small, 1.0, w[:, None])
    x = jnp.where(small, v[:, None] * t, v[:, None] * jnp.sin(th) / safe_w)
    y = jnp.where(small, 0.5 * v[:, None] * w[:, None] * t**2, v[:, None] * (1.0 - jnp.cos(th)) / safe_w)
    return x, y, th[:, -1]


def dwa_scores(cfg: EnvConfig, lidar: jax.Array, angles: jax.Array, target: jax.Array, last: jax.Array,
               p: DWAParams) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(C, 2) candidate velocities in the window, (C,) their objective (-inf where not admissible), (C,) admissible."""
    win = dynamic_window(cfg, last, p)
    v, w = jnp.meshgrid(jnp.linspace(win[0, 0], win[0, 1], _N_V), jnp.linspace(win[1, 0], win[1, 1], _N_W),
                        indexing="ij")
    v, w = v.reshape(-1), w.reshape(-1)
    x, y, end_heading = _arcs(v, w, p.horizon)
    seen = lidar < cfg.max_range - 1e-3  # beams at max range saw nothing
    ox, oy = lidar * jnp.cos(angles), lidar * jnp.sin(angles)  # (B,)
    d2 = jnp.min(jnp.where(seen, (x[..., None] - ox) ** 2 + (y[..., None] - oy) ** 2, jnp.inf), -1)  # (C, S)
    hits = d2 < (cfg.robot_radius + p.margin) ** 2
    gap = jnp.sqrt(jnp.min(d2, 1)) - cfg.robot_radius  # (C,) closest the disc comes to a return [m]
    travelled = jnp.abs(v)[:, None] * p.horizon * jnp.arange(0, _N_SIM) / _N_SIM  # (C, S) path before sample s
    dist = jnp.where(jnp.any(hits, 1), jnp.min(jnp.where(hits, travelled, jnp.inf), 1), p.clearance_cap)
    dist = jnp.minimum(dist, p.clearance_cap)  # Fox's dist(v, w): free travel along the arc [m]
    admissible = (dist > 0) & (jnp.abs(v) * cfg.dt + v * v / (2.0 * p.accel_v) <= dist)  # brakes in time
    tx, ty = target[0] * jnp.cos(target[1]), target[0] * jnp.sin(target[1])
    to_target = jnp.arctan2(ty - y[:, -1], tx - x[:, -1]) - end_heading
    heading = 1.0 - jnp.abs(jnp.arctan2(jnp.sin(to_target), jnp.cos(to_target))) / jnp.pi
    progress = (target[0] - jnp.hypot(tx - x[:, -1], ty - y[:, -1])) / (cfg.v_max * p.horizon)
    score = (p.heading * heading + p.clearance * jnp.clip(gap, 0.0, p.clearance_cap) / p.clearance_cap
             + p.velocity * v / cfg.v_max + p.progress * progress)
    return jnp.stack([v, w], -1), jnp.where(admissible, score, -jnp.inf), admissible


def dwa_action(cfg: EnvConfig, lidar: jax.Array, angles: jax.Array, target: jax.Array, last: jax.Array,
               p: DWAParams) -> jax.Array:
    """(2,) the best admissible velocity of the window. When none is admissible, or none faster than stuck_speed
    away from the target (blocked), rotate recovery: the slowest forward speed of the window, turning as
    fast as the window allows, on in the direction of the last turn (else toward the target's side); the greedy
    objective alone would face a blocked target for ever."""
    cand, score, admissible = dwa_scores(cfg, lidar, angles, target, last, p)
    best = cand[jnp.argmax(score)]
    win = dynamic_window(cfg, last, p)
    turn = jnp.where(jnp.abs(last[1]) > 1e-3, jnp.sign(last[1]), jnp.where(target[1] >= 0, 1.0, -1.0))  # keep turning
    fallback = jnp.stack([jnp.clip(0.0, win[0, 0], win[0, 1]), jnp.where(turn > 0, win[1, 1], win[1, 0])])
    blocked = ~jnp.any(admissible & (cand[:, 0] > p.stuck_speed)) & (target[0] > p.stop_radius + 0.5)
    act = jnp.where(jnp.any(admissible) & ~blocked, best, fallback)
    stand = (target[0] < p.stop_radius) & (win[0, 0] <= 0.0) & (win[0, 1] >= 0.0)
    return jnp.where(stand, jnp.stack([0.0, jnp.clip(0.0, win[1, 0], win[1, 1])]), act)


def dwa_policy(cfg: EnvConfig, p: DWAParams | None = None) -> Policy:
    """DWA toward the first observed target: the P2P goal, or the PF task's next waypoint (prm-dwa)."""
    p = dwa_params() if p is None else p
    angles = jnp.asarray(beam_angles(cfg.n_beams, cfg.fov))

    def act(last, obs, key):
        lidar, goal = latest_frame(cfg, obs)
        action = dwa_action(cfg, lidar, angles, goal[:2], last, p)
        return action, action
    return Policy(name="dwa" if cfg.task == "p2p" else "prm-dwa", init=lambda key: jnp.zeros(2), act=act)
