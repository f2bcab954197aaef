"""Environment state pytrees, one robot and one episode; every field says its shape and unit."""

from __future__ import annotations

from typing import NamedTuple

import jax

from autorl_nav.sim.pedestrians import Crowd


class P2PState(NamedTuple):
    """Point-to-point target."""

    goal: jax.Array  # (2,) goal position [m]
    remaining: jax.Array  # () distance to the goal at the last step [m]
    reached_eval: jax.Array  # () bool: within the evaluation radius at some step, before any collision


class PFState(NamedTuple):
    """Path-following targets: training waypoints (d_ws, d_wr) and evaluation waypoints (fixed)."""

    waypoints: jax.Array  # (M, 2) densified guidance path [m]
    n_waypoints: jax.Array  # () int32 valid waypoints
    next_wp: jax.Array  # () int32 index of the first unreached waypoint
    arc: jax.Array  # (M,) path length from each waypoint to the end [m]
    eval_waypoints: jax.Array  # (M, 2) path densified at the evaluation spacing [m]
    n_eval: jax.Array  # () int32
    next_eval: jax.Array  # () int32
    remaining: jax.Array  # () path length still to go at the last step [m]


class Scenario(NamedTuple):
    """One episode's start and target: a goal (P2P) or a guidance path (PF)."""

    pose: jax.Array  # (3,) start pose [m, m, rad]
    goal: jax.Array  # (2,) P2P goal [m] (PF: the path's end)
    path: jax.Array  # (V, 2) PF guidance path vertices [m], padded with the last vertex
    path_len: jax.Array  # () int32 valid vertices


class EnvState(NamedTuple):
    """Robot, task and observation history."""

    pose: jax.Array  # (3,) true pose [m, m, rad]
    velocity: jax.Array  # (2,) executed (v [m/s], omega [rad/s]) of the last step
    task: P2PState | PFState
    crowd: Crowd  # pedestrians, (M, ...) with M = EnvConfig.n_pedestrians
    frames: jax.Array  # (history, frame_dim) observation frames, oldest first
    t: jax.Array  # () int32 steps taken in this episode
    collided: jax.Array  # () bool: a collision happened in this episode
    done: jax.Array  # () bool: the episode ended at the last step (autoreset resets at the next)
