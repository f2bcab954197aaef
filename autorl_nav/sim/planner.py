"""Grid planner for guidance paths (path following, pedestrians): 8-connected Dijkstra + verified RDP, NumPy/SciPy, before jit.

Cells are (iy, ix), indexing region[iy, ix], row 0 at the bottom; vertices are grid metres ((ix + 0.5) res, (iy + 0.5) res).
Diagonal moves need both side cells in the region. Travel through a cell costs 1 + clearance_weight * p per metre,
p = max(0, 0.5 - clearance) / 0.5, an edge the mean over its two cells, so paths keep 0.5 m off walls where there is room.
The cell path is simplified by Ramer-Douglas-Peucker, then vertices are skipped greedily where the straight segment
costs no more than the cell path it replaces (removing the 8-connected zigzag, up to 8 % of length). Every segment is
verified by an exact cell traversal (each cell whose interior it crosses is in the region), stricter than sampling it
every res / 2; start and goal are always kept.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

_WALL_M = 0.5  # clearance below which edges cost more [m]
_POOL_SIMPLIFY_M = 0.1  # first simplification tolerance of pooled paths [m]
_GOALS_PER_SOURCE = 8  # pool goals served by one Dijkstra source
_SOURCES_PER_CALL = 16  # Dijkstra sources per scipy call, bounding (S, N) distance memory
_MAX_ROUNDS = 6  # pool rounds of fresh sources (doubling in number) before giving up
_MAX_FAILS_PER_PATH = 8  # pool goals that may fail (unreachable, too many vertices) per requested path
_MAX_TOL_DOUBLINGS = 6  # re-simplifications with a doubled tolerance before a path is dropped
_FORWARD = ((1, 0), (0, 1), (1, 1), (-1, 1))  # (dx, dy) neighbour offsets, one per undirected edge


class PlanningError(RuntimeError):
    """A path query failed; the message says which start/goal and why."""


class _Graph(NamedTuple):
    """The region as a sparse graph: node k is region cell (cells[k, 0], cells[k, 1])."""

    csr: csr_matrix  # (N, N) float64 symmetric edge costs [m]
    node: np.ndarray  # (H, W) int64 node index of each cell, -1 outside the region
    cells: np.ndarray  # (N, 2) int64 (iy, ix) of each node
    cell_cost: np.ndarray  # (H, W) float64 cost per metre travelled in each cell [1], inf outside the region


def _check_grids(region: np.ndarray, clearance_m: np.ndarray, resolution: float) -> tuple[np.ndarray, np.ndarray]:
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


def _build_graph(region: np.ndarray, clearance: np.ndarray, res: float, clearance_weight: float) -> _Graph:
    """8-connected graph over region cells with clearance-penalised edge costs [m], built vectorized."""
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
    return _Graph(csr, node, cells, cell_cost)


def _node_of(graph: _Graph, cell: tuple[int, int], what: str) -> int:
    """Node index of an (iy, ix) cell, or PlanningError naming it when it is outside the region."""
    iy, ix = (int(v) for v in cell)
    h, w = graph.node.shape
    if not (0 <= iy < h and 0 <= ix < w):
        raise PlanningError(f"{what} cell (iy={iy}, ix={ix}) is outside the ({h}, {w}) grid")
    k = int(graph.node[iy, ix])
    if k < 0:
        raise PlanningError(f"{what} cell (iy={iy}, ix={ix}) is not in the region (blocked or too close to a wall)")
    return k


def _trace(pred: np.ndarray, start: int, goal: int) -> np.ndarray:
    """(L,) node indices from start to goal along a Dijkstra predecessor row."""
    nodes = [goal]
    while nodes[-1] != start:
        nodes.append(int(pred[nodes[-1]]))
    return np.array(nodes[::-1], dtype=np.int64)


def _segment_cost(cell_cost: np.ndarray, p: np.ndarray, q: np.ndarray) -> float:
    """Cost [cells] of the straight segment p -> q ((x, y) [cells]) over every cell whose interior it crosses; inf if one is outside the region."""
    d = q - p
    ts = [np.array([0.0, 1.0])]
    for k in range(2):
        if d[k] != 0.0:
            lo, hi = sorted((p[k], q[k]))
            lines = np.arange(math.floor(lo) + 1, math.ceil(hi))  # grid lines strictly between the ends
            ts.append((lines - p[k]) / d[k])
    t = np.unique(np.concatenate(ts))
    mid = p + np.outer(0.5 * (t[:-1] + t[1:]), d)  # one point inside each crossed cell
    ix, iy = np.floor(mid[:, 0]).astype(np.int64), np.floor(mid[:, 1]).astype(np.int64)
    h, w = cell_cost.shape
    if not ((ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)).all():
        return math.inf
    return float(np.diff(t) @ cell_cost[iy, ix]) * float(np.hypot(*d))


def _rdp(cell_cost: np.ndarray, pts: np.ndarray, tol: float) -> np.ndarray:
    """(V,) indices kept by Ramer-Douglas-Peucker at tol [cells] on (L, 2) points [cells], each segment kept in the region."""
    keep = np.zeros(len(pts), dtype=bool)
    keep[[0, -1]] = True
    stack = [(0, len(pts) - 1)]
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            continue  # neighbouring cells: a legal 8-connected move
        p, q = pts[i], pts[j]
        inner, seg = pts[i + 1 : j] - p, q - p
        t = np.clip(inner @ seg / (seg @ seg), 0.0, 1.0)
        dev = np.linalg.norm(inner - np.outer(t, seg), axis=1)
        far = int(np.argmax(dev))
        if dev[far] <= tol and math.isfinite(_segment_cost(cell_cost, p, q)):
            continue
        m = i + 1 + far if dev[far] > 0.0 else (i + j) // 2
        keep[m] = True
        stack += [(i, m), (m, j)]
    return np.flatnonzero(keep)


def _shortcut(cell_cost: np.ndarray, pts: np.ndarray, cum: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """Subset of kept indices: greedily skip vertices while the straight segment costs no more than the cell path it replaces."""
    out, a = [kept[0]], 0
    while a < len(kept) - 1:
        b = a + 1
        while b + 1 < len(kept):
            i, j = kept[a], kept[b + 1]
            if _segment_cost(cell_cost, pts[i], pts[j]) > cum[j] - cum[i] + 1e-9:
                break
            b += 1
        out.append(kept[b])
        a = b
    return np.array(out)


def _vertices(graph: _Graph, nodes: np.ndarray, cum_m: np.ndarray, res: float, tol_m: float) -> np.ndarray:
    """(V, 2) float64 simplified vertices [m] of a node path with cumulative costs cum_m [m]: RDP, then cost-aware shortcuts."""
    cells = graph.cells[nodes]
    pts = np.stack([cells[:, 1], cells[:, 0]], axis=1) + 0.5  # (x, y) [cells]
    kept = _rdp(graph.cell_cost, pts, tol_m / res)
    return pts[_shortcut(graph.cell_cost, pts, cum_m / res, kept)] * res


def plan_path(
    region: np.ndarray,
    clearance_m: np.ndarray,
    start_cell: tuple[int, int],
    goal_cell: tuple[int, int],
    resolution: float,
    *,
    clearance_weight: float = 1.0,
    simplify_m: float = 0.1,
) -> np.ndarray:
    """(V, 2) float64 path vertices in grid metres (x = (ix + 0.5) * res, y = (iy + 0.5) * res) from start to goal, inclusive.

    start_cell and goal_cell are (iy, ix); raises PlanningError when either is outside the region or they are not connected.
    """
    region, clearance = _check_grids(region, clearance_m, resolution)
    graph = _build_graph(region, clearance, resolution, clearance_weight)
    s, g = _node_of(graph, start_cell, "start"), _node_of(graph, goal_cell, "goal")
    dist, pred = dijkstra(graph.csr, directed=True, indices=s, return_predecessors=True)
    if not np.isfinite(dist[g]):
        raise PlanningError(f"goal cell {tuple(goal_cell)} is not reachable from start cell {tuple(start_cell)} within the region")
    nodes = _trace(pred, s, g)
    return _vertices(graph, nodes, dist[nodes], resolution, simplify_m)


def _pooled(graph: _Graph, dist: np.ndarray, pred: np.ndarray, src: int, goal: int, res: float, max_vertices: int) -> np.ndarray | str:
    """(V, 2) vertices [m] from src to goal along one Dijkstra row, tolerance doubled from 0.1 m to fit max_vertices; or why not."""
    if not np.isfinite(dist[goal]):
        return "unreachable"
    nodes = _trace(pred, src, goal)
    for k in range(_MAX_TOL_DOUBLINGS + 1):
        verts = _vertices(graph, nodes, dist[nodes], res, _POOL_SIMPLIFY_M * 2.0**k)
        if len(verts) <= max_vertices:
            return verts
    return f"over {max_vertices} vertices"


def path_pool(
    region: np.ndarray,
    clearance_m: np.ndarray,
    resolution: float,
    n_paths: int,
    min_m: float,
    max_m: float,
    max_vertices: int,
    seed: int,
    *,
    clearance_weight: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """(P, V, 2) float32 vertices padded by repeating the last one, and (P,) int32 vertex counts: P = n_paths paths between random region cells whose Euclidean distance is in [min_m, max_m].

    V = max_vertices. Round r draws ceil(missing / 8) * 2**r random sources and up to 8 random goals in each
    one's distance band, then runs Dijkstra from the sources that have goals (16 per call); paths are
    simplified at tolerance 0.1 m, doubled while a path has more than max_vertices vertices, else dropped.
    Deterministic for a seed.
    """
    if n_paths < 1 or max_vertices < 2 or not 0.0 <= min_m <= max_m:
        raise ValueError(f"need n_paths >= 1, max_vertices >= 2, 0 <= min_m <= max_m; got {n_paths}, {max_vertices}, {min_m}, {max_m}")
    region, clearance = _check_grids(region, clearance_m, resolution)
    graph = _build_graph(region, clearance, resolution, clearance_weight)
    rng = np.random.default_rng(seed)
    xy = (graph.cells[:, ::-1] + 0.5) * resolution  # (N, 2) cell centres [m]
    paths: list[np.ndarray] = []
    misses = {"no goal cell at that distance": 0, "unreachable": 0, f"over {max_vertices} vertices": 0}
    for r in range(_MAX_ROUNDS):
        n_src = min(len(xy), -(-(n_paths - len(paths)) // _GOALS_PER_SOURCE) << r)
        jobs = []  # (source, its goals) for the sources with cells in their distance band
        for src in rng.choice(len(xy), size=n_src, replace=False):
            d = np.hypot(*(xy - xy[src]).T)
            band = np.flatnonzero((d >= min_m) & (d <= max_m) & (d > 0.0))
            misses["no goal cell at that distance"] += len(band) == 0
            if len(band):
                jobs.append((int(src), rng.choice(band, size=min(len(band), _GOALS_PER_SOURCE), replace=False)))
        for k in range(0, len(jobs), _SOURCES_PER_CALL):
            chunk = jobs[k : k + _SOURCES_PER_CALL]
            dist, pred = dijkstra(graph.csr, directed=True, indices=[j[0] for j in chunk], return_predecessors=True)
            for row, (src, goals) in enumerate(chunk):
                for goal in goals:
                    got = _pooled(graph, dist[row], pred[row], src, int(goal), resolution, max_vertices)
                    if isinstance(got, str):
                        misses[got] += 1
                        if misses["unreachable"] + misses[f"over {max_vertices} vertices"] > _MAX_FAILS_PER_PATH * n_paths:
                            raise _pool_error(len(paths), n_paths, min_m, max_m, misses, "too many failed goals")
                        continue
                    paths.append(got)
                    if len(paths) == n_paths:
                        return _padded(paths, max_vertices)
    raise _pool_error(len(paths), n_paths, min_m, max_m, misses, f"{_MAX_ROUNDS} rounds of sources")


def _pool_error(got: int, n_paths: int, min_m: float, max_m: float, misses: dict[str, int], after: str) -> PlanningError:
    """The PlanningError of a pool that could not be filled, with its miss counts."""
    why = ", ".join(f"{k}: {v}" for k, v in misses.items() if v)
    return PlanningError(f"filled only {got} of {n_paths} paths with Euclidean length in [{min_m}, {max_m}] m after {after} ({why})")


def _padded(paths: list[np.ndarray], max_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """(P, max_vertices, 2) float32 vertices padded with each path's last one, and (P,) int32 vertex counts."""
    out = np.empty((len(paths), max_vertices, 2), dtype=np.float32)
    for k, verts in enumerate(paths):
        out[k, : len(verts)] = verts
        out[k, len(verts) :] = verts[-1]
    return out, np.array([len(v) for v in paths], dtype=np.int32)
