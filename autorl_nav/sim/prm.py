"""Probabilistic Roadmap planner (Kavraki et al. 1996) for guidance paths and PRM-guided baselines, NumPy/SciPy, before jit.

Construction (build_roadmap): nodes are drawn i.i.d. uniformly over the free region (a random region cell, then a
uniform point inside it) and each is joined to its k nearest neighbours (cKDTree) by the straight-line local planner,
undirected, weighted by length [m]. The inflated region of the bundled buildings has doors and gaps only 1-3 cells
wide, which uniform sampling with straight edges rarely threads (measured: 4-62 roadmap components per building
at one node per 1.5 m^2 and k = 12, still up to 41 at four nodes per m^2 and k = 15, and up to 44 with bridge-test
sampling (Hsu et al. 2003) for half the nodes). So a repair step, in the spirit of the paper's expansion of difficult
regions and of "useful cycles" (Nieuwenhuisen and Overmars 2004), adds bridges: a multi-source grid Dijkstra
(cell_graph.py's 8-connected graph, plain lengths) gives every region cell its geodesically nearest node, and wherever
two nodes' cell territories touch but the roadmap joins the nodes only by a detour over BRIDGE_STRETCH times their
cell path length through that border (or not at all), that cell path is simplified (planner's RDP and verified
shortcuts) and added as a chain of nodes, shortest first. The roadmap then has one component per region component
and no long detours around narrow passages.

Query (roadmap_path): start and goal join the visible ones of their k nearest nodes (and each other, when in line of
sight); an end that sees none follows its cell's nearest-node field instead. Dijkstra runs on the roadmap with both
ends added and the vertex list is shortcut greedily to the farthest vertex in line of sight. Every collision check is
the exact cell traversal of planner.segment_cost on the region, which is already inflated by the robot radius, so
every segment keeps the robot's disc off obstacles. Points are grid metres ((ix + 0.5) res, (iy + 0.5) res at cell
centres), as in planner.py.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from autorl_nav.sim.cell_graph import CellGraph, PlanningError, build_cell_graph, check_grids, trace_nodes
from autorl_nav.sim.planner import padded_paths, pool_error, rdp_indices, segment_cost, shortcut_indices

PRM_VERSION = 1  # bump when this module changes what it computes (part of grid.guidance_paths' cache key)
# Defaults measured on the 5 bundled buildings (robot radius 0.15 m, seeds 0-2, one core): 128-596 uniform nodes plus
# 14-52 % bridge nodes, 0.1-0.8 s per build, 2-8 ms per query; over 60 random pairs per building, paths are 1-9 %
# longer on average (at most 2.1 times) than the grid planner's shortest ones. 1 or 2 m^2 per node, or k = 10 or 15,
# change that by under 3 points.
AREA_PER_NODE_M2 = 1.5  # [m^2] of free region per uniform roadmap node when n_nodes is not given
MIN_NODES = 16  # floor of the density-based node count
DEFAULT_K = 12  # nearest neighbours each node (and each query end) tries to join
BRIDGE_STRETCH = 1.5  # bridge neighbouring nodes whose roadmap distance exceeds this times their grid distance
_SIMPLIFY_CELLS = 2.0  # RDP tolerance of repair chains and end links [cells]
_TINY_M = 1e-9  # [m] floor of an edge weight: csgraph must not drop coincident points' edges as zero
_MAX_FAILS_PER_PATH = 8  # pool pairs that may fail (no route, too many vertices) per requested path


class Roadmap(NamedTuple):
    """A PRM of one region: nodes, their undirected edges and what the queries check against."""

    nodes: np.ndarray  # (N, 2) float64 node positions, grid metres
    graph: csr_matrix  # (N, N) float64 symmetric edge lengths [m]
    tree: cKDTree  # over nodes, for the query's nearest-node search
    cell_cost: np.ndarray  # (H, W) float64: 1 on region cells, inf elsewhere (planner.segment_cost's input)
    resolution: float  # [m / cell]
    k: int  # neighbours tried per node and per query end
    cell_index: np.ndarray  # (H, W) int64 index c of each region cell, -1 elsewhere
    cells: np.ndarray  # (C, 2) int64 (iy, ix) of region cell c
    toward: np.ndarray  # (C,) int32 next cell on a shortest 8-connected cell path to the cell's nearest node; < 0 at its end
    owner: np.ndarray  # (C,) int64 that nearest roadmap node, -1 where none is reachable
    reach_cells: np.ndarray  # (C,) float64 length of that cell path [cells], inf where none


def _check_int(name: str, value: object, low: int) -> int:
    """value as an int >= low, else ValueError naming the argument."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def _point(name: str, xy: object) -> np.ndarray:
    """(2,) float64 finite point [m], else ValueError naming the argument."""
    p = np.asarray(xy, dtype=np.float64)
    if p.shape != (2,) or not np.isfinite(p).all():
        raise ValueError(f"{name} must be a finite (x, y) pair [m], got {xy!r}")
    return p


