"""Fixed evaluation episodes of a cell: reachable start-goal pairs in a distance bucket, with a PRM path.

The pairs depend only on (building, task, bucket, count, seed), so every method, pedestrian count and noise
level of a building faces the same starts and goals. Every pair has a roadmap path (eval/guidance.roadmap_of):
it proves the goal reachable, it is PF's guidance path, and its length is SPL's shortest path.
"""

from __future__ import annotations

import functools
import math
import zlib
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from autorl_nav.env.state import Scenario
from autorl_nav.eval.cells import Bucket, building_label
from autorl_nav.eval.episodes import EPISODE_SEED
from autorl_nav.eval.guidance import roadmap_of
from autorl_nav.sim.grid import MapGeometry, WorldConfig, map_geometry
from autorl_nav.sim.maps import load_map
from autorl_nav.sim.planner import PlanningError
from autorl_nav.sim.prm import Roadmap, roadmap_path

DRAWS_PER_EPISODE = 50  # start-goal draws allowed per requested episode before a bucket counts as unavailable
EXTRA_TIME_FACTOR = 2.0  # evaluation time limit: the training limit plus this many times the path at v_max


class ScenarioError(ValueError):
    """A building cannot supply the requested episodes."""


class EpisodeSet(NamedTuple):
    """n fixed episodes of one building, task and bucket."""

    scenarios: Scenario  # (n, ...): start pose, goal, guidance path (P2P: start -> goal)
    reference_m: np.ndarray  # (n,) float64 roadmap path length start -> goal [m]
    paths: list  # n arrays (V_i, 2) float64 of the roadmap path [m], world frame


def limit_steps(reference_m: np.ndarray, train_steps: int, v_max: float, dt: float) -> np.ndarray:
    """(n,) int32 evaluation time limits [steps]: longer than training's, scaled to the path length."""
    return (train_steps + np.ceil(EXTRA_TIME_FACTOR * reference_m / (v_max * dt))).astype(np.int32)


@functools.lru_cache(maxsize=8)
def building_roadmap(building: str) -> tuple[MapGeometry, Roadmap]:
    """(geometry, default roadmap) of a building, as the env's world sees it (default robot radius)."""
    geo = map_geometry(load_map(building), WorldConfig().robot_radius)
    return geo, roadmap_of(geo)


def _rng(building: str, task: str, bucket: Bucket, seed: int) -> np.random.Generator:
    """The generator of one (building, task, bucket): independent of policy, crowd and noise, and of the directory a
    map file lies in (its label, the file's stem, names it)."""
    label = building_label(building)
    words = [seed, zlib.crc32(label.encode()), zlib.crc32(task.encode()), zlib.crc32(str(bucket).encode())]
    return np.random.default_rng(words)


def _goal_candidates(xy: np.ndarray, start: np.ndarray, bucket: Bucket) -> np.ndarray:
    """Indices of cells (C, 2) whose Euclidean distance from start may hold a pair of the bucket."""
    d = np.hypot(xy[:, 0] - start[0], xy[:, 1] - start[1])
    if bucket.kind == "euclid":
        return np.flatnonzero((d >= bucket.lo) & (d < bucket.hi))
    return np.flatnonzero((d >= 0.5 * bucket.lo) & (d < bucket.hi) & (d > 0.0))  # path length >= Euclidean


def episode_set(building: str, task: str, bucket: Bucket, n: int, max_vertices: int,
                seed: int = EPISODE_SEED) -> EpisodeSet:
    """n episodes whose start-goal pair lies in the bucket and has a roadmap path of at most max_vertices.

    Raises ScenarioError naming the building and bucket when DRAWS_PER_EPISODE * n draws find fewer than n."""
    geo, rm = building_roadmap(building)
    origin = np.asarray(geo.origin, np.float64)
    xy = (rm.cells[:, ::-1] + 0.5) * geo.resolution  # (C, 2) region cell centres, grid metres
    rng = _rng(building, task, bucket, seed)
    starts, goals, paths, lengths = [], [], [], []
    draws = 0
    while len(starts) < n and draws < DRAWS_PER_EPISODE * n:
        draws += 1
        start = xy[rng.integers(len(xy))] + rng.uniform(-0.5, 0.5, 2) * geo.resolution
        cand = _goal_candidates(xy, start, bucket)
        if len(cand) == 0:
            continue
        goal = xy[rng.choice(cand)] + rng.uniform(-0.5, 0.5, 2) * geo.resolution
        try:
            verts = roadmap_path(rm, start, goal, max_vertices=max_vertices)
        except PlanningError:
            continue
        length = float(np.sum(np.hypot(*np.diff(verts, axis=0).T)))
        if bucket.kind == "path" and not bucket.lo <= length < bucket.hi:
            continue
        starts.append(start), goals.append(goal), paths.append(verts + origin), lengths.append(length)
    if len(starts) < n:
        what = "Euclidean start-goal distance" if bucket.kind == "euclid" else "roadmap path length"
        hi = "inf" if math.isinf(bucket.hi) else f"{bucket.hi:g}"
        raise ScenarioError(f"{building}: only {len(starts)} of {n} {task.upper()} start-goal pairs with a "
                            f"{what} in [{bucket.lo:g}, {hi}) m after {draws} draws; the building's free space "
                            f"is too small for this bucket (use fewer episodes or another building)")
    headings = rng.uniform(-np.pi, np.pi, n)
    padded = np.stack([np.concatenate([p, np.repeat(p[-1:], max_vertices - len(p), 0)]) for p in paths])
    counts = np.array([len(p) for p in paths], np.int32)
    if task == "p2p":  # P2P's path is start -> goal, as the env's own P2P scenarios
        padded = np.repeat(np.array(goals)[:, None] + origin, max_vertices, 1)
        padded[:, 0] = np.array(starts) + origin
        counts = np.full(n, 2, np.int32)
    poses = np.concatenate([np.array(starts) + origin, headings[:, None]], 1)
    scns = Scenario(pose=jnp.asarray(poses, jnp.float32), goal=jnp.asarray(np.array(goals) + origin, jnp.float32),
                    path=jnp.asarray(padded, jnp.float32), path_len=jnp.asarray(counts))
    return EpisodeSet(scenarios=scns, reference_m=np.array(lengths), paths=paths)
