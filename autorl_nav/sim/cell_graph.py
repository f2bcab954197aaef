"""The free region as an 8-connected cell graph for Dijkstra (grid planner, PRM repair, pedestrian routes), NumPy/SciPy, before jit.

Cells are (iy, ix), indexing region[iy, ix], row 0 at the bottom. Diagonal moves need both side cells in the region.
Travel through a cell costs 1 + clearance_weight * p per metre, p = max(0, 0.5 - clearance) / 0.5, an edge the mean
over its two cells, so shortest paths keep 0.5 m off walls where there is room.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.sparse import csr_matrix

_WALL_M = 0.5  # clearance below which edges cost more [m]
_FORWARD = ((1, 0), (0, 1), (1, 1), (-1, 1))  # (dx, dy) neighbour offsets, one per undirected edge


class PlanningError(RuntimeError):
    """A path query failed; the message says which start/goal and why."""


class CellGraph(NamedTuple):
    """The region as a sparse graph: node k is region cell (cells[k, 0], cells[k, 1])."""

    csr: csr_matrix  # (N, N) float64 symmetric edge costs [m]
    node: np.ndarray  # (H, W) int64 node index of each cell, -1 outside the region
    cells: np.ndarray  # (N, 2) int64 (iy, ix) of each node
    cell_cost: np.ndarray  # (H, W) float64 cost per metre travelled in each cell [1], inf outside the region


def check_grids(region: np.ndarray, clearance_m: np.ndarray, resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """Validated (H, W) bool region and (H, W) float64 clearance [m]."""
    region = np.asarray(region, dtype=bool)
    clearance = np.asarray(clearance_m, dtype=np.float64)
    if region.ndim != 2 or region.shape != clearance.shape:
        raise ValueError(f"region and clearance_m must be the same (H, W) shape, got {region.shape} and {clearance.shape}")
    if not (math.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be a finite number > 0, got {resolution!r}")
    if not np.isfinite(clearance[region]).all():
        raise ValueError("clearance_m must be finite on every region cell")
    if not region.any():
        raise PlanningError("the region has no cell")
    return region, clearance


def build_cell_graph(region: np.ndarray, clearance: np.ndarray, res: float, clearance_weight: float) -> CellGraph:
    """8-connected graph over the (H, W) region cells with clearance-penalised edge costs [m] (clearance (H, W) [m], res [m / cell]), built vectorized."""
    if not (math.isfinite(clearance_weight) and clearance_weight >= 0):
        raise ValueError(f"clearance_weight must be a finite number >= 0, got {clearance_weight!r}")
    h, w = region.shape
    node = np.full((h, w), -1, dtype=np.int64)
    cells = np.argwhere(region)
    node[cells[:, 0], cells[:, 1]] = np.arange(len(cells))
    cell_cost = 1.0 + clearance_weight * np.clip(_WALL_M - clearance, 0.0, _WALL_M) / _WALL_M
    cell_cost[~region] = np.inf
    src, dst, cost = [], [], []  # one direction of each undirected edge
    for dx, dy in _FORWARD:
        ok = np.zeros((h, w), dtype=bool)  # ok[iy, ix]: edge from (iy, ix) to (iy + dy, ix + dx) exists
        ys, yd = slice(0, h - dy), slice(dy, h)
        xs, xd = (slice(0, w - dx), slice(dx, w)) if dx >= 0 else (slice(1, w), slice(0, w - 1))
        ok[ys, xs] = region[ys, xs] & region[yd, xd]
        if dx and dy:  # both side cells (iy, ix + dx) and (iy + dy, ix) must be free
            ok[ys, xs] &= region[ys, xd] & region[yd, xs]
        iy, ix = np.nonzero(ok)
        src.append(node[iy, ix])
        dst.append(node[iy + dy, ix + dx])
        cost.append(math.hypot(dx, dy) * res * 0.5 * (cell_cost[iy, ix] + cell_cost[iy + dy, ix + dx]))
    a, b, c = np.concatenate(src), np.concatenate(dst), np.concatenate(cost)
    n = len(cells)
    csr = csr_matrix((np.concatenate([c, c]), (np.concatenate([a, b]), np.concatenate([b, a]))), shape=(n, n))
    return CellGraph(csr, node, cells, cell_cost)


def trace_nodes(pred: np.ndarray, start: int, goal: int) -> np.ndarray:
    """(L,) node indices from start to goal along a Dijkstra predecessor row."""
    nodes = [goal]
    while nodes[-1] != start:
        nodes.append(int(pred[nodes[-1]]))
    return np.array(nodes[::-1], dtype=np.int64)