def default_node_count(region: np.ndarray, resolution: float) -> int:
    """Uniform roadmap nodes for a (H, W) region at resolution [m / cell]: one per AREA_PER_NODE_M2 of free area, at least MIN_NODES."""
    return max(MIN_NODES, math.ceil(int(np.count_nonzero(region)) * resolution**2 / AREA_PER_NODE_M2))


def cells_of(xy: np.ndarray, res: float) -> tuple[np.ndarray, np.ndarray]:
    """(iy, ix) int64 cell indices of (..., 2) points [m] at res [m / cell]."""
    return np.floor(xy[..., 1] / res).astype(np.int64), np.floor(xy[..., 0] / res).astype(np.int64)


def _visible(rm: Roadmap, p: np.ndarray, q: np.ndarray) -> bool:
    """Whether the straight segment p -> q (grid metres) stays inside region cells (exact cell traversal)."""
    return math.isfinite(segment_cost(rm.cell_cost, p / rm.resolution, q / rm.resolution))


def _sample_nodes(cells: np.ndarray, resolution: float, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 2) float64 i.i.d. uniform points [m] over the (C, 2) (iy, ix) region cells."""
    pick = cells[rng.integers(0, len(cells), size=n)]
    inside = 0.001 + 0.998 * rng.random((n, 2))  # off the cell's edges, so that floor(x / res) gives back its cell
    return (pick[:, ::-1] + inside) * resolution


def _edges(i: np.ndarray, j: np.ndarray, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Edges i -> j and their (E,) lengths [m] between (N, 2) nodes, floored at _TINY_M."""
    return i, j, np.maximum(np.linalg.norm(nodes[i] - nodes[j], axis=1), _TINY_M)


