"""Tests for autorl_nav.sim.maps: bundled maps, ROS map_server pixel semantics, row flip, bad input."""

import math
import re

import numpy as np
import pytest
from PIL import Image

from autorl_nav.sim.maps import MapError, OccupancyMap, bundled_map_names, load_map, occupancy_from_image

BUNDLED = {  # name -> (H, W) [cells], origin from the YAML
    "train_gdc3_wing": ((400, 550), (-26.450000000000003, 17.85, 0.0)),
    "willow_garage": ((945, 1165), (0.0, 0.0, 0.0)),
    "utexas_gdc_1": ((1255, 1857), (-60.45, -23.4, 0.0)),
    "radish_aces": ((1134, 1129), (0.0, 0.0, 0.0)),
    "radish_intel": ((848, 888), (0.0, 0.0, 0.0)),
}
OCC_TH, FREE_TH = 0.65, 0.196


def write_map(folder, pixels, name="map", ext="pgm", mode=None, negate=0, occ=OCC_TH, free=FREE_TH, **fields):
    """Write pixels (uint8 array or PIL image) and a map_server YAML into folder -> the YAML path."""
    image = pixels if isinstance(pixels, Image.Image) else Image.fromarray(np.asarray(pixels, dtype=np.uint8))
    image.save(folder / f"{name}.{ext}")
    meta = {"image": f"{name}.{ext}", "resolution": 0.05, "origin": "[1.0, 2.0, 0.5]", "negate": negate,
            "occupied_thresh": occ, "free_thresh": free}
    if mode is not None:
        meta["mode"] = mode
    meta.update(fields)
    lines = [f"{key}: {value}" for key, value in meta.items() if value is not None]
    path = folder / f"{name}.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


def ros_value(channels, negate, occ_th, free_th, mode):
    """Direct scalar reimplementation of image_loader.cpp for one pixel: channel values -> map value."""
    n = len(channels)
    has_alpha = n == 4
    n_avg = n - 1 if (has_alpha and mode != "trinary") else n
    mean = sum(channels[:n_avg]) / n_avg
    alpha = channels[-1] if has_alpha else 255
    if negate:
        mean = 255 - mean
    if mode == "raw":
        return int(mean)
    occ = (255 - mean) / 255.0
    if occ > occ_th:
        return 100
    if occ < free_th:
        return 0
    if mode == "trinary" or alpha == 0:
        return -1
    return int(1 + 98 * (occ - free_th) / (occ_th - free_th))


# ---------------------------------------------------------------- bundled maps


def test_bundled_names():
    assert set(bundled_map_names()) == set(BUNDLED)


@pytest.mark.parametrize("name", sorted(BUNDLED))
def test_bundled_map_loads(name):
    m = load_map(name)
    shape, origin = BUNDLED[name]
    assert isinstance(m, OccupancyMap) and m.name == name
    assert m.occupied.dtype == bool and m.shape == shape
    assert m.resolution == 0.05 and m.origin == origin
    assert math.isclose(m.width_m, shape[1] * 0.05) and math.isclose(m.height_m, shape[0] * 0.05)
    assert 0.1 < 1.0 - m.occupied.mean() < 0.7
    assert not m.occupied.flags.writeable


def test_bundled_map_by_path_matches_name():
    from importlib import resources

    with resources.as_file(resources.files("autorl_nav.maps") / "radish_intel.yaml") as path:
        by_path = load_map(path)
    assert np.array_equal(by_path.occupied, load_map("radish_intel").occupied)
    assert by_path.name == str(path)


# ---------------------------------------------------------------- geometry and semantics


def test_top_row_pixel_lands_in_last_row(tmp_path):
    pixels = np.full((3, 4), 254, np.uint8)
    pixels[0, 1] = 0  # top row of the image, second column
    m = load_map(write_map(tmp_path, pixels))
    expected = np.zeros((3, 4), bool)
    expected[2, 1] = True
    assert np.array_equal(m.occupied, expected)
    assert m.origin == (1.0, 2.0, 0.5) and m.resolution == 0.05 and m.shape == (3, 4)


