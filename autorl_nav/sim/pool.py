"""A pool of buildings as one World: their grids laid side by side in one atlas grid, one compiled program for all.

Each building keeps its own arrays, pasted at a cell offset: its skip fields and nearest-obstacle indices (shifted),
its start cells, its guidance paths and its pedestrian nodes and routes (moved by the offset in metres). Every
building's grid is closed by its border ring of obstacle cells, so a ray, a robot or a pedestrian never leaves the
building it started in, and a step in the atlas is the same step as in the building alone, moved by the offset.
Episodes draw their building (tasks/base.sample_building) and pedestrians walk the routes of theirs.
"""

from __future__ import annotations

import math
import os
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from autorl_nav.sim.grid import World

MAX_BUILDINGS = 255  # World.building is uint8


class PoolError(ValueError):
    """A pool of buildings that cannot be one World (mixed resolutions or shapes, or too large); names the cause."""


class Placement(NamedTuple):
    """Where a building lies in the atlas: its padded grid's cell (0, 0) at (row, col)."""

    row: int
    col: int


def bytes_per_cell(world: World) -> int:
    """Bytes of the atlas per grid cell: the skip fields (one per sector), nearest obstacle, region, building label."""
    return world.sector_dist.shape[0] + 4 + 1 + 1


def world_bytes(world: World) -> int:
    """Bytes that the world's arrays hold."""
    return sum(int(np.asarray(a).nbytes) for a in world)


def pack(shapes: list[tuple[int, int]]) -> tuple[list[Placement], tuple[int, int]]:
    """Shelf packing of (h, w) grids, tallest first, in rows about as wide as the atlas is tall: placements in the
    input order and the atlas's (H, W) [cells]."""
    order = sorted(range(len(shapes)), key=lambda i: -shapes[i][0])
    width = max(max(w for _, w in shapes), int(math.sqrt(sum(h * w for h, w in shapes)) * 1.2))
    placed: dict[int, Placement] = {}
    row = col = shelf = used = 0
    for i in order:
        h, w = shapes[i]
        if col + w > width:
            row, col, shelf = row + shelf, 0, 0
        placed[i] = Placement(row, col)
        col, shelf = col + w, max(shelf, h)
        used = max(used, col)
    return [placed[i] for i in range(len(shapes))], (row + shelf, used)


def atlas_shape(worlds: list[World]) -> tuple[int, int]:
    """(H, W) [cells] of the atlas that pool_world would build from these worlds."""
    return pack([tuple(w.region.shape) for w in worlds])[1]


def pool_bytes(worlds: list[World]) -> int:
    """Bytes of the atlas's grids that pool_world would build (the small per-building arrays aside)."""
    h, w = atlas_shape(worlds)
    return h * w * bytes_per_cell(worlds[0])


