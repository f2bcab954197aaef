"""Tests for autorl_nav.sim.planner: paths stay in the region, doors, shortest length, errors, the path pool."""

import numpy as np
import pytest
from scipy import ndimage
from scipy.sparse.csgraph import dijkstra

from autorl_nav.sim.cell_graph import build_cell_graph, check_grids
from autorl_nav.sim.maps import load_map
from autorl_nav.sim.planner import PlanningError, path_pool, pooled_path

RES = 0.05  # [m / cell]


def room(h: int = 40, w: int = 60) -> np.ndarray:
    """(h, w) bool region: an empty room, one wall cell all round."""
    region = np.zeros((h, w), dtype=bool)
    region[1:-1, 1:-1] = True
    return region


def door_room() -> np.ndarray:
    """(40, 60) bool region: a wall at ix = 30 with a door at iy in [24, 30)."""
    region = room()
    region[:, 30] = False
    region[24:30, 30] = True
    return region


def clearance(region: np.ndarray) -> np.ndarray:
    """(H, W) distance from each cell to the nearest cell outside the region [m]."""
    return ndimage.distance_transform_edt(np.pad(region, 1))[1:-1, 1:-1] * RES


def centre(cell: tuple[int, int]) -> np.ndarray:
    """(2,) grid-metre centre (x, y) of an (iy, ix) cell."""
    return (np.array(cell[::-1]) + 0.5) * RES


def dense(verts: np.ndarray, step: float = RES / 20) -> np.ndarray:
    """(S, 2) points every <= step [m] along a (V, 2) polyline, vertices included."""
    pts = [verts[:1]]
    for p, q in zip(verts[:-1], verts[1:]):
        n = max(1, int(np.ceil(np.linalg.norm(q - p) / step)))
        pts.append(p + np.outer(np.arange(1, n + 1) / n, q - p))
    return np.concatenate(pts)