@pytest.mark.parametrize("mode", ["trinary", "scale", "raw"])
@pytest.mark.parametrize("negate", [False, True])
def test_grey_gradient_matches_reference(mode, negate):
    pixels = np.arange(256, dtype=np.uint8).reshape(16, 16)
    got = occupancy_from_image(pixels, negate, OCC_TH, FREE_TH, mode)
    want = [ros_value([int(p)], negate, OCC_TH, FREE_TH, mode) for p in pixels.ravel()]
    assert got.shape == (16, 16) and np.array_equal(got.ravel(), want)


@pytest.mark.parametrize("mode", ["trinary", "scale", "raw"])
@pytest.mark.parametrize("channels", [3, 4])
def test_colour_pixels_match_reference(mode, channels):
    rng = np.random.default_rng(0)
    pixels = rng.integers(0, 256, size=(8, 8, channels), dtype=np.uint8)
    pixels[0, 0] = [120, 121, 122, 0][:channels]  # in-between grey, transparent when RGBA
    for negate in (False, True):
        got = occupancy_from_image(pixels, negate, OCC_TH, FREE_TH, mode)
        want = [ros_value([int(v) for v in p], negate, OCC_TH, FREE_TH, mode) for p in pixels.reshape(-1, channels)]
        assert np.array_equal(got.ravel(), want)


def test_threshold_edges_are_strict():
    occ_th, free_th = (255 - 100) / 255, (255 - 200) / 255  # exactly the occupancy of pixels 100 and 200
    pixels = np.array([[99, 100, 150, 200, 201]], np.uint8)
    assert occupancy_from_image(pixels, False, occ_th, free_th, "trinary").tolist() == [[100, -1, -1, -1, 0]]
    assert occupancy_from_image(pixels, False, occ_th, free_th, "scale").tolist() == [[100, 99, 50, 1, 0]]
    negated = 255 - pixels
    assert occupancy_from_image(negated, True, occ_th, free_th, "trinary").tolist() == [[100, -1, -1, -1, 0]]


def test_trinary_averages_alpha_like_ros():
    rgba = np.array([[[255, 255, 255, 255], [255, 255, 255, 0], [0, 0, 0, 255]]], np.uint8)
    assert occupancy_from_image(rgba, False, OCC_TH, FREE_TH, "trinary").tolist() == [[0, -1, 100]]
    assert occupancy_from_image(rgba, False, OCC_TH, FREE_TH, "scale").tolist() == [[0, 0, 100]]
    grey_alpha = np.array([[[128, 0], [128, 255]]], np.uint8)  # expanded to RGBA, as SDL_image does
    assert occupancy_from_image(grey_alpha, False, OCC_TH, FREE_TH, "scale").tolist() == [[-1, 66]]


def test_raw_mode_keeps_values_above_127_and_uses_free_thresh(tmp_path):
    pixels = np.array([[0, 19, 20, 200, 255]], np.uint8)
    assert occupancy_from_image(pixels, False, OCC_TH, FREE_TH, "raw").tolist() == [[0, 19, 20, 200, 255]]
    m = load_map(write_map(tmp_path, pixels, mode="raw"))
    assert m.occupied.tolist() == [[False, False, True, True, True]]  # value / 100 < 0.196 is free


def test_scale_mode_in_between_cells_are_obstacles(tmp_path):
    pixels = np.array([[254, 150, 0]], np.uint8)
    assert load_map(write_map(tmp_path, pixels, mode="scale")).occupied.tolist() == [[False, True, True]]


def test_negate_swaps_free_and_occupied(tmp_path):
    pixels = np.array([[0, 255, 128]], np.uint8)
    assert load_map(write_map(tmp_path, pixels, negate=1)).occupied.tolist() == [[False, True, True]]


@pytest.mark.parametrize("pil_mode", ["L", "LA", "RGB", "RGBA", "P", "1", "I;16"])
def test_png_modes_decode_like_grey(tmp_path, pil_mode):
    grey = np.array([[0, 254, 255, 0], [255, 0, 254, 255]], np.uint8)
    if pil_mode == "I;16":
        image = Image.fromarray(grey.astype(np.uint16) * 257)
    else:
        image = Image.fromarray(grey).convert(pil_mode, dither=Image.Dither.NONE)
    assert image.mode == pil_mode
    m = load_map(write_map(tmp_path, image, ext="png"))
    assert np.array_equal(m.occupied, (grey == 0)[::-1])


