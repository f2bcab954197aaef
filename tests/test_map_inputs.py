"""Maps that are too small, too far from the origin, or too large: clean errors (exit 2) or the same episodes."""

import dataclasses
import functools

import jax
import numpy as np
import pytest
from PIL import Image

from autorl_nav.cli import main
from autorl_nav.env.config import eval_params, make_config, make_params
from autorl_nav.env.env import NavEnv
from autorl_nav.eval.rollout import rollout
from autorl_nav.policies.scripted import straight_to_goal
from autorl_nav.sim import maps
from autorl_nav.sim.grid import WorldConfig, build_world
from autorl_nav.sim.maps import MapError, OccupancyMap, load_map, save_map
from autorl_nav.sim.procedural import empty_room

UTM = (500000.0, 4000000.0, 0.0)


def _yaml(tmp_path, name: str, resolution: float, origin: str, size: tuple[int, int] = (40, 40)) -> str:
    """A closed room of size (W, H) px written as name.pgm + name.yaml; returns the YAML path."""
    w, h = size
    img = np.zeros((h, w), np.uint8)
    img[1:-1, 1:-1] = 254
    Image.fromarray(img).save(tmp_path / f"{name}.pgm")
    path = tmp_path / f"{name}.yaml"
    path.write_text(f"image: {name}.pgm\nresolution: {resolution}\norigin: {origin}\nnegate: 0\n"
                    "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    return str(path)


# --- too small -------------------------------------------------------------------------------------------------

@pytest.fixture
def small_room(tmp_path):
    """A 3 x 3 m room as a map file."""
    return str(save_map(empty_room(3.0, 3.0), tmp_path / "small_room.yaml"))


@pytest.mark.parametrize("cmd", [
    ["render", "--out", "{tmp}/frame.png"],
    ["train", "--steps", "8", "--seeds", "1", "--n-envs", "1", "--out", "{tmp}/run"],
    ["search", "--out", "{tmp}/search"],
    ["evaluate", "--policies", "apf", "--episodes", "2", "--out", "{tmp}/eval"],
])
def test_too_small_room_is_a_clean_error_in_every_command(cmd, small_room, tmp_path, capsys):
    args = [a.format(tmp=tmp_path) for a in cmd]
    assert main(args[:1] + ["--map", small_room] + args[1:]) == 2
    err = capsys.readouterr().err
    line = next(x for x in err.splitlines() if x.startswith("autorl-nav: error: "))  # warnings may come first
    assert "small_room" in line and "5-20 m apart" in line and "Traceback" not in err, err
    assert not (tmp_path / "frame.png").exists()


def test_huge_resolution_is_a_clean_error(tmp_path, capsys):
    path = _yaml(tmp_path, "coarse", 1e9, "[0.0, 0.0, 0.0]", (12, 12))
    assert main(["render", "--map", path, "--out", str(tmp_path / "f.png")]) == 2
    err = capsys.readouterr().err
    assert "coarse.yaml" in err and "5-20 m apart" in err, err


def test_too_small_error_comes_before_the_heavy_precomputation(monkeypatch):
    import autorl_nav.sim.grid as grid

    monkeypatch.setattr(grid, "_cached", lambda *a: pytest.fail("precomputed fields built or read"))
    with pytest.raises(MapError, match="empty_room_3x3.*no start-goal pair 5-20 m apart"):
        build_world(empty_room(3.0, 3.0))


# --- far from the origin -------------------------------------------------------------------------------------

@functools.cache
def _runner(steps: int = 120):
    """jit(world, keys (n,)) -> (scenarios, trajectory) of straight-to-goal on P2P episodes."""
    cfg = make_config("p2p")
    env, params = NavEnv(cfg), eval_params(make_params("p2p"))

    def one(world, key):
        scn = env.sample_scenario(key, params, world)
        return scn, rollout(env, straight_to_goal(cfg), params, world, scn, key, steps)

    return jax.jit(jax.vmap(one, in_axes=(None, 0)))


def _episodes(occ: OccupancyMap, n: int = 4):
    """(world, trajectory) of straight-to-goal on n P2P episodes of a fixed seed."""
    world = build_world(occ, WorldConfig(path_min_m=5.0, path_max_m=10.0, n_paths=8))
    _, traj = _runner()(world, jax.random.split(jax.random.key(3), n))
    return world, jax.tree.map(np.asarray, traj)


def test_utm_origin_gives_the_same_episodes_as_origin_zero():
    room = empty_room(10.0, 10.0)
    w0, t0 = _episodes(room)
    w1, t1 = _episodes(dataclasses.replace(room, origin=UTM))
    assert t0.success.all()  # straight to the goal always succeeds in an empty room
    np.testing.assert_array_equal(t1.success, t0.success)
    np.testing.assert_array_equal(t1.length, t0.length)
    rel0 = t0.poses[..., :2].astype(np.float64) - np.asarray(w0.origin, np.float64)  # relative to the grid corner
    rel1 = t1.poses[..., :2].astype(np.float64) - np.asarray(w1.origin, np.float64)
    np.testing.assert_allclose(rel1, rel0, atol=1e-4)


def test_map_geometry_keeps_the_real_origin_as_float64_metadata(tmp_path):
    from autorl_nav.sim.grid import map_geometry

    occ = load_map(_yaml(tmp_path, "utm", 0.05, "[500000.123, 4000000.456, 0.5]"))
    geo = map_geometry(occ, 0.15)
    assert geo.map_origin == (500000.123, 4000000.456, 0.5)
    assert max(abs(v) for v in geo.origin) <= 0.05  # the simulator's frame is map-local


@pytest.mark.parametrize("origin", ["[1e300, 0.0, 0.0]", "[0.0, -1.0e+300, 0.0]", "[nan, 0.0, 0.0]",
                                    "[.inf, 0.0, 0.0]", "[0.0, 0.0, .nan]"])
def test_absurd_or_non_finite_origins_are_refused(origin, tmp_path, capsys):
    path = _yaml(tmp_path, "far", 0.05, origin)
    with pytest.raises(MapError, match=r"far\.yaml.*'origin'"):
        load_map(path)
    assert main(["render", "--map", path, "--out", str(tmp_path / "f.png")]) == 2
    assert "'origin'" in capsys.readouterr().err


@pytest.mark.parametrize("origin", [(1e300, 0.0, 0.0), (float("nan"), 0.0, 0.0), (0.0, 0.0, float("inf"))])
def test_occupancy_map_refuses_absurd_origins(origin):
    with pytest.raises(ValueError, match="origin"):
        OccupancyMap(occupied=np.zeros((4, 4), bool), resolution=0.05, origin=origin, name="x")


# --- too large -----------------------------------------------------------------------------------------------

def test_bundled_maps_are_well_below_the_size_limit():
    biggest = max(np.prod(load_map(name).shape) for name in maps.bundled_map_names())
    assert 3 * biggest < maps.MAX_MAP_CELLS


@pytest.mark.parametrize("ext", ["png", "pgm"])
def test_oversized_image_is_refused_from_its_header(ext, tmp_path, monkeypatch):
    side = int(np.ceil(np.sqrt(maps.MAX_MAP_CELLS))) + 1
    Image.new("L", (side, side - 1), 254).save(tmp_path / f"big.{ext}")
    (tmp_path / "big.yaml").write_text(f"image: big.{ext}\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
                                       "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    monkeypatch.setattr(Image.Image, "load", lambda self: pytest.fail("the image was decoded"))
    with pytest.raises(MapError, match=rf"big\.yaml.*big\.{ext}.*{side} x {side - 1} px.*{maps.MAX_MAP_CELLS:,}"):
        load_map(tmp_path / "big.yaml")


def test_oversized_image_exits_2_in_the_cli(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(maps, "MAX_MAP_CELLS", 1000)
    path = _yaml(tmp_path, "wide", 0.05, "[0.0, 0.0, 0.0]", (50, 40))
    assert main(["render", "--map", path, "--out", str(tmp_path / "f.png")]) == 2
    err = capsys.readouterr().err
    assert "wide.pgm" in err and "50 x 40 px" in err and "1,000" in err, err


def test_oversized_occupancy_map_is_refused(monkeypatch):
    monkeypatch.setattr(maps, "MAX_MAP_CELLS", 1000)
    with pytest.raises(ValueError, match="2,000 cells.*1,000"):
        OccupancyMap(occupied=np.zeros((40, 50), bool), resolution=0.05, origin=(0, 0, 0), name="x")