def cells_of(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(iy, ix) cell indices of (S, 2) grid-metre points."""
    return np.floor(points[:, 1] / RES).astype(int), np.floor(points[:, 0] / RES).astype(int)


def in_region(region: np.ndarray, verts: np.ndarray) -> bool:
    """Whether every densely sampled point of a polyline lies in a region cell."""
    iy, ix = cells_of(dense(np.asarray(verts, dtype=np.float64)))
    return bool(region[iy, ix].all())


def length(verts: np.ndarray) -> float:
    """Polyline length [m]."""
    return float(np.linalg.norm(np.diff(verts, axis=0), axis=1).sum())


def one_path(region: np.ndarray, clear: np.ndarray, start: tuple[int, int], goal: tuple[int, int],
             weight: float = 1.0) -> np.ndarray | str:
    """pooled_path (as the pool and the pedestrian routes call it) from the (iy, ix) start cell to the goal cell."""
    graph = build_cell_graph(*check_grids(region, clear, RES), RES, weight)
    s, g = int(graph.node[start]), int(graph.node[goal])
    dist, pred = dijkstra(graph.csr, directed=True, indices=s, return_predecessors=True)
    return pooled_path(graph, dist, pred, s, g, RES, max_vertices=48)


@pytest.mark.parametrize("weight", [0.0, 1.0])
def test_empty_room_is_near_straight(weight):
    region = room()
    start, goal = (5, 4), (33, 55)
    verts = one_path(region, clearance(region), start, goal, weight)
    assert verts.dtype == np.float64 and verts.ndim == 2 and verts.shape[1] == 2
    np.testing.assert_allclose(verts[0], centre(start))
    np.testing.assert_allclose(verts[-1], centre(goal))
    assert in_region(region, verts)
    straight = np.linalg.norm(centre(goal) - centre(start))
    assert straight <= length(verts) <= 1.03 * straight


def test_path_goes_through_the_door():
    region = door_room()
    start, goal = (5, 5), (35, 55)
    verts = one_path(region, clearance(region), start, goal)
    assert in_region(region, verts)
    iy, ix = cells_of(dense(verts))
    at_wall = ix == 30
    assert at_wall.any() and ((iy[at_wall] >= 24) & (iy[at_wall] < 30)).all()
    np.testing.assert_allclose(verts[[0, -1]], [centre(start), centre(goal)])
    assert len(verts) >= 3  # the straight line is blocked


def test_clearance_weight_keeps_off_walls():
    region = room(60, 60)
    region[20:40, 20:40] = False  # a pillar between start and goal
    start, goal = (10, 30), (50, 30)
    clear = clearance(region)

    def min_clearance(weight: float) -> float:
        verts = one_path(region, clear, start, goal, weight)
        assert in_region(region, verts)
        iy, ix = cells_of(dense(verts))
        return float(clear[iy, ix].min())

    assert min_clearance(0.0) < 0.15 < min_clearance(5.0)


def test_disconnected_rooms_are_unreachable():
    region = room()
    region[:, 30] = False
    assert one_path(region, clearance(region), (20, 10), (20, 50)) == "unreachable"


def test_no_corner_cutting():
    region = np.zeros((20, 20), dtype=bool)
    region[2:10, 2:10] = True
    region[10:18, 10:18] = True  # touches the first block only at a corner
    assert one_path(region, clearance(region), (5, 5), (15, 15)) == "unreachable"


def check_pool(region, verts, counts, n_paths, min_m, max_m, max_vertices):
    """Shapes, dtypes, padding, Euclidean bounds and region containment of a pool."""
    assert verts.shape == (n_paths, max_vertices, 2) and verts.dtype == np.float32
    assert counts.shape == (n_paths,) and counts.dtype == np.int32
    assert ((counts >= 2) & (counts <= max_vertices)).all()
    for path, n in zip(verts, counts):
        assert (path[n:] == path[n - 1]).all()
        assert min_m - 1e-4 <= np.linalg.norm(path[n - 1] - path[0]) <= max_m + 1e-4
        assert in_region(region, path[:n])


def test_pool_contract_and_determinism():
    region = door_room()
    clear = clearance(region)
    verts, counts = path_pool(region, clear, RES, 20, 1.0, 2.5, 6, seed=3)
    check_pool(region, verts, counts, 20, 1.0, 2.5, 6)
    again = path_pool(region, clear, RES, 20, 1.0, 2.5, 6, seed=3)
    assert np.array_equal(verts, again[0]) and np.array_equal(counts, again[1])
    other = path_pool(region, clear, RES, 20, 1.0, 2.5, 6, seed=4)
    assert not np.array_equal(verts, other[0])


def test_pool_resimplifies_long_paths():
    region = room(60, 60)
    for k, ix in enumerate(range(10, 55, 10)):  # a serpentine of walls with alternating gaps
        region[1:-8, ix] = False if k % 2 == 0 else region[1:-8, ix]
        region[8:-1, ix] = False if k % 2 == 1 else region[8:-1, ix]
    assert ndimage.label(region)[1] == 1
    verts, counts = path_pool(region, clearance(region), RES, 12, 1.5, 2.9, 12, seed=0)
    check_pool(region, verts, counts, 12, 1.5, 2.9, 12)


def test_pool_raises_when_no_pair_fits():
    region = room()
    with pytest.raises(PlanningError, match=r"filled only 0 of 4 paths .*no goal cell at that distance"):
        path_pool(region, clearance(region), RES, 4, 10.0, 20.0, 8, seed=0)


def test_pool_raises_when_paths_need_too_many_vertices():
    region = np.zeros((44, 44), dtype=bool)
    region[1:5, 1:41] = True  # an L of two 2 m arms: pairs over 2.1 m apart sit on different arms
    region[1:41, 1:5] = True
    with pytest.raises(PlanningError, match=r"filled only 0 of 4 paths .*too many failed goals .*over 2 vertices: 33"):
        path_pool(region, clearance(region), RES, 4, 2.1, 2.8, 2, seed=0)
    verts, counts = path_pool(region, clearance(region), RES, 4, 2.1, 2.8, 4, seed=0)
    check_pool(region, verts, counts, 4, 2.1, 2.8, 4)  # around the corner in 3 or 4 vertices


def test_pool_on_the_training_map():
    m = load_map("train_gdc3_wing")
    edt = ndimage.distance_transform_edt(~m.occupied) * m.resolution
    labels, _ = ndimage.label(edt >= 0.2)
    region = labels == 1 + np.argmax(np.bincount(labels.ravel())[1:])
    verts, counts = path_pool(region, edt, m.resolution, 16, 5.0, 20.0, 48, seed=0)
    assert verts.shape == (16, 48, 2) and counts.dtype == np.int32
    for path, n in zip(verts, counts):
        assert (path[n:] == path[n - 1]).all()
        assert 5.0 - 1e-4 <= np.linalg.norm(path[n - 1] - path[0]) <= 20.0 + 1e-4
        iy, ix = np.floor(dense(path[:n].astype(np.float64), m.resolution / 20)[:, ::-1] / m.resolution).astype(int).T
        assert region[iy, ix].all()
