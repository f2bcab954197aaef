"""Per-episode evaluation metrics from trajectories (one row per episode in the results table)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from autorl_nav.eval.episodes import reversal_count
from autorl_nav.eval.rollout import Trajectory

OUTCOMES = ("success", "wall_collision", "ped_collision", "timeout")


def outcomes(traj: Trajectory) -> np.ndarray:
    """(n,) str outcome of each episode: success, wall_collision, ped_collision (a wall wins a tie) or timeout."""
    success, wall, ped = (np.asarray(a, bool) for a in (traj.success, traj.wall_collision, traj.ped_collision))
    return np.where(success, "success", np.where(wall, "wall_collision", np.where(ped, "ped_collision", "timeout")))


def reversals(v: np.ndarray, alive: np.ndarray) -> np.ndarray:
    """(n,) number of switches between forward and reverse commands (episodes.reversal_count); v, alive (n, T)."""
    return np.asarray(reversal_count(jnp.asarray(v), jnp.asarray(alive)), np.int64)


def episode_metrics(traj: Trajectory, reference_m: np.ndarray, dt: float) -> dict[str, np.ndarray]:
    """Column -> (n,) array: outcome, objective, path_length_m, time_s, spl, min_wall_clearance_m,
    min_ped_clearance_m (NaN without pedestrians), mean_abs_omega, reversals. reference_m (n,) is the
    shortest path SPL divides by (the roadmap path)."""
    alive = np.asarray(traj.alive, bool)
    poses = np.asarray(traj.poses, np.float64)
    step_m = np.hypot(*np.moveaxis(np.diff(poses[:, :, :2], axis=1), -1, 0)) * alive
    length_m = step_m.sum(1)
    success = np.asarray(traj.success, bool)
    actions = np.asarray(traj.actions, np.float64)
    steps = np.maximum(alive.sum(1), 1)
    ped_gap = np.asarray(traj.ped_clearance, np.float64).min(1)
    return {
        "outcome": outcomes(traj),
        "objective": np.asarray(traj.objective, np.float64),
        "path_length_m": length_m,
        "time_s": alive.sum(1) * dt,
        "spl": success * reference_m / np.maximum(reference_m, length_m),
        "min_wall_clearance_m": np.asarray(traj.wall_clearance, np.float64).min(1),
        "min_ped_clearance_m": np.where(np.isfinite(ped_gap), ped_gap, np.nan),
        "mean_abs_omega": (np.abs(actions[:, :, 1]) * alive).sum(1) / steps,
        "reversals": reversals(actions[:, :, 0], alive),
    }