def test_pgm_ascii_and_16_bit(tmp_path):
    (tmp_path / "a.pgm").write_bytes(b"P2\n3 1\n255\n0 254 128\n")
    (tmp_path / "b.pgm").write_bytes(b"P5\n3 1\n65535\n" + np.array([0, 65535, 32896], ">u2").tobytes())
    for name in ("a", "b"):
        meta = f"image: {name}.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
        (tmp_path / f"{name}.yaml").write_text(meta)
        assert load_map(tmp_path / f"{name}.yaml").occupied.tolist() == [[True, False, True]]


# ---------------------------------------------------------------- bad input


def expect_error(path, problem):
    """pytest.raises(MapError) whose message names path and then the problem (a regex)."""
    return pytest.raises(MapError, match=re.escape(str(path)) + ".*" + problem)


def test_missing_yaml(tmp_path):
    with expect_error(tmp_path / "nope.yaml", "not found"):
        load_map(tmp_path / "nope.yaml")


@pytest.mark.parametrize("text, problem", [("image: [unclosed\n", "YAML"), ("- a\n- b\n", "mapping"), ("", "mapping")])
def test_yaml_not_a_map(tmp_path, text, problem):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with expect_error(path, problem):
        load_map(path)


@pytest.mark.parametrize("field", ["image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh"])
def test_missing_field(tmp_path, field):
    path = write_map(tmp_path, np.full((2, 2), 254), **{field: None})
    with expect_error(path, f"missing.*'{field}'"):
        load_map(path)


@pytest.mark.parametrize("field, value, problem", [
    ("resolution", "abc", "'resolution' must be a number"),
    ("resolution", "0", "'resolution' must be > 0"),
    ("resolution", "-0.05", "'resolution' must be > 0"),
    ("origin", "[1.0, 2.0]", "'origin' must be a list of 3"),
    ("origin", "here", "'origin' must be a list of 3"),
    ("origin", "[1.0, x, 0.0]", "'origin' must be a number"),
    ("negate", "2", "'negate' must be 0 or 1"),
    ("image", "5", "'image' must be a non-empty"),
    ("occupied_thresh", "[0.6]", "'occupied_thresh' must be a number"),
    ("occupied_thresh", "1.5", r"'occupied_thresh' must be in \[0, 1\]"),
    ("free_thresh", "-0.1", r"'free_thresh' must be in \[0, 1\]"),
    ("free_thresh", "0.65", "free_thresh .* must be < occupied_thresh"),
    ("mode", "binary", "'mode' must be one of trinary, scale, raw"),
])
def test_bad_field(tmp_path, field, value, problem):
    path = write_map(tmp_path, np.full((2, 2), 254), **{field: value})
    with expect_error(path, problem):
        load_map(path)


def test_numeric_strings_are_accepted_like_yaml_cpp(tmp_path):
    assert load_map(write_map(tmp_path, np.full((2, 2), 254), resolution="5e-2")).resolution == 0.05


def test_missing_image(tmp_path):
    path = write_map(tmp_path, np.full((2, 2), 254))
    (tmp_path / "map.pgm").unlink()
    with expect_error(path, "image file .*map.pgm not found"):
        load_map(path)


def test_undecodable_image(tmp_path):
    path = write_map(tmp_path, np.full((2, 2), 254))
    (tmp_path / "map.pgm").write_bytes(b"this is not an image")
    with expect_error(path, "cannot be decoded as an image"):
        load_map(path)


def test_no_free_cell(tmp_path):
    path = write_map(tmp_path, np.zeros((2, 2)))
    with expect_error(path, "no free cell"):
        load_map(path)


def test_unknown_bundled_name_lists_the_names():
    with pytest.raises(MapError, match="no_such_map.*unknown map.*willow_garage") as info:
        load_map("no_such_map")
    assert all(name in str(info.value) for name in BUNDLED)
    assert isinstance(info.value, ValueError)
