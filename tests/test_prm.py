"""Tests for autorl_nav.sim.prm: collision-free roadmap paths in every bundled building, errors, determinism, the pool."""

import numpy as np
import pytest
from scipy import ndimage
from scipy.sparse.csgraph import connected_components, dijkstra

from autorl_nav.sim import grid
from autorl_nav.sim.grid import WorldConfig, build_world, guidance_paths, map_geometry
from autorl_nav.sim.maps import bundled_map_names, load_map
from autorl_nav.sim.cell_graph import build_cell_graph
from autorl_nav.sim.planner import PlanningError, segment_cost
from autorl_nav.sim.prm import build_roadmap, roadmap_path, roadmap_path_pool
from autorl_nav.sim.procedural import empty_room

RES = 0.05  # [m / cell] of the synthetic regions


def segments_free(region: np.ndarray, verts: np.ndarray, res: float) -> bool:
    """Whether every segment of a (V, 2) grid-metre polyline crosses only region cells (exact cell traversal)."""
    cost = np.where(region, 1.0, np.inf)
    v = np.asarray(verts, dtype=np.float64) / res
    return all(np.isfinite(segment_cost(cost, p, q)) for p, q in zip(v[:-1], v[1:]))


def clearance(region: np.ndarray) -> np.ndarray:
    """(H, W) distance from each cell to the nearest cell outside the region [m]."""
    return ndimage.distance_transform_edt(np.pad(region, 1))[1:-1, 1:-1] * RES