def _knn_edges(rm: Roadmap) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Undirected edges (i < j) and lengths [m]: each node to the visible ones of its rm.k nearest neighbours."""
    n = len(rm.nodes)
    k = min(rm.k, n - 1)
    if k < 1:
        return _edges(np.empty(0, np.int64), np.empty(0, np.int64), rm.nodes)
    _, nbr = rm.tree.query(rm.nodes, k=k + 1)  # column 0 is the node itself
    a, b = np.repeat(np.arange(n), k), nbr[:, 1:].ravel()
    a, b = a[a != b], b[a != b]  # coincident nodes may swap with the node itself
    pairs = np.unique(np.stack([np.minimum(a, b), np.maximum(a, b)], 1), axis=0)  # each undirected pair once
    ok = np.array([_visible(rm, rm.nodes[i], rm.nodes[j]) for i, j in pairs], dtype=bool)
    return _edges(pairs[ok, 0], pairs[ok, 1], rm.nodes)


def _symmetric(edges: list[tuple[np.ndarray, np.ndarray, np.ndarray]], n: int) -> csr_matrix:
    """(n, n) symmetric csr of the undirected (i, j, length) edge lists."""
    i, j, w = (np.concatenate(parts) for parts in zip(*edges))
    return csr_matrix((np.concatenate([w, w]), (np.concatenate([i, j]), np.concatenate([j, i]))), shape=(n, n))


def _nearest_node_field(region: np.ndarray, clearance: np.ndarray, res: float,
                        nodes: np.ndarray) -> tuple[CellGraph, np.ndarray, np.ndarray, np.ndarray]:
    """Grid graph and, per region cell, (C,) predecessor toward, owner and distance [cells] of its geodesically nearest (N, 2) node."""
    grid = build_cell_graph(region, clearance, res, 0.0)  # edge costs are plain lengths [m]
    src = grid.node[cells_of(nodes, res)]
    uniq, first = np.unique(src, return_index=True)
    dist, pred, source = dijkstra(grid.csr, directed=True, indices=uniq, min_only=True, return_predecessors=True)
    owner_of_cell = np.full(len(grid.cells), -1, np.int64)
    owner_of_cell[uniq] = first
    owner = np.where(source >= 0, owner_of_cell[np.maximum(source, 0)], -1)
    return grid, pred, owner, dist / res


def _chain(rm: Roadmap, cell_path: np.ndarray) -> np.ndarray:
    """(V, 2) float64 vertices [m] of an 8-connected (L,) region cell path, simplified with every segment verified."""
    xy = (rm.cells[cell_path][:, ::-1] + 0.5) * rm.resolution  # cell centres [m]
    pts = xy / rm.resolution  # [cells], rounded as _visible rounds them
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    kept = rdp_indices(rm.cell_cost, pts, _SIMPLIFY_CELLS)
    return xy[shortcut_indices(rm.cell_cost, pts, cum, kept)]


def _to_owner(rm: Roadmap, c: int) -> np.ndarray:
    """(L,) region cells from cell c to the cell of its nearest roadmap node, along the nearest-node field."""
    src = int(rm.cell_index[cells_of(rm.nodes[rm.owner[c]], rm.resolution)])
    return trace_nodes(rm.toward, src, c)[::-1]


def _crossings(rm: Roadmap, grid_csr: csr_matrix) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cells a, b (P,) of the cheapest grid edge between each pair of touching node territories, and (P,) node-to-node length through it [m]."""
    coo = grid_csr.tocoo()
    oa, ob = rm.owner[coo.row], rm.owner[coo.col]
    cross = (coo.row < coo.col) & (oa >= 0) & (ob >= 0) & (oa != ob)
    a, b = coo.row[cross], coo.col[cross]
    length = (rm.reach_cells[a] + rm.reach_cells[b]) * rm.resolution + coo.data[cross]
    lo, hi = np.minimum(oa[cross], ob[cross]), np.maximum(oa[cross], ob[cross])
    order = np.lexsort((length, hi, lo))  # by territory pair, cheapest first
    lo, hi = lo[order], hi[order]
    first = order[np.concatenate([[True], (lo[1:] != lo[:-1]) | (hi[1:] != hi[:-1])])[: len(order)]]
    return a[first].astype(np.int64), b[first].astype(np.int64), length[first]


def _bridge(rm: Roadmap, a: int, b: int) -> np.ndarray:
    """(V, 2) vertices [m] from the owner node of cell a, through neighbouring cells a and b, to the owner node of b."""
    inner = _chain(rm, np.concatenate([_to_owner(rm, a)[::-1], _to_owner(rm, b)]))
    return shortcut(rm, np.concatenate([rm.nodes[[rm.owner[a]]], inner, rm.nodes[[rm.owner[b]]]]))