def pool_world(worlds: list[World], names: list[str] | None = None) -> World:
    """One World holding every building of the list (see the module's docstring); PoolError naming the building
    when the worlds differ in resolution or in the shapes of their per-building arrays, or do not fit one atlas."""
    names = names or [f"building {i}" for i in range(len(worlds))]
    if not worlds:
        raise PoolError("a pool needs at least one building")
    if len(worlds) == 1:
        return worlds[0]
    if len(worlds) > MAX_BUILDINGS:
        raise PoolError(f"a pool holds at most {MAX_BUILDINGS} buildings, got {len(worlds)}")
    first = worlds[0]
    for w, name in zip(worlds, names):
        if len(w.n_free) != 1:
            raise PoolError(f"{name}: is itself a pool; pool the buildings themselves")
        if float(w.resolution) != float(first.resolution):
            raise PoolError(f"{name}: resolution {float(w.resolution):g} m differs from {names[0]}'s "
                            f"{float(first.resolution):g} m; a pool's maps share one resolution")
        for field, axes in (("sector_dist", slice(0, 1)), ("paths", slice(1, None)), ("ped_routes", slice(1, None))):
            if getattr(w, field).shape[axes] != getattr(first, field).shape[axes]:
                raise PoolError(f"{name}: {field} of shape {getattr(w, field).shape} does not match {names[0]}'s "
                                f"{getattr(first, field).shape}; build every world with one WorldConfig")
    places, (h, wd) = pack([tuple(w.region.shape) for w in worlds])
    k = first.sector_dist.shape[0]
    if max(h, wd) >= 2**15 or k * h * wd >= 2**31:
        raise PoolError(f"the pool's atlas of {h} x {wd} cells is too large for one World (at most 32767 cells a side "
                        f"and 2**31 skip-field entries); use fewer or smaller buildings")
    sector = np.full((k, h, wd), 255, np.uint8)
    nearest = np.moveaxis(np.indices((h, wd), dtype=np.int16), 0, -1).copy()  # outside every building: obstacles,
    #   each its own nearest
    region = np.zeros((h, wd), bool)
    building = np.zeros((h, wd), np.uint8)
    res = float(first.resolution)
    free, paths, path_len, nodes, routes, route_len = [], [], [], [], [], []
    for b, (w, (r0, c0)) in enumerate(zip(worlds, places)):
        hh, ww = w.region.shape
        sector[:, r0:r0 + hh, c0:c0 + ww] = np.asarray(w.sector_dist)
        nearest[r0:r0 + hh, c0:c0 + ww] = np.asarray(w.nearest) + np.array([r0, c0], np.int16)
        region[r0:r0 + hh, c0:c0 + ww] = np.asarray(w.region)
        building[r0:r0 + hh, c0:c0 + ww] = b
        cells = np.asarray(w.free_cells)[: int(w.n_free[0])]
        free.append((cells // ww + r0) * wd + cells % ww + c0)
        shift = _shift(Placement(r0, c0), res)
        n = int(w.n_paths[0])
        paths.append(np.asarray(w.paths)[:n] + shift)
        path_len.append(np.asarray(w.path_lengths)[:n])
        nodes.append(np.asarray(w.ped_nodes) + shift)
        routes.append(np.asarray(w.ped_routes) + shift)
        route_len.append(np.asarray(w.ped_route_len))
    starts = lambda parts: np.cumsum([0] + [len(p) for p in parts[:-1]]).astype(np.int32)
    counts = lambda parts: np.array([len(p) for p in parts], np.int32)
    return World(
        sector_dist=jnp.asarray(sector), nearest=jnp.asarray(nearest),
        free_cells=jnp.asarray(np.concatenate(free).astype(np.int32)), free_start=jnp.asarray(starts(free)),
        n_free=jnp.asarray(counts(free)), region=jnp.asarray(region), building=jnp.asarray(building),
        building_weights=jnp.ones(len(worlds), jnp.float32),
        paths=jnp.asarray(np.concatenate(paths)), path_lengths=jnp.asarray(np.concatenate(path_len)),
        path_start=jnp.asarray(starts(paths)), n_paths=jnp.asarray(counts(paths)),
        ped_nodes=jnp.asarray(np.concatenate(nodes)), ped_routes=jnp.asarray(np.concatenate(routes)),
        ped_route_len=jnp.asarray(np.concatenate(route_len)), resolution=first.resolution, origin=first.origin)


def offset_m(worlds: list[World], b: int) -> np.ndarray:
    """(2,) where building b's map-local positions lie in pool_world(worlds) [m]: add it to a position in the
    building alone."""
    if len(worlds) == 1:
        return np.zeros(2, np.float32)
    return _shift(pack([tuple(w.region.shape) for w in worlds])[0][b], float(worlds[0].resolution))


def _shift(place: Placement, resolution: float) -> np.ndarray:
    """(2,) float32 the (x, y) offset [m] of a building placed at `place` in the atlas."""
    return np.array([place.col, place.row], np.float32) * np.float32(resolution)


def available_bytes() -> int | None:
    """Memory the system can still give [bytes] (Linux's MemAvailable), or None where it does not say."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None
