"""The World pytree: what the JAX simulator needs from a map, precomputed in NumPy before jit.

Every position the simulator, tasks, planners and policies see is map-local: the map's origin (the YAML's lower-left
corner of cell (0, 0)) is (0, 0), so float32 keeps its millimetres on a map far from its frame's origin (UTM, say).
The map's real origin is kept, float64, in MapGeometry.map_origin; add its (x, y) to report positions in map
coordinates (the origin's yaw, which map_server's users mostly ignore, is not applied).
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from scipy import ndimage

from autorl_nav.sim.maps import MapError, OccupancyMap
from autorl_nav.sim.planner import PlanningError
from autorl_nav.sim.sectors import sector_distance_fields


@dataclass(frozen=True)
class WorldConfig:
    """Static settings of the precomputation (they set array shapes or change the map's meaning)."""

    robot_radius: float = 0.15  # [m] the free region keeps the robot's disc off obstacles
    sectors: int = 32  # ray direction sectors of the lidar's skip fields
    sector_reach_cells: int = 40  # how far the skip fields look for obstacles [cells]
    n_paths: int = 64  # guidance paths kept for path following and pedestrians
    path_min_m: float = 5.0  # [m] Euclidean start-goal distance of pooled paths
    path_max_m: float = 20.0  # [m]
    max_path_vertices: int = 48  # padded vertex count of a pooled path
    seed: int = 0  # seed of the path pool
    path_planner: str = "grid"  # the path pool's planner: "grid" (Dijkstra on cells) or "prm" (sim/prm.py)
    ped_nodes: int = 16  # pedestrian route nodes (routes between every pair)
    ped_route_vertices: int = 48  # padded vertex count of a pedestrian route

    def __post_init__(self) -> None:
        """Reject values out of range, naming the field."""
        checks = {
            "robot_radius": self.robot_radius > 0,
            "sectors": self.sectors >= 4,
            "sector_reach_cells": 2 <= self.sector_reach_cells <= 200,
            "n_paths": self.n_paths >= 1,
            "path_min_m": 0 < self.path_min_m <= self.path_max_m,
            "max_path_vertices": self.max_path_vertices >= 2,
            "ped_nodes": self.ped_nodes >= 2,
            "ped_route_vertices": self.ped_route_vertices >= 2,
            "path_planner": self.path_planner in ("grid", "prm"),
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"WorldConfig.{name} out of range: {getattr(self, name)!r}")


class World(NamedTuple):
    """A building as arrays, map-local frame: the padded grid's cell (0, 0) at `origin`, x along columns, y along rows."""

    sector_dist: jax.Array  # (K, H, W) uint8: safe ray travel from each cell per direction sector [cells]; 255 = obstacle
    nearest: jax.Array  # (H, W, 2) int16: (iy, ix) of the obstacle cell nearest to each cell centre
    free_cells: jax.Array  # (N,) int32: flat indices iy * W + ix of the cells where robots may start, by building
    free_start: jax.Array  # (B,) int32: where each building's cells begin in free_cells (B = 1 but in a pool)
    n_free: jax.Array  # (B,) int32: how many cells each building has there
    region: jax.Array  # (H, W) bool: the same cells as a mask
    building: jax.Array  # (H, W) uint8: the building each cell belongs to (sim/pool.py; all 0 in one building)
    building_weights: jax.Array  # (B,) float32: how often episodes draw each building, relative (a curriculum's)
    paths: jax.Array  # (P, V, 2) float32: guidance path vertices [m], padded with the last vertex, by building
    path_lengths: jax.Array  # (P,) int32: vertex count of each path
    path_start: jax.Array  # (B,) int32: where each building's paths begin in paths
    n_paths: jax.Array  # (B,) int32: how many paths each building has there
    ped_nodes: jax.Array  # (B * Q, 2) float32: pedestrian route nodes [m], Q per building (node g in building g // Q)
    ped_routes: jax.Array  # (B * Q, Q, R, 2) float32: route vertices from node g to node h [m] at [g, h % Q] (h in
    #   g's building), padded with the last vertex
    ped_route_len: jax.Array  # (B * Q, Q) int32: vertex count of each route, 0 where there is none
    resolution: jax.Array  # () float32 [m / cell]
    origin: jax.Array  # (2,) float32: map-local position of the lower-left corner of padded cell (0, 0): (-res, -res) [m]


@dataclass(frozen=True, eq=False)
class MapGeometry:
    """NumPy side of a built world, for planners, rendering and references."""

    occupied: np.ndarray  # (H, W) bool, border ring closed
    clearance_m: np.ndarray  # (H, W) float32: distance from each cell centre to the nearest obstacle square [m]
    region: np.ndarray  # (H, W) bool: largest connected set of cells where the robot's disc fits
    resolution: float  # [m / cell]
    origin: tuple[float, float]  # map-local lower-left corner of padded cell (0, 0): (-res, -res) [m]
    name: str
    map_origin: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the map's own origin (x, y, yaw), float64 [m, m, rad]


def map_geometry(occ_map: OccupancyMap, robot_radius: float) -> MapGeometry:
    """Close the border, measure clearance and keep the largest region where the robot fits."""
    occupied = np.pad(occ_map.occupied, 1, constant_values=True)
    res = occ_map.resolution
    origin = (-res, -res)  # map-local: the map's origin, the corner of its cell (0, 0), is (0, 0)
    if occupied.all():
        raise MapError(f"{occ_map.name}: the map has no free cell")
    _, (iy, ix) = ndimage.distance_transform_edt(~occupied, return_indices=True)
    clearance = _square_distance(iy, ix, occupied.shape) * res
    fits = clearance >= robot_radius + res * np.sqrt(0.5)  # any point of the cell keeps the disc clear
    labels, n = ndimage.label(fits)
    if n == 0:
        raise MapError(f"{occ_map.name}: no free space fits a robot of radius {robot_radius} m")
    sizes = np.bincount(labels.ravel())[1:]
    region = labels == (1 + int(np.argmax(sizes)))
    return MapGeometry(occupied, clearance.astype(np.float32), region, res, origin, occ_map.name, occ_map.origin)


def _check_room(geo: MapGeometry, cfg: WorldConfig) -> None:
    """MapError naming the map when its region plainly holds no cell pair path_min_m..path_max_m apart (cheap)."""
    iy, ix = np.nonzero(geo.region)
    span = (float(np.ptp(ix)) * geo.resolution, float(np.ptp(iy)) * geo.resolution)  # of the cell centres [m]
    if geo.resolution > cfg.path_max_m:
        why = f"its cells of {geo.resolution:g} m are farther apart than {cfg.path_max_m:g} m"
    elif math.hypot(*span) < cfg.path_min_m:
        why = f"its {np.count_nonzero(geo.region)} cells' centres span only {span[0]:.2f} x {span[1]:.2f} m"
    else:
        return
    raise MapError(f"{geo.name}: the map is too small for the tasks: no start-goal pair {_band(cfg)} apart in the free "
                   f"region where the robot fits ({why}); use a larger map or finer resolution, or lower "
                   f"WorldConfig.path_min_m")


def _band(cfg: WorldConfig) -> str:
    """The pooled paths' start-goal distance range, as 'MIN-MAX m'."""
    return f"{cfg.path_min_m:g}-{cfg.path_max_m:g} m"


def _square_distance(iy: np.ndarray, ix: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Distance from each cell centre to the square of its nearest obstacle cell [cells]."""
    gy, gx = np.mgrid[0 : shape[0], 0 : shape[1]]
    dy = np.maximum(np.abs(gy - iy) - 0.5, 0.0)
    dx = np.maximum(np.abs(gx - ix) - 0.5, 0.0)
    return np.hypot(dx, dy)


def build_world(occ_map: OccupancyMap, cfg: WorldConfig = WorldConfig(), paths: tuple[np.ndarray, np.ndarray] | None = None) -> World:
    """Precompute skip fields, nearest obstacles, the start region and a path pool (cached on disk)."""
    geo = map_geometry(occ_map, cfg.robot_radius)
    _check_room(geo, cfg)
    _, (niy, nix) = ndimage.distance_transform_edt(~geo.occupied, return_indices=True)
    iso = np.maximum(ndimage.distance_transform_edt(~geo.occupied) - np.sqrt(2.0), 0.0)
    sectors = _cached(
        ("sectors", geo.occupied.tobytes(), geo.occupied.shape, cfg.sectors, cfg.sector_reach_cells),
        lambda: sector_distance_fields(geo.occupied, iso, cfg.sectors, cfg.sector_reach_cells),
    )
    try:
        if paths is None:
            paths = guidance_paths(geo, cfg, cfg.path_planner)
    except PlanningError as err:
        raise MapError(f"{geo.name}: no pool of {cfg.n_paths} guidance paths between start-goal pairs {_band(cfg)} "
                       f"apart in the free region where the robot fits: {err}") from err
    verts, counts = paths
    try:
        nodes, routes, route_len = pedestrian_routes(geo, cfg)
    except PlanningError as err:
        raise MapError(f"{geo.name}: no routes between {cfg.ped_nodes} pedestrian nodes in the free region where "
                       f"the robot fits: {err}") from err
    free = np.flatnonzero(geo.region.ravel()).astype(np.int32)
    return World(
        sector_dist=jnp.asarray(sectors),
        nearest=jnp.asarray(np.stack([niy, nix], -1).astype(np.int16)),
        free_cells=jnp.asarray(free),
        free_start=jnp.zeros(1, jnp.int32),
        n_free=jnp.array([len(free)], jnp.int32),
        region=jnp.asarray(geo.region),
        building=jnp.zeros(geo.region.shape, jnp.uint8),
        building_weights=jnp.ones(1, jnp.float32),
        paths=jnp.asarray(verts, jnp.float32),
        path_lengths=jnp.asarray(counts, jnp.int32),
        path_start=jnp.zeros(1, jnp.int32),
        n_paths=jnp.array([len(counts)], jnp.int32),
        ped_nodes=jnp.asarray(nodes),
        ped_routes=jnp.asarray(routes),
        ped_route_len=jnp.asarray(route_len),
        resolution=jnp.asarray(geo.resolution, jnp.float32),
        origin=jnp.asarray(geo.origin, jnp.float32),
    )


def n_buildings(world: World) -> int:
    """B, the buildings of the world's pool (static: from an array's shape); 1 for one building."""
    return world.n_free.shape[0]


def building_at(world: World, xy: jax.Array) -> jax.Array:
    """(...) int32 the building of the world's pool whose grid holds each point xy (..., 2) [m]; 0 in one building."""
    if n_buildings(world) == 1:
        return jnp.zeros(xy.shape[:-1], jnp.int32)
    h, w = world.building.shape
    g = jnp.floor((xy - world.origin) / world.resolution).astype(jnp.int32)
    return world.building[jnp.clip(g[..., 1], 0, h - 1), jnp.clip(g[..., 0], 0, w - 1)].astype(jnp.int32)


def guidance_paths(geo: MapGeometry, cfg: WorldConfig, planner: str = "grid") -> tuple[np.ndarray, np.ndarray]:
    """(P, V, 2) map-local guidance paths [m] and (P,) vertex counts from the grid planner or, planner "prm",
    the probabilistic roadmap (cached), for build_world(paths=...)."""
    from autorl_nav.sim.planner import path_pool
    from autorl_nav.sim.prm import PRM_VERSION, roadmap_path_pool

    plan, tag = (roadmap_path_pool, ("prm_paths", PRM_VERSION)) if planner == "prm" else (path_pool, ("paths",))
    key = tag + (geo.region.tobytes(), geo.region.shape, geo.resolution, cfg.n_paths, cfg.path_min_m,
                 cfg.path_max_m, cfg.max_path_vertices, cfg.seed)
    verts, counts = _cached(key, lambda: plan(geo.region, geo.clearance_m, geo.resolution, cfg.n_paths,
                                              cfg.path_min_m, cfg.path_max_m, cfg.max_path_vertices, cfg.seed))
    return verts + np.asarray(geo.origin, np.float32), counts


def pedestrian_routes(geo: MapGeometry, cfg: WorldConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Q, 2) nodes, (Q, Q, R, 2) routes [m] and (Q, Q) vertex counts for pedestrians (cached)."""
    from autorl_nav.sim.routes import route_map

    key = ("routes", geo.region.tobytes(), geo.region.shape, geo.resolution, cfg.ped_nodes, cfg.ped_route_vertices,
           cfg.seed)
    nodes, routes, counts = _cached(key, lambda: route_map(geo.region, geo.clearance_m, geo.resolution, cfg.ped_nodes,
                                                           cfg.ped_route_vertices, cfg.seed))
    origin = np.asarray(geo.origin, np.float32)
    return nodes + origin, routes + origin, counts


CACHE_VERSION = 1  # bump when sectors.py, cell_graph.py or planner.py change what they compute


def cache_dir() -> Path:
    """Where precomputed map data is kept: $AUTORL_NAV_CACHE, else ~/.cache/autorl_nav."""
    return Path(os.environ.get("AUTORL_NAV_CACHE", Path.home() / ".cache" / "autorl_nav"))


def _cached(key: tuple, compute):
    """Return compute()'s array(s) from the disk cache, computing and storing them (atomically) on a miss."""
    digest = hashlib.sha256(repr([CACHE_VERSION] + [k if not isinstance(k, bytes) else hashlib.sha256(k).hexdigest() for k in key]).encode()).hexdigest()[:24]
    path = cache_dir() / f"{key[0]}-{digest}.npz"
    try:
        with np.load(path) as data:
            arrays = [data[f"a{i}"] for i in range(len(data.files))]
        return arrays[0] if len(arrays) == 1 else tuple(arrays)
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        pass  # missing or damaged: recompute
    value = compute()
    arrays = value if isinstance(value, tuple) else (value,)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp.npz")
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(f, **{f"a{i}": a for i, a in enumerate(arrays)})
        os.replace(tmp, path)
    except OSError:  # a read-only home still works, just without the cache
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
    return value