def random_points(region: np.ndarray, res: float, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 2) uniform grid-metre points inside random region cells."""
    cells = np.argwhere(region)[rng.integers(0, int(region.sum()), n)]
    return (cells[:, ::-1] + rng.uniform(0.05, 0.95, (n, 2))) * res


def two_rooms(pocket: int = 30) -> np.ndarray:
    """(40, 80) bool region: a 38 x 38 room and, behind a solid wall, a pocket x pocket room."""
    region = np.zeros((40, 80), dtype=bool)
    region[1:39, 1:39] = True
    region[1 : 1 + pocket, 45 : 45 + pocket] = True
    return region


@pytest.fixture(scope="module")
def buildings():
    """name -> (MapGeometry, Roadmap) of each bundled building at the default robot radius, built on first use."""
    cache = {}

    def get(name):
        if name not in cache:
            geo = map_geometry(load_map(name), WorldConfig().robot_radius)
            cache[name] = geo, build_roadmap(geo.region, geo.clearance_m, geo.resolution, seed=0)
        return cache[name]

    return get


@pytest.mark.parametrize("name", bundled_map_names())
def test_bundled_roadmap_is_connected_and_paths_are_collision_free(buildings, name):
    geo, rm = buildings(name)
    assert connected_components(rm.graph, directed=False)[0] == 1  # the region is one component, so is the roadmap
    pts = random_points(geo.region, geo.resolution, 20, np.random.default_rng(7))
    for start, goal in zip(pts[:10], pts[10:]):
        verts = roadmap_path(rm, start, goal)
        assert verts.dtype == np.float64 and verts.ndim == 2 and verts.shape[1] == 2 and len(verts) >= 2
        np.testing.assert_array_equal(verts[0], start)
        np.testing.assert_array_equal(verts[-1], goal)
        assert segments_free(geo.region, verts, geo.resolution), (name, start, goal)
        for prev, nxt in zip(verts[:-2], verts[2:]):  # shortcut: no vertex can be dropped
            assert not segments_free(geo.region, np.stack([prev, nxt]), geo.resolution)


def test_paths_are_near_the_shortest_through_narrow_doors(buildings):
    geo, rm = buildings("radish_intel")  # many rooms behind doors only a few cells wide in the region
    cells = build_cell_graph(geo.region, geo.clearance_m, geo.resolution, 0.0)
    pick = np.random.default_rng(11).integers(0, len(cells.cells), 60)
    shortest = dijkstra(cells.csr, indices=pick[:30])[np.arange(30), pick[30:]]  # 8-connected cell paths [m]
    xy = (cells.cells[:, ::-1] + 0.5) * geo.resolution
    paths = [roadmap_path(rm, xy[a], xy[b]) for a, b in zip(pick[:30], pick[30:])]
    ratio = np.array([np.linalg.norm(np.diff(v, axis=0), axis=1).sum() for v in paths]) / shortest
    assert ratio.mean() < 1.1 and ratio.max() < 1.6  # measured 1.03 and 1.28; joining components only: 1.15 and 2.2


def test_start_in_an_obstacle_raises_naming_the_start():
    region = two_rooms()
    rm = build_roadmap(region, clearance(region), RES, n_nodes=60, seed=0)
    with pytest.raises(PlanningError, match=r"^start \(2\.025, 0\.025\) m .*outside the free region"):
        roadmap_path(rm, (2.025, 0.025), (1.0, 1.0))  # row 0 is wall
    with pytest.raises(PlanningError, match=r"^goal \(-1\.000, 1\.000\) m .*outside the free region"):
        roadmap_path(rm, (1.0, 1.0), (-1.0, 1.0))  # off the grid


def test_goal_in_a_disconnected_room_raises():
    region = two_rooms()
    rm = build_roadmap(region, clearance(region), RES, n_nodes=60, seed=0)
    assert (rm.nodes[:, 0] > 45 * RES).any()  # the second room has roadmap nodes of its own
    goal = (3.0, 0.8)
    with pytest.raises(PlanningError, match=r"no route .*start \(1\.000, 1\.000\) m, goal \(3\.000, 0\.800\) m"):
        roadmap_path(rm, (1.0, 1.0), goal)


def test_goal_in_a_pocket_without_nodes_raises():
    region = two_rooms(pocket=3)
    rm = build_roadmap(region, clearance(region), RES, n_nodes=40, seed=0)
    assert not (rm.nodes[:, 0] > 45 * RES).any()  # no node reached the 3 x 3 cell pocket
    with pytest.raises(PlanningError, match=r"^goal is not connected to the roadmap"):
        roadmap_path(rm, (1.0, 1.0), (46.5 * RES, 2.5 * RES))


def test_an_end_that_sees_no_node_follows_the_field():
    region = np.zeros((50, 90), dtype=bool)
    region[1:41, 1:41] = True  # room
    region[20, 41:80] = True  # one-cell corridor east, then north
    region[20:48, 80] = True
    rm = build_roadmap(region, clearance(region), RES, n_nodes=30, seed=1)
    start, goal = np.array([80.5, 47.5]) * RES, np.array([5.5, 5.5]) * RES
    _, near = rm.tree.query(start, k=rm.k)
    assert not any(segments_free(region, np.stack([start, rm.nodes[j]]), RES) for j in near)
    for a, b in ((start, goal), (goal, start)):
        verts = roadmap_path(rm, a, b)
        np.testing.assert_array_equal(verts[[0, -1]], np.stack([a, b]))
        assert segments_free(region, verts, RES)


def test_same_seed_same_roadmap_and_paths(buildings):
    geo, rm = buildings("train_gdc3_wing")
    again = build_roadmap(geo.region, geo.clearance_m, geo.resolution, seed=0)
    other = build_roadmap(geo.region, geo.clearance_m, geo.resolution, seed=1)
    np.testing.assert_array_equal(again.nodes, rm.nodes)
    assert (again.graph != rm.graph).nnz == 0
    assert other.nodes.shape != rm.nodes.shape or not np.array_equal(other.nodes, rm.nodes)
    pts = random_points(geo.region, geo.resolution, 6, np.random.default_rng(1))
    for start, goal in zip(pts[:3], pts[3:]):
        np.testing.assert_array_equal(roadmap_path(again, start, goal), roadmap_path(rm, start, goal))


def test_empty_room_gives_the_straight_two_vertex_path():
    geo = map_geometry(empty_room(6.0, 4.0), 0.15)
    rm = build_roadmap(geo.region, geo.clearance_m, geo.resolution, seed=0)
    start, goal = np.array([0.61, 0.73]), np.array([5.2, 3.3])
    np.testing.assert_array_equal(roadmap_path(rm, start, goal), np.stack([start, goal]))


def test_too_many_vertices_raises(buildings):
    geo, rm = buildings("willow_garage")
    pts = random_points(geo.region, geo.resolution, 40, np.random.default_rng(5))
    start, goal = max(zip(pts[:20], pts[20:]), key=lambda sg: len(roadmap_path(rm, *sg)))
    n = len(roadmap_path(rm, start, goal))
    assert n >= 3
    assert len(roadmap_path(rm, start, goal, max_vertices=n)) == n
    with pytest.raises(PlanningError, match=f"over max_vertices={n - 1}"):
        roadmap_path(rm, start, goal, max_vertices=n - 1)


@pytest.mark.parametrize("kwargs, arg", [({"k": 0}, "k"), ({"n_nodes": 0}, "n_nodes"), ({"seed": -1}, "seed"),
                                         ({"resolution": 0.0}, "resolution")])
def test_bad_roadmap_arguments_raise_value_error_naming_them(kwargs, arg):
    region = two_rooms()
    args = {"region": region, "clearance_m": clearance(region), "resolution": RES, **kwargs}
    with pytest.raises(ValueError, match=arg):
        build_roadmap(**args)


def test_bad_query_arguments_raise_value_error_naming_them():
    region = two_rooms()
    rm = build_roadmap(region, clearance(region), RES, n_nodes=20)
    with pytest.raises(ValueError, match="start_xy"):
        roadmap_path(rm, (1.0, 1.0, 0.0), (1.2, 1.2))
    with pytest.raises(ValueError, match="goal_xy"):
        roadmap_path(rm, (1.0, 1.0), (np.nan, 1.2))
    with pytest.raises(ValueError, match="max_vertices"):
        roadmap_path(rm, (1.0, 1.0), (1.2, 1.2), max_vertices=1)
    with pytest.raises(ValueError, match="clearance_m"):
        build_roadmap(region, clearance(region)[:-1], RES)


def test_pool_has_the_count_distances_and_free_segments(buildings):
    geo, _ = buildings("utexas_gdc_1")
    args = (geo.region, geo.clearance_m, geo.resolution, 24, 4.0, 12.0, 16, 3)
    verts, counts = roadmap_path_pool(*args)
    assert verts.shape == (24, 16, 2) and verts.dtype == np.float32
    assert counts.shape == (24,) and counts.dtype == np.int32 and (counts >= 2).all() and (counts <= 16).all()
    for v, c in zip(verts, counts):
        d = np.linalg.norm(v[c - 1].astype(np.float64) - v[0])
        assert 4.0 - 1e-4 <= d <= 12.0 + 1e-4
        assert (v[c:] == v[c - 1]).all()  # padded with the last vertex
        assert segments_free(geo.region, v[:c], geo.resolution)
    assert len({tuple(v[0]) for v in verts}) > 12  # spread starts, not one path repeated
    again = roadmap_path_pool(*args)
    np.testing.assert_array_equal(again[0], verts)
    np.testing.assert_array_equal(again[1], counts)


def test_pool_that_cannot_be_filled_raises():
    geo = map_geometry(empty_room(4.0, 4.0), 0.15)
    with pytest.raises(PlanningError, match="filled only 0 of 4 paths"):
        roadmap_path_pool(geo.region, geo.clearance_m, geo.resolution, 4, 10.0, 12.0, 8, 0)  # farther than the room


def test_prm_paths_are_world_frame_cached_and_build_a_world(tmp_path, monkeypatch):
    monkeypatch.setenv("AUTORL_NAV_CACHE", str(tmp_path))
    occ = empty_room(8.0, 6.0)
    cfg = WorldConfig(n_paths=8, path_min_m=2.0, path_max_m=5.0, max_path_vertices=8)
    geo = map_geometry(occ, cfg.robot_radius)
    verts, counts = guidance_paths(geo, cfg, "prm")
    assert [p.name.split("-")[0] for p in grid.cache_dir().iterdir()] == ["prm_paths"]
    local, local_counts = roadmap_path_pool(geo.region, geo.clearance_m, geo.resolution, 8, 2.0, 5.0, 8, cfg.seed)
    np.testing.assert_array_equal(verts, local + np.asarray(geo.origin, np.float32))
    np.testing.assert_array_equal(counts, local_counts)
    cached = guidance_paths(geo, cfg, "prm")
    np.testing.assert_array_equal(cached[0], verts)
    world = build_world(occ, cfg, paths=(verts, counts))
    np.testing.assert_array_equal(np.asarray(world.paths), verts)
    np.testing.assert_array_equal(np.asarray(world.path_lengths), counts)


def test_world_config_picks_the_prm_for_the_path_pool(tmp_path, monkeypatch):
    monkeypatch.setenv("AUTORL_NAV_CACHE", str(tmp_path))
    occ = empty_room(8.0, 6.0)
    cfg = WorldConfig(n_paths=8, path_min_m=2.0, path_max_m=5.0, max_path_vertices=8, path_planner="prm")
    world = build_world(occ, cfg)
    verts, counts = guidance_paths(map_geometry(occ, cfg.robot_radius), cfg, "prm")
    np.testing.assert_array_equal(np.asarray(world.paths), verts)
    np.testing.assert_array_equal(np.asarray(world.path_lengths), counts)
    with pytest.raises(ValueError, match="WorldConfig.path_planner"):
        WorldConfig(path_planner="rrt")