def _repaired(rm: Roadmap, grid_csr: csr_matrix, edges: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> Roadmap:
    """rm with its edges plus bridge chains where touching territories' nodes are over BRIDGE_STRETCH times farther apart on the roadmap."""
    a, b, length = _crossings(rm, grid_csr)
    na, nb, bound = rm.owner[a], rm.owner[b], BRIDGE_STRETCH * length
    n = len(rm.nodes)
    graph = _symmetric(edges, n)
    if len(a) == 0:  # a single territory: nothing to bridge
        return rm._replace(graph=graph)
    src = np.unique(na)
    far = np.flatnonzero(dijkstra(graph, indices=src, limit=bound.max(initial=0.0))[np.searchsorted(src, na), nb] > bound)
    nodes = [rm.nodes]
    for e in far[np.argsort(length[far], kind="stable")]:  # shortest first; earlier bridges may serve later pairs
        if len(nodes) > 1 and dijkstra(graph, indices=na[e], limit=bound[e])[nb[e]] <= bound[e]:
            continue
        chain = _bridge(rm, int(a[e]), int(b[e]))
        ids = np.concatenate([[na[e]], n + np.arange(len(chain) - 2), [nb[e]]]).astype(np.int64)
        nodes.append(chain[1:-1])
        n += len(chain) - 2
        edges.append(_edges(ids[:-1], ids[1:], np.concatenate(nodes)))
        graph = _symmetric(edges, n)
    all_nodes = np.concatenate(nodes)
    return rm._replace(nodes=all_nodes, graph=graph, tree=cKDTree(all_nodes))


def build_roadmap(region: np.ndarray, clearance_m: np.ndarray, resolution: float, n_nodes: int | None = None,
                  k: int = DEFAULT_K, seed: int = 0) -> Roadmap:
    """PRM over a (H, W) bool region at resolution [m / cell]: n_nodes uniform nodes, each joined to its k nearest visible ones, and bridges.

    n_nodes defaults to one per AREA_PER_NODE_M2 of free area (at least MIN_NODES). clearance_m (H, W) [m] is validated
    like the grid planner's; the region must already be inflated by the robot radius. Deterministic for a seed.
    Raises ValueError naming a bad argument, PlanningError for an empty region.
    """
    region, clearance = check_grids(region, clearance_m, resolution)
    k = _check_int("k", k, 1)
    seed = _check_int("seed", seed, 0)
    n = default_node_count(region, resolution) if n_nodes is None else _check_int("n_nodes", n_nodes, 1)
    res = float(resolution)
    cells = np.argwhere(region)
    nodes = _sample_nodes(cells, res, n, np.random.default_rng(seed))
    grid, pred, owner, reach = _nearest_node_field(region, clearance, res, nodes)
    rm = Roadmap(nodes, csr_matrix((n, n)), cKDTree(nodes), np.where(region, 1.0, np.inf), res, k, grid.node,
                 grid.cells, pred, owner, reach)
    own = owner[grid.node[cells_of(nodes, res)]]  # the first node in each node's cell owns that cell
    twins = np.flatnonzero(own != np.arange(n))  # nodes sharing a cell join its owner
    return _repaired(rm, grid.csr, [_knn_edges(rm), _edges(twins, own[twins], nodes)])


def path_is_free(rm: Roadmap, verts: np.ndarray) -> bool:
    """Whether every segment of a (V, 2) polyline [m] stays inside region cells (exact cell traversal)."""
    v = np.asarray(verts, dtype=np.float64)
    return all(_visible(rm, p, q) for p, q in zip(v[:-1], v[1:]))


def shortcut(rm: Roadmap, verts: np.ndarray) -> np.ndarray:
    """(V', 2) subset of a (V, 2) collision-free polyline [m], ends kept: each kept vertex jumps to the farthest later one in sight."""
    out, a = [0], 0
    while a < len(verts) - 1:
        b = len(verts) - 1
        while b > a + 1 and not _visible(rm, verts[a], verts[b]):
            b -= 1
        out.append(b)
        a = b
    return verts[out]


def _cell_of(rm: Roadmap, p: np.ndarray, what: str, where: str) -> int:
    """Region cell index c of query end p [m]; PlanningError naming it when it is off the grid or outside the free region."""
    iy, ix = (int(v) for v in cells_of(p, rm.resolution))
    h, w = rm.cell_index.shape
    if not (0 <= iy < h and 0 <= ix < w) or rm.cell_index[iy, ix] < 0:
        raise PlanningError(f"{what} {where} (cell iy={iy}, ix={ix}) is outside the free region (blocked, too close "
                            f"to a wall or off the {h} x {w} grid)")
    return int(rm.cell_index[iy, ix])


def _links(rm: Roadmap, p: np.ndarray, c: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(L,) nodes that query end p [m] in cell c joins, (L,) link lengths [m], and the (V, 2) polyline of a field link, if any.

    The links go straight to the visible ones of p's rm.k nearest nodes; when none is visible, one link follows the
    nearest-node field from c (a polyline from p to that node), and none is left where the field has no node.
    """
    dist, idx = rm.tree.query(p, k=min(rm.k, len(rm.nodes)))
    dist, idx = np.atleast_1d(dist), np.atleast_1d(idx).astype(np.int64)
    ok = np.array([_visible(rm, p, rm.nodes[j]) for j in idx], dtype=bool)
    if ok.any() or rm.owner[c] < 0:
        return idx[ok], np.maximum(dist[ok], _TINY_M), None
    j = int(rm.owner[c])
    line = shortcut(rm, np.concatenate([p[None], _chain(rm, _to_owner(rm, c)), rm.nodes[[j]]]))
    return np.array([j]), np.array([max(float(np.linalg.norm(np.diff(line, axis=0), axis=1).sum()), _TINY_M)]), line


def _augmented(rm: Roadmap, s_links: tuple[np.ndarray, np.ndarray], g_links: tuple[np.ndarray, np.ndarray]) -> csr_matrix:
    """(N + 2, N + 2) csr: the roadmap plus start node N and goal node N + 1 joined by their (nodes, lengths [m]) links."""
    n = len(rm.nodes)
    coo = rm.graph.tocoo()
    edges = [(coo.row, coo.col, coo.data)]
    edges += [(np.full(len(idx), end), idx, dist) for end, (idx, dist) in ((n, s_links), (n + 1, g_links))]
    i, j, w = (np.concatenate(parts) for parts in zip(*edges))
    both = i >= n  # the roadmap part is already symmetric; mirror only the end links
    return csr_matrix((np.concatenate([w, w[both]]), (np.concatenate([i, j[both]]), np.concatenate([j, i[both]]))),
                      shape=(n + 2, n + 2))


def roadmap_path(rm: Roadmap, start_xy: object, goal_xy: object, max_vertices: int | None = None) -> np.ndarray:
    """(V, 2) float64 collision-free path [m] from start_xy to goal_xy (grid metres, both kept) over the roadmap, shortcut.

    Raises PlanningError naming start and goal when either is outside the free region or not connected to the
    roadmap, the roadmap has no route between them, or the path needs more than max_vertices vertices.
    """
    s, g = _point("start_xy", start_xy), _point("goal_xy", goal_xy)
    if max_vertices is not None:
        max_vertices = _check_int("max_vertices", max_vertices, 2)
    where = f"start ({s[0]:.3f}, {s[1]:.3f}) m, goal ({g[0]:.3f}, {g[1]:.3f}) m"
    cs = _cell_of(rm, s, "start", f"({s[0]:.3f}, {s[1]:.3f}) m")
    cg = _cell_of(rm, g, "goal", f"({g[0]:.3f}, {g[1]:.3f}) m")
    if _visible(rm, s, g):
        return np.stack([s, g])
    (si, sd, s_line), (gi, gd, g_line) = _links(rm, s, cs), _links(rm, g, cg)
    for what, idx in (("start", si), ("goal", gi)):
        if len(idx) == 0:
            raise PlanningError(f"{what} is not connected to the roadmap: no roadmap node is reachable from it ({where})")
    n = len(rm.nodes)
    dist, pred = dijkstra(_augmented(rm, (si, sd), (gi, gd)), directed=True, indices=n, return_predecessors=True)
    if not math.isfinite(dist[n + 1]):
        raise PlanningError(f"no route on the roadmap between start and goal: they join different roadmap components ({where})")
    inner = rm.nodes[trace_nodes(pred, n, n + 1)[1:-1]]
    head = s[None] if s_line is None else s_line[:-1]
    tail = g[None] if g_line is None else g_line[::-1][1:]
    verts = shortcut(rm, np.concatenate([head, inner, tail]))
    if max_vertices is not None and len(verts) > max_vertices:
        raise PlanningError(f"the roadmap path has {len(verts)} vertices, over max_vertices={max_vertices} ({where})")
    return verts


def _pair(rng: np.random.Generator, xy: np.ndarray, min_m: float, max_m: float) -> tuple[np.ndarray, np.ndarray] | None:
    """A random (start, goal) pair of (2,) points [m] among (C, 2) xy with distance in [min_m, max_m], or None."""
    src = xy[rng.integers(len(xy))]
    d = np.hypot(*(xy - src).T)
    band = np.flatnonzero((d >= min_m) & (d <= max_m) & (d > 0.0))
    return None if len(band) == 0 else (src, xy[rng.choice(band)])


def roadmap_path_pool(region: np.ndarray, clearance_m: np.ndarray, resolution: float, n_paths: int, min_m: float,
                      max_m: float, max_vertices: int, seed: int, *, n_nodes: int | None = None,
                      k: int = DEFAULT_K) -> tuple[np.ndarray, np.ndarray]:
    """(P, V, 2) float32 roadmap paths [m] padded by repeating the last vertex, and (P,) int32 vertex counts, like planner.path_pool.

    P = n_paths paths between random region cell centres whose Euclidean distance is in [min_m, max_m], V =
    max_vertices; the roadmap is build_roadmap(region, clearance_m, resolution, n_nodes, k, seed). Pairs without
    a path of at most max_vertices vertices are redrawn, up to 8 per requested path, then PlanningError.
    Deterministic for a seed.
    """
    if isinstance(n_paths, bool) or n_paths < 1 or max_vertices < 2 or not 0.0 <= min_m <= max_m:
        raise ValueError(f"need n_paths >= 1, max_vertices >= 2, 0 <= min_m <= max_m; got {n_paths}, {max_vertices}, {min_m}, {max_m}")
    rm = build_roadmap(region, clearance_m, resolution, n_nodes, k, seed)
    rng = np.random.default_rng([seed, 1])  # a stream apart from the roadmap's
    xy = (rm.cells[:, ::-1] + 0.5) * rm.resolution  # (C, 2) region cell centres [m]
    paths: list[np.ndarray] = []
    misses = {"no goal cell at that distance": 0, "no roadmap path": 0, "left the region in float32": 0}
    while len(paths) < n_paths:
        if sum(misses.values()) > _MAX_FAILS_PER_PATH * n_paths:
            raise pool_error(len(paths), n_paths, min_m, max_m, misses, "too many failed pairs")
        pair = _pair(rng, xy, min_m, max_m)
        if pair is None:
            misses["no goal cell at that distance"] += 1
            continue
        try:
            verts = roadmap_path(rm, pair[0], pair[1], max_vertices)
        except PlanningError:
            misses["no roadmap path"] += 1
            continue
        if path_is_free(rm, verts.astype(np.float32)):  # a segment grazing a cell corner may not survive float32
            paths.append(verts)
        else:
            misses["left the region in float32"] += 1
    return padded_paths(paths, max_vertices)
