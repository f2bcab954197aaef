"""Static environment configuration (sets shapes) and traced parameters (can be vmapped or searched)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

TASKS = ("p2p", "pf")
P2P_TERMS = ("step", "goal_dist", "collision", "turning", "clearance", "goal", "progress")
PF_TERMS = ("step", "dist", "collision", "clearance", "progress", "goal")


def reward_terms(task: str) -> tuple[str, ...]:
    """Names of the task's reward terms, in the order of the weight vector."""
    return {"p2p": P2P_TERMS, "pf": PF_TERMS}[_check_task(task)]


def _check_task(task: str) -> str:
    """The task name, or a ValueError that lists the known ones."""
    if task not in TASKS:
        raise ValueError(f"task must be one of {TASKS}, got {task!r}")
    return task


@dataclass(frozen=True)
class EnvConfig:
    """Everything that sets an array shape or a compiled constant; hashable, one compile per value."""

    task: str = "p2p"
    n_beams: int = 64
    fov: float = math.radians(220.0)  # [rad]
    max_range: float = 10.0  # [m]
    lidar_iters: int = 24  # ray traversal iterations (accuracy: bench/sim_throughput.py)
    history: int = 3  # theta_n: observation frames stacked
    n_partial: int = 2  # PF: upcoming waypoints observed
    max_waypoints: int = 128  # PF: densified waypoints kept per path
    pf_targets: str = "densified"  # PF: the observed waypoints are the path densified at wp_spacing, or its "vertices"
    dt: float = 0.2  # control period [s] (5 Hz)
    v_min: float = -0.2  # [m/s]
    v_max: float = 1.0  # [m/s]
    w_max: float = 1.0  # [rad/s]
    robot_radius: float = 0.15  # [m]
    n_pedestrians: int = 0  # pedestrian slots (EnvParams.ped_count of them walk)
    ped_count_min: int = -1  # >= 0: each episode draws its walking count from ped_count_min..n_pedestrians instead
    #   (training among crowds of every size); -1: EnvParams.ped_count walk
    ped_substeps: int = 1  # social force integration steps per control period

    def __post_init__(self) -> None:
        """Reject values out of range, naming the field."""
        _check_task(self.task)
        checks = {
            "n_beams": self.n_beams >= 1,
            "fov": 0 < self.fov <= 2 * math.pi,
            "max_range": self.max_range > 0,
            "lidar_iters": self.lidar_iters >= 1,
            "history": self.history >= 1,
            "n_partial": self.n_partial >= 1,
            "max_waypoints": self.max_waypoints >= 2,
            "dt": self.dt > 0,
            "v_max": self.v_max > self.v_min,
            "w_max": self.w_max > 0,
            "robot_radius": self.robot_radius > 0,
            "n_pedestrians": self.n_pedestrians >= 0,
            "ped_count_min": -1 <= self.ped_count_min <= self.n_pedestrians,
            "ped_substeps": self.ped_substeps >= 1,
            "pf_targets": self.pf_targets in ("densified", "vertices"),
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"EnvConfig.{name} out of range: {getattr(self, name)!r}")

    @property
    def goal_dim(self) -> int:
        """Length of the goal observation: (distance, bearing) per target."""
        return 2 if self.task == "p2p" else 2 * self.n_partial

    @property
    def frame_dim(self) -> int:
        """Length of one observation frame: lidar ranges then goal observation."""
        return self.n_beams + self.goal_dim

    @property
    def obs_dim(self) -> int:
        """Length of the flat observation: `history` frames, oldest first."""
        return self.history * self.frame_dim

    @property
    def action_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) (2,) float32 robot limits: [v_min, -w_max] and [v_max, w_max] [m/s, rad/s]."""
        return (np.array([self.v_min, -self.w_max], np.float32), np.array([self.v_max, self.w_max], np.float32))


@dataclass(frozen=True)
class ObservationLayout:
    """Where each part of the flat observation (obs_dim,) lies (docs/observations.md); every method returns a slice.

    The observation is `history` frames, oldest first (frame 0 the oldest, -1 the newest, as in Python indexing).
    Each frame is n_beams lidar ranges [m], beam 0 at -fov/2 (the robot's right) to beam n_beams - 1 at +fov/2
    (its left), then n_targets (distance [m], bearing [rad]) pairs: the P2P goal, or the next n_partial PF
    waypoints in path order. Bearings are in [-pi, pi), counter-clockwise from the heading: > 0 means the
    target is to the left, where a positive omega turns the robot.
    """

    history: int  # frames stacked (EnvConfig.history)
    n_beams: int  # lidar ranges per frame
    n_targets: int  # (distance, bearing) pairs per frame: 1 (P2P) or n_partial (PF)

    @property
    def frame_dim(self) -> int:
        """Length of one frame: n_beams + 2 * n_targets."""
        return self.n_beams + 2 * self.n_targets

    @property
    def obs_dim(self) -> int:
        """Length of the flat observation."""
        return self.history * self.frame_dim

    def _start(self, frame: int) -> int:
        """Offset of frame (0 oldest .. history - 1, or -1 newest); IndexError naming the frame count."""
        if not -self.history <= frame < self.history:
            raise IndexError(f"observation frame {frame} out of range: there are {self.history} frames "
                             f"(0 the oldest to {self.history - 1}, or -1 the newest)")
        return (frame % self.history) * self.frame_dim

    def frame(self, frame: int = -1) -> slice:
        """The whole frame: (frame_dim,) lidar ranges then target values."""
        start = self._start(frame)
        return slice(start, start + self.frame_dim)

    def lidar(self, frame: int = -1) -> slice:
        """The frame's (n_beams,) lidar ranges [m], right to left, clipped to [0, max_range]."""
        start = self._start(frame)
        return slice(start, start + self.n_beams)

    def targets(self, frame: int = -1) -> slice:
        """The frame's (2 * n_targets,) target values: distance [m], bearing [rad], distance, bearing, ..."""
        start = self._start(frame) + self.n_beams
        return slice(start, start + 2 * self.n_targets)

    def distances(self, frame: int = -1) -> slice:
        """The frame's (n_targets,) target distances [m], in target order."""
        t = self.targets(frame)
        return slice(t.start, t.stop, 2)

    def bearings(self, frame: int = -1) -> slice:
        """The frame's (n_targets,) target bearings [rad] in [-pi, pi), > 0 to the left."""
        t = self.targets(frame)
        return slice(t.start + 1, t.stop, 2)

    def unstack(self, obs) -> dict:
        """Observations (..., obs_dim) as {"lidar": (..., history, n_beams), "distance", "bearing":
        (..., history, n_targets)}; NumPy or JAX arrays, frame axis oldest first."""
        if obs.shape[-1] != self.obs_dim:
            raise ValueError(f"observation length {obs.shape[-1]} does not match the layout's obs_dim {self.obs_dim}")
        frames = obs.reshape(*obs.shape[:-1], self.history, self.frame_dim)
        return {"lidar": frames[..., : self.n_beams], "distance": frames[..., self.n_beams :: 2],
                "bearing": frames[..., self.n_beams + 1 :: 2]}


def observation_layout(cfg: EnvConfig) -> ObservationLayout:
    """The layout of cfg's flat observation: history frames of n_beams ranges and goal_dim // 2 targets."""
    return ObservationLayout(history=cfg.history, n_beams=cfg.n_beams, n_targets=cfg.goal_dim // 2)


class EnvParams(NamedTuple):
    """Traced parameters: reward weights, shaping, noise and limits. Scalars are () float32 arrays."""

    reward: jax.Array  # (n_terms,) weights in the order of reward_terms(task)
    goal_radius: jax.Array  # d_P2P: a training episode ends within it, r_goal fires [m]
    eval_goal_radius: jax.Array  # P2P success for the true objective [m]
    goal_min_dist: jax.Array  # P2P start-goal distance range [m]
    goal_max_dist: jax.Array  # [m]
    wp_spacing: jax.Array  # d_ws: PF waypoint spacing [m]
    wp_radius: jax.Array  # d_wr: PF waypoint reach radius [m]
    clearance_dist: jax.Array  # d_clearance: PF r_clearance threshold [m]
    eval_wp_spacing: jax.Array  # PF true-objective waypoint spacing [m]
    eval_wp_radius: jax.Array  # PF true-objective reach radius [m]
    sigma_lidar: jax.Array  # lidar range noise [m]
    sigma_v: jax.Array  # process noise on executed v [m/s]
    sigma_omega: jax.Array  # process noise on executed omega [rad/s]
    sigma_localize: jax.Array  # noise on the pose estimate used for goal observations [m]
    max_steps: jax.Array  # () int32 time limit [steps]
    collision_ends_episode: jax.Array  # () bool: a collision terminates, else the move is not executed
    # pedestrians (social force model, sim/pedestrians.py; values and where they differ from Helbing & Molnar
    # 1995 in docs/pedestrians.md)
    ped_count: jax.Array  # () int32 pedestrians walking (at most EnvConfig.n_pedestrians)
    ped_radius: jax.Array  # disc radius [m]
    ped_speed_mean: jax.Array  # mean desired speed [m/s]
    ped_speed_std: jax.Array  # spread of desired speeds [m/s]
    ped_vmax_factor: jax.Array  # speed cap as a multiple of the desired speed
    ped_tau: jax.Array  # relaxation time [s]
    ped_v0: jax.Array  # pedestrian-pedestrian potential strength [m^2/s^2]
    ped_sigma: jax.Array  # pedestrian-pedestrian potential range [m]
    ped_step_time: jax.Array  # the potential's ellipse stretches along a pedestrian's next step_time [s]
    ped_view_angle: jax.Array  # half the view angle, phi [rad]
    ped_out_of_view: jax.Array  # weight c of what is behind a pedestrian
    ped_wall_u0: jax.Array  # wall potential strength [m^2/s^2]
    ped_wall_range: jax.Array  # wall potential range [m]
    ped_robot_v0: jax.Array  # robot potential strength [m^2/s^2]
    ped_robot_sigma: jax.Array  # robot potential range [m]
    ped_waypoint_radius: jax.Array  # a pedestrian passes a route waypoint within it [m]
    ped_lookahead: jax.Array  # pedestrians head this far ahead along their route [m]
    ped_fluctuation: jax.Array  # std of the random fluctuation force [m/s^2]
    ped_wall_stop: jax.Array  # no pedestrian step brings its centre closer than this to a wall [m]
    ped_spawn_clear: jax.Array  # pedestrians start at least this far from the robot's start and goal [m]


PAPER = {
    "p2p": dict(reward=(-0.446, 0.333, -0.120, 0.153, 0.671, 16.081, 0.0), goal_radius=1.0, history=3),
    "pf": dict(reward=(-0.0351, -0.90976, -34.158, -4.769, 0.0, 0.0), clearance_dist=0.5344, wp_radius=0.371,
               wp_spacing=1.821, n_partial=2, history=4),
}
# Hand-tuned defaults (see docs/rewards.md): a dense progress term [per m], a time penalty, a small turning
# penalty (the term is -|omega|, so a positive weight penalizes), a large collision penalty with episodes ending
# at a collision, a goal bonus, and the evaluation goal radius.
HAND_TUNED = {
    "p2p": dict(reward=(-0.01, 0.0, -5.0, 0.01, 0.0, 10.0, 4.0), goal_radius=0.25, history=3),
    "pf": dict(reward=(-0.01, 0.0, -10.0, -0.05, 2.0, 10.0), clearance_dist=0.3, wp_radius=0.5, wp_spacing=1.0,
               n_partial=2, history=4),
}
PED_DEFAULTS = dict(ped_count=40, ped_radius=0.3, ped_speed_mean=1.0, ped_speed_std=0.2, ped_vmax_factor=1.3,
                    ped_tau=0.5, ped_v0=8.0, ped_sigma=0.3, ped_step_time=1.0, ped_view_angle=math.radians(100.0),
                    ped_out_of_view=0.5, ped_wall_u0=10.0, ped_wall_range=0.1, ped_robot_v0=8.0, ped_robot_sigma=0.3,
                    ped_waypoint_radius=0.5, ped_lookahead=1.0, ped_fluctuation=2.0, ped_wall_stop=0.1, ped_spawn_clear=1.0)
PRESETS = {"default": HAND_TUNED, "paper": PAPER}
STATIC_SHAPING = ("history", "n_partial")


def make_params(task: str = "p2p", preset: str = "default", **overrides) -> EnvParams:
    """EnvParams of a preset ('default' hand-tuned, or 'paper' Table I), with field overrides."""
    _check_task(task)
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {tuple(PRESETS)}, got {preset!r}")
    values = dict(goal_radius=0.25, eval_goal_radius=0.25, goal_min_dist=5.0, goal_max_dist=10.0,
                  wp_spacing=1.0, wp_radius=0.5, clearance_dist=0.3, eval_wp_spacing=1.0, eval_wp_radius=0.5,
                  sigma_lidar=0.3, sigma_v=0.1, sigma_omega=0.1, sigma_localize=0.1, max_steps=500,
                  collision_ends_episode=True, **PED_DEFAULTS)
    values.update({k: v for k, v in PRESETS[preset][task].items() if k not in STATIC_SHAPING})
    unknown = set(overrides) - set(EnvParams._fields)
    if unknown:
        raise ValueError(f"unknown EnvParams field(s): {sorted(unknown)}")
    values.update(overrides)
    params = EnvParams(**{k: _as_array(k, values[k]) for k in EnvParams._fields})
    check_params(task, params)
    return params


def make_config(task: str = "p2p", preset: str = "default", **overrides) -> EnvConfig:
    """EnvConfig of a preset: its static shaping values (history, n_partial) with field overrides."""
    _check_task(task)
    static = {k: v for k, v in PRESETS[preset][task].items() if k in STATIC_SHAPING}
    return EnvConfig(task=task, **{**static, **overrides})


def _as_array(name: str, value) -> jax.Array:
    """A field value as a JAX array of the field's dtype."""
    if name in ("max_steps", "ped_count"):
        return jnp.asarray(value, jnp.int32)
    if name == "collision_ends_episode":
        return jnp.asarray(value, jnp.bool_)
    return jnp.asarray(value, jnp.float32)


def check_params(task: str, params: EnvParams) -> None:
    """Raise ValueError naming the first field out of range (concrete, unbatched or batched params)."""
    n_terms = len(reward_terms(task))
    if np.shape(params.reward)[-1:] != (n_terms,):
        raise ValueError(f"EnvParams.reward must end in ({n_terms},) for task {task!r} {reward_terms(task)}, "
                         f"got shape {np.shape(params.reward)}")
    positive = ("goal_radius", "eval_goal_radius", "goal_min_dist", "wp_spacing", "wp_radius", "eval_wp_spacing",
                "eval_wp_radius", "max_steps", "ped_radius", "ped_speed_mean", "ped_vmax_factor", "ped_tau",
                "ped_sigma", "ped_wall_range", "ped_robot_sigma", "ped_waypoint_radius", "ped_lookahead", "ped_view_angle")
    for name in positive:
        if not np.all(np.asarray(getattr(params, name)) > 0):
            raise ValueError(f"EnvParams.{name} must be > 0, got {np.asarray(getattr(params, name))}")
    for name in ("clearance_dist", "sigma_lidar", "sigma_v", "sigma_omega", "sigma_localize", "ped_count",
                 "ped_speed_std", "ped_v0", "ped_step_time", "ped_out_of_view", "ped_wall_u0", "ped_robot_v0",
                 "ped_wall_stop", "ped_spawn_clear", "ped_fluctuation"):
        if not np.all(np.asarray(getattr(params, name)) >= 0):
            raise ValueError(f"EnvParams.{name} must be >= 0, got {np.asarray(getattr(params, name))}")
    if not np.all(np.asarray(params.ped_view_angle) <= np.pi):
        raise ValueError(f"EnvParams.ped_view_angle must be <= pi, got {np.asarray(params.ped_view_angle)}")
    if not np.all(np.asarray(params.goal_max_dist) >= np.asarray(params.goal_min_dist)):
        raise ValueError("EnvParams.goal_max_dist must be >= goal_min_dist")
    if not np.all(np.isfinite(np.asarray(params.reward))):
        raise ValueError("EnvParams.reward must be finite")


def eval_params(params: EnvParams, max_steps: int | None = None) -> EnvParams:
    """Evaluation params: episodes end at the first collision and can end only within the evaluation radius."""
    return params._replace(
        goal_radius=params.eval_goal_radius,
        wp_radius=jnp.minimum(params.wp_radius, params.eval_wp_radius),
        collision_ends_episode=jnp.ones_like(params.collision_ends_episode),
        max_steps=params.max_steps if max_steps is None else jnp.full_like(params.max_steps, max_steps),
    )
