"""Pedestrian routes: a few well-spread nodes of the free region and a planned path between every pair, NumPy, before jit.

A pedestrian walks from node to node: on arriving it picks another node and follows the stored route there, so
it keeps crossing the building without ever being teleported (paper, Appendix "Moving obstacles setup": the
social force model follows guidance paths so that pedestrians do not get trapped in local minima).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse.csgraph import dijkstra

from autorl_nav.sim.cell_graph import PlanningError, build_cell_graph, check_grids
from autorl_nav.sim.planner import pooled_path

_NODE_CLEARANCE_M = (1.2, 0.6)  # nodes sit this far from walls, where there is such room (else the next value) [m]
_CANDIDATES = 20_000  # region cells subsampled for the farthest-point choice of nodes
_SOURCES_PER_CALL = 16  # Dijkstra sources per scipy call


def route_map(region: np.ndarray, clearance_m: np.ndarray, resolution: float, n_nodes: int, max_vertices: int,
              seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K, 2) node positions, (K, K, V, 2) route vertices and (K, K) int32 vertex counts, grid metres.

    Nodes are chosen by farthest-point sampling among region cells with room (seeded start), so they spread over
    the whole building. routes[i, j] runs from node i to node j (padded with its last vertex); count 0 marks a
    pair without a route (i == j, unreachable, or more than max_vertices vertices after simplification).
    """
    if n_nodes < 2 or max_vertices < 2:
        raise ValueError(f"need n_nodes >= 2 and max_vertices >= 2, got {n_nodes} and {max_vertices}")
    region, clearance = check_grids(region, clearance_m, resolution)
    graph = build_cell_graph(region, clearance, resolution, 1.0)
    rng = np.random.default_rng(seed)
    room = clearance[graph.cells[:, 0], graph.cells[:, 1]]
    pool = np.arange(len(graph.cells))
    for metres in _NODE_CLEARANCE_M:
        if (room >= metres).sum() >= 4 * n_nodes:
            pool = np.flatnonzero(room >= metres)
            break
    if len(pool) < n_nodes:
        raise PlanningError(f"the region has {len(pool)} cells, fewer than the {n_nodes} pedestrian nodes asked for")
    if len(pool) > _CANDIDATES:
        pool = rng.choice(pool, _CANDIDATES, replace=False)
    nodes = _farthest_points(graph.cells[pool].astype(np.float64), n_nodes, rng)
    nodes = pool[nodes]
    routes = np.zeros((n_nodes, n_nodes, max_vertices, 2), np.float32)
    counts = np.zeros((n_nodes, n_nodes), np.int32)
    for k in range(0, n_nodes, _SOURCES_PER_CALL):
        chunk = nodes[k : k + _SOURCES_PER_CALL]
        dist, pred = dijkstra(graph.csr, directed=True, indices=chunk, return_predecessors=True)
        for row, i in enumerate(range(k, k + len(chunk))):
            for j in range(n_nodes):
                if i == j:
                    continue
                got = pooled_path(graph, dist[row], pred[row], int(nodes[i]), int(nodes[j]), resolution, max_vertices)
                if isinstance(got, str):
                    continue
                routes[i, j, : len(got)] = got
                routes[i, j, len(got) :] = got[-1]
                counts[i, j] = len(got)
    if not (counts > 0).any(axis=1).all():
        raise PlanningError(f"some of the {n_nodes} pedestrian nodes have no route to any other node")
    xy = (graph.cells[nodes][:, ::-1] + 0.5) * resolution
    return xy.astype(np.float32), routes, counts


def _farthest_points(points: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of k of the (N, 2) points, each the farthest from those already chosen (random first)."""
    chosen = [int(rng.integers(len(points)))]
    nearest = np.hypot(*(points - points[chosen[0]]).T)
    for _ in range(k - 1):
        chosen.append(int(np.argmax(nearest)))
        nearest = np.minimum(nearest, np.hypot(*(points - points[chosen[-1]]).T))
    return np.array(chosen)
