"""Grid planner for guidance paths (path following, pedestrians): 8-connected Dijkstra + verified RDP, NumPy/SciPy, before jit.

Cells are (iy, ix), indexing region[iy, ix], row 0 at the bottom; vertices are grid metres ((ix + 0.5) res, (iy + 0.5) res).
Dijkstra runs on cell_graph.py's 8-connected graph, whose clearance-penalised edge costs keep paths 0.5 m off walls
where there is room. segment_cost, rdp_indices and shortcut_indices are shared with the PRM (prm.py).
The cell path is simplified by Ramer-Douglas-Peucker, then vertices are skipped greedily where the straight segment
costs no more than the cell path it replaces (removing the 8-connected zigzag, up to 8 % of length). Every segment is
verified by an exact cell traversal (each cell whose interior it crosses is in the region), stricter than sampling it
every res / 2; start and goal are always kept.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse.csgraph import dijkstra

from autorl_nav.sim.cell_graph import CellGraph, PlanningError, build_cell_graph, check_grids, trace_nodes

_POOL_SIMPLIFY_M = 0.1  # first simplification tolerance of pooled paths [m]
_GOALS_PER_SOURCE = 8  # pool goals served by one Dijkstra source
_SOURCES_PER_CALL = 16  # Dijkstra sources per scipy call, bounding (S, N) distance memory
_MAX_ROUNDS = 6  # pool rounds of fresh sources (doubling in number) before giving up
_MAX_FAILS_PER_PATH = 8  # pool goals that may fail (unreachable, too many vertices) per requested path
_MAX_TOL_DOUBLINGS = 6  # re-simplifications with a doubled tolerance before a path is dropped


def segment_cost(cell_cost: np.ndarray, p: np.ndarray, q: np.ndarray) -> float:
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


def rdp_indices(cell_cost: np.ndarray, pts: np.ndarray, tol: float) -> np.ndarray:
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
        if dev[far] <= tol and math.isfinite(segment_cost(cell_cost, p, q)):
            continue
        m = i + 1 + far if dev[far] > 0.0 else (i + j) // 2
        keep[m] = True
        stack += [(i, m), (m, j)]
    return np.flatnonzero(keep)


def shortcut_indices(cell_cost: np.ndarray, pts: np.ndarray, cum: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """(V',) subset of the (V,) kept indices into (L, 2) points [cells] with (L,) cumulative costs cum [cells]: greedily skip vertices while the straight segment costs no more than the cell path it replaces."""
    out, a = [kept[0]], 0
    while a < len(kept) - 1:
        b = a + 1
        while b + 1 < len(kept):
            i, j = kept[a], kept[b + 1]
            if segment_cost(cell_cost, pts[i], pts[j]) > cum[j] - cum[i] + 1e-9:
                break
            b += 1
        out.append(kept[b])
        a = b
    return np.array(out)


def _vertices(graph: CellGraph, nodes: np.ndarray, cum_m: np.ndarray, res: float, tol_m: float) -> np.ndarray:
    """(V, 2) float64 simplified vertices [m] of a node path with cumulative costs cum_m [m]: RDP, then cost-aware shortcuts."""
    cells = graph.cells[nodes]
    pts = np.stack([cells[:, 1], cells[:, 0]], axis=1) + 0.5  # (x, y) [cells]
    kept = rdp_indices(graph.cell_cost, pts, tol_m / res)
    return pts[shortcut_indices(graph.cell_cost, pts, cum_m / res, kept)] * res


def pooled_path(graph: CellGraph, dist: np.ndarray, pred: np.ndarray, src: int, goal: int, res: float, max_vertices: int) -> np.ndarray | str:
    """(V, 2) vertices [m] from src to goal along one Dijkstra row, tolerance doubled from 0.1 m to fit max_vertices; or why not."""
    if not np.isfinite(dist[goal]):
        return "unreachable"
    nodes = trace_nodes(pred, src, goal)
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
    region, clearance = check_grids(region, clearance_m, resolution)
    graph = build_cell_graph(region, clearance, resolution, clearance_weight)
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
                    got = pooled_path(graph, dist[row], pred[row], src, int(goal), resolution, max_vertices)
                    if isinstance(got, str):
                        misses[got] += 1
                        if misses["unreachable"] + misses[f"over {max_vertices} vertices"] > _MAX_FAILS_PER_PATH * n_paths:
                            raise pool_error(len(paths), n_paths, min_m, max_m, misses, "too many failed goals")
                        continue
                    paths.append(got)
                    if len(paths) == n_paths:
                        return padded_paths(paths, max_vertices)
    raise pool_error(len(paths), n_paths, min_m, max_m, misses, f"{_MAX_ROUNDS} rounds of sources")


def pool_error(got: int, n_paths: int, min_m: float, max_m: float, misses: dict[str, int], after: str) -> PlanningError:
    """The PlanningError of a pool that could not be filled, with its miss counts."""
    why = ", ".join(f"{k}: {v}" for k, v in misses.items() if v)
    return PlanningError(f"filled only {got} of {n_paths} paths with Euclidean length in [{min_m}, {max_m}] m after {after} ({why})")


def padded_paths(paths: list[np.ndarray], max_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """(P, max_vertices, 2) float32 vertices padded with each path's last one, and (P,) int32 vertex counts."""
    out = np.empty((len(paths), max_vertices, 2), dtype=np.float32)
    for k, verts in enumerate(paths):
        out[k, : len(verts)] = verts
        out[k, len(verts) :] = verts[-1]
    return out, np.array([len(v) for v in paths], dtype=np.int32)
