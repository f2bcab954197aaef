"""PRM guidance for evaluation: path-following episodes whose guidance path is a roadmap path between given
start and goal points (the paper's PRM-guided setting), so guided and unguided methods run the same episodes."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from autorl_nav.env.state import Scenario
from autorl_nav.sim.grid import MapGeometry
from autorl_nav.sim.planner import PlanningError
from autorl_nav.sim.prm import Roadmap, build_roadmap, roadmap_path


class Guided(NamedTuple):
    """PF scenarios with PRM guidance, and which queries found a path."""

    scenarios: Scenario  # (n, ...) with path (n, V, 2) map-local vertices [m] (the simulator's frame)
    planned: np.ndarray  # (n,) bool: False where the roadmap had no path (the path is then start -> start)


def roadmap_of(geo: MapGeometry, seed: int = 0) -> Roadmap:
    """The default roadmap of a building's robot-inflated free region."""
    return build_roadmap(geo.region, geo.clearance_m, geo.resolution, seed=seed)


def guided_scenarios(geo: MapGeometry, rm: Roadmap, base: Scenario, max_vertices: int) -> Guided:
    """PF versions of scenarios base (n, ...): same start pose, guidance = roadmap path from start to base.goal."""
    origin = np.asarray(geo.origin, np.float64)  # padded grid corner: planner metres -> map-local
    poses, goals = np.asarray(base.pose, np.float64), np.asarray(base.goal, np.float64)
    paths = np.zeros((len(poses), max_vertices, 2), np.float32)
    counts = np.zeros(len(poses), np.int32)
    planned = np.zeros(len(poses), bool)
    for i, (pose, goal) in enumerate(zip(poses, goals)):
        try:
            verts = roadmap_path(rm, pose[:2] - origin, goal - origin, max_vertices=max_vertices) + origin
            planned[i] = True
        except PlanningError:
            verts = np.stack([pose[:2], pose[:2]])
        paths[i, : len(verts)], paths[i, len(verts) :] = verts, verts[-1]
        counts[i] = len(verts)
    scns = Scenario(pose=jnp.asarray(poses, jnp.float32), goal=jnp.asarray(paths[np.arange(len(poses)), counts - 1]),
                    path=jnp.asarray(paths), path_len=jnp.asarray(counts))
    return Guided(scns, planned)
