"""ROS map_server maps (YAML + PGM/PNG) loaded into binary occupancy grids, NumPy only, before jit.

The pixel semantics follow ROS 1 map_server's image_loader.cpp (noetic) exactly, including its one
documented quirk: in trinary mode the alpha channel is averaged in with the colour channels.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import yaml
from PIL import Image

MODES = ("trinary", "scale", "raw")
_NUMERIC_FIELDS = ("resolution", "occupied_thresh", "free_thresh")
# The largest map accepted [cells]: 3.4 times the largest bundled map (utexas_gdc_1, 1857 x 1255 = 2.33 M cells), e.g.
# 2828 x 2828 cells (141 m square at 5 cm). Building a world takes about 0.3 kB per cell of a mostly unknown map
# (utexas_gdc_1: 0.64 GB, 6 s) and 0.7 kB per free cell (a 2000 x 2000 empty room: 2.9 GB, 45 s), so up to 6 GB here.
MAX_MAP_CELLS = 8_000_000
# The largest |x|, |y| of a map's origin [m]: beyond any Earth frame (UTM northing < 1e7 m, ECEF < 6.4e6 m). The
# simulator works in map-local coordinates (the origin at (0, 0)), so the origin's size costs no float32 precision.
MAX_ORIGIN_M = 1e8


class MapError(ValueError):
    """A map file is missing or malformed; the message names the file and the problem."""


@dataclass(frozen=True, eq=False)
class OccupancyMap:
    """A binary occupancy grid: occupied[iy, ix], row 0 at the bottom (lowest y), unknown cells counted as occupied."""

    occupied: np.ndarray  # (H, W) bool, read-only
    resolution: float  # [m / cell]
    origin: tuple[float, float, float]  # (x, y, yaw) of the lower-left corner of cell (0, 0) [m, m, rad]
    name: str  # map name or YAML path

    def __post_init__(self) -> None:
        """Check the fields and freeze a private copy of the grid."""
        cells = int(np.prod(np.shape(self.occupied)))
        if cells > MAX_MAP_CELLS:
            raise ValueError(f"{self.name}: the map has {cells:,} cells {np.shape(self.occupied)}, over the limit of "
                             f"{MAX_MAP_CELLS:,} cells (autorl_nav.sim.maps.MAX_MAP_CELLS)")
        occupied = np.array(self.occupied, dtype=bool)
        if occupied.ndim != 2 or 0 in occupied.shape:
            raise ValueError(f"occupied must be a non-empty (H, W) array, got shape {occupied.shape}")
        occupied.setflags(write=False)
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise ValueError(f"resolution must be a finite number > 0, got {self.resolution!r}")
        origin = tuple(float(v) for v in self.origin)
        if len(origin) != 3:
            raise ValueError(f"origin must be (x, y, yaw), got {self.origin!r}")
        if problem := origin_problem(origin):
            raise ValueError(f"{self.name}: origin {problem}")
        object.__setattr__(self, "occupied", occupied)
        object.__setattr__(self, "resolution", float(self.resolution))
        object.__setattr__(self, "origin", origin)

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) [cells]."""
        return self.occupied.shape

    @property
    def height_m(self) -> float:
        """Extent along y [m]."""
        return self.occupied.shape[0] * self.resolution

    @property
    def width_m(self) -> float:
        """Extent along x [m]."""
        return self.occupied.shape[1] * self.resolution


def origin_problem(origin: tuple[float, float, float]) -> str | None:
    """What is wrong with a map origin (x, y, yaw) [m, m, rad], or None: it must be finite, |x|, |y| <= MAX_ORIGIN_M."""
    if not all(math.isfinite(v) for v in origin):
        return f"must be finite, got {list(origin)}"
    if max(abs(origin[0]), abs(origin[1])) > MAX_ORIGIN_M:
        return f"must have |x|, |y| <= {MAX_ORIGIN_M:g} m, got {list(origin)}"
    return None


def occupancy_from_image(
    pixels: np.ndarray,
    negate: bool,
    occupied_thresh: float,
    free_thresh: float,
    mode: str = "trinary",
) -> np.ndarray:
    """(H, W) or (H, W, C) uint8 pixels (C: grey, grey+alpha, RGB, RGBA) -> (H, W) int16 map_server values, rows unchanged."""
    # 100 occupied, 0 free, -1 unknown, 1..99 in between (scale); raw: the pixel mean 0..255.
    # int16 rather than ROS's int8 so raw means above 127 are not wrapped to negative numbers.
    # map_server takes "alpha" from the last byte even of RGB pixels (the blue channel); here only RGBA has alpha.
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if not 0.0 <= free_thresh < occupied_thresh <= 1.0:
        raise ValueError(f"need 0 <= free_thresh < occupied_thresh <= 1, got {free_thresh!r}, {occupied_thresh!r}")
    px = np.asarray(pixels)
    if px.dtype != np.uint8:
        raise ValueError(f"pixels must be uint8, got {px.dtype}")
    if px.ndim == 3 and px.shape[2] == 1:
        px = px[..., 0]
    if px.ndim == 3 and px.shape[2] == 2:  # SDL_image expands grey+alpha to RGBA
        px = px[..., [0, 0, 0, 1]]
    if px.ndim == 2:
        mean = px.astype(np.float64)
        alpha_zero = np.zeros(px.shape, dtype=bool)
    elif px.ndim == 3 and px.shape[2] in (3, 4):
        has_alpha = px.shape[2] == 4
        n_avg = px.shape[2] - 1 if (has_alpha and mode != "trinary") else px.shape[2]
        mean = px[..., :n_avg].sum(axis=-1, dtype=np.int64) / float(n_avg)
        alpha_zero = px[..., 3] == 0 if has_alpha else np.zeros(px.shape[:2], dtype=bool)
    else:
        raise ValueError(f"pixels must be (H, W) or (H, W, C) with C in 1..4, got shape {px.shape}")
    if negate:
        mean = 255.0 - mean
    if mode == "raw":
        return mean.astype(np.int16)  # C's double -> unsigned char conversion truncates
    occ = (255.0 - mean) / 255.0
    scaled = (1.0 + 98.0 * (occ - free_thresh) / (occupied_thresh - free_thresh)).astype(np.int16)
    between = np.full(occ.shape, -1, np.int16) if mode == "trinary" else np.where(alpha_zero, -1, scaled)
    return np.where(occ > occupied_thresh, 100, np.where(occ < free_thresh, 0, between)).astype(np.int16)


def _free_from_values(values: np.ndarray, free_thresh: float, mode: str) -> np.ndarray:
    """(H, W) map_server values -> (H, W) bool free mask; unknown and in-between values are not free."""
    if mode == "raw":
        return values / 100.0 < free_thresh
    return values == 0


def bundled_map_names() -> list[str]:
    """Sorted names (YAML stems) of the maps shipped in autorl_nav/maps."""
    root = resources.files("autorl_nav.maps")
    return sorted(entry.name[: -len(".yaml")] for entry in root.iterdir() if entry.name.endswith(".yaml"))


def load_map(name_or_path: str | os.PathLike) -> OccupancyMap:
    """A bundled map name, or a path to any ROS map_server YAML -> OccupancyMap (unknown counted as occupied)."""
    if isinstance(name_or_path, str) and name_or_path in bundled_map_names():
        with resources.as_file(resources.files("autorl_nav.maps")) as root:
            return _load_yaml_map(Path(root) / f"{name_or_path}.yaml", name_or_path)
    text = os.fspath(name_or_path)
    path = Path(text)
    if not path.exists():
        looks_like_name = isinstance(name_or_path, str) and "/" not in text and os.sep not in text
        if looks_like_name and path.suffix not in (".yaml", ".yml"):
            names = ", ".join(bundled_map_names())
            raise MapError(f"{text}: unknown map name and no such file; bundled maps are: {names}")
        raise MapError(f"{text}: map YAML file not found")
    return _load_yaml_map(path, text)


def _load_yaml_map(yaml_path: Path, name: str) -> OccupancyMap:
    """One YAML file -> OccupancyMap, rows flipped so row 0 is the bottom of the image."""
    meta = _read_yaml(yaml_path)
    image_path = Path(meta["image"])
    if not image_path.is_absolute():
        image_path = yaml_path.parent / image_path
    pixels = _read_image(image_path, yaml_path)
    values = occupancy_from_image(pixels, meta["negate"], meta["occupied_thresh"], meta["free_thresh"], meta["mode"])
    free = _free_from_values(values, meta["free_thresh"], meta["mode"])
    if not free.any():
        raise MapError(f"{yaml_path}: image {image_path} has no free cell (mode {meta['mode']}, negate {meta['negate']})")
    return OccupancyMap(occupied=~free[::-1], resolution=meta["resolution"], origin=meta["origin"], name=name)


def _read_yaml(path: Path) -> dict:
    """Parse and check a map_server YAML -> dict with image, resolution, origin, negate, thresholds, mode."""
    if not path.is_file():
        raise MapError(f"{path}: map YAML file not found (or not a file)")
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise MapError(f"{path}: not a readable YAML file: {err}") from err
    if not isinstance(doc, dict):
        raise MapError(f"{path}: expected a YAML mapping of map fields, got {type(doc).__name__}")
    for key in ("image", *_NUMERIC_FIELDS, "origin", "negate"):
        if key not in doc:
            raise MapError(f"{path}: missing required field '{key}'")
    meta = {key: _number(path, key, doc[key]) for key in _NUMERIC_FIELDS}
    if not isinstance(doc["image"], str) or not doc["image"].strip():
        raise MapError(f"{path}: field 'image' must be a non-empty file name, got {doc['image']!r}")
    meta["image"] = doc["image"].strip()
    origin = doc["origin"]
    if not isinstance(origin, (list, tuple)) or len(origin) != 3:
        raise MapError(f"{path}: field 'origin' must be a list of 3 numbers [x, y, yaw], got {origin!r}")
    meta["origin"] = tuple(_number(path, "origin", v) for v in origin)
    if problem := origin_problem(meta["origin"]):
        raise MapError(f"{path}: field 'origin' {problem}")
    if doc["negate"] not in (0, 1) or isinstance(doc["negate"], float):
        raise MapError(f"{path}: field 'negate' must be 0 or 1, got {doc['negate']!r}")
    meta["negate"] = bool(doc["negate"])
    meta["mode"] = doc.get("mode", "trinary")
    if meta["mode"] not in MODES:
        raise MapError(f"{path}: field 'mode' must be one of {', '.join(MODES)}, got {meta['mode']!r}")
    if meta["resolution"] <= 0:
        raise MapError(f"{path}: field 'resolution' must be > 0, got {meta['resolution']!r}")
    for key in ("occupied_thresh", "free_thresh"):
        if not 0.0 <= meta[key] <= 1.0:
            raise MapError(f"{path}: field '{key}' must be in [0, 1], got {meta[key]!r}")
    if not meta["free_thresh"] < meta["occupied_thresh"]:
        raise MapError(f"{path}: free_thresh ({meta['free_thresh']}) must be < occupied_thresh ({meta['occupied_thresh']})")
    return meta


def _number(path: Path, key: str, value: object) -> float:
    """A finite YAML number (or numeric string, as yaml-cpp accepts '5e-2') -> float, else MapError."""
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise MapError(f"{path}: field '{key}' must be a number, got {value!r}")
    try:
        number = float(value)
    except ValueError:
        raise MapError(f"{path}: field '{key}' must be a number, got {value!r}") from None
    if not math.isfinite(number):
        raise MapError(f"{path}: field '{key}' must be finite, got {value!r}")
    return number


def _read_image(image_path: Path, yaml_path: Path) -> np.ndarray:
    """Decode a PGM/PNG (or other PIL-readable) image -> (H, W) or (H, W, 3|4) uint8 pixels, top row first."""
    if not image_path.is_file():
        raise MapError(f"{yaml_path}: image file {image_path} not found")
    try:
        with Image.open(image_path) as image:  # reads the header only: check the size before decoding
            width, height = image.size
            if width * height > MAX_MAP_CELLS:
                raise MapError(f"{yaml_path}: image file {image_path} is {width} x {height} px = {width * height:,} "
                               f"cells, over the limit of {MAX_MAP_CELLS:,} cells (autorl_nav.sim.maps.MAX_MAP_CELLS);"
                               " crop it to the mapped area (moving 'origin' along) or use a coarser resolution")
            image.load()
            return _to_uint8(image)
    except MapError:
        raise
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as err:
        raise MapError(f"{yaml_path}: image file {image_path} cannot be decoded as an image: {err}") from err


def _to_uint8(image: Image.Image) -> np.ndarray:
    """A PIL image in any mode -> uint8 pixels the way SDL_image would hand them to map_server."""
    mode = image.mode
    if mode in ("L", "RGB", "RGBA"):
        return np.asarray(image, dtype=np.uint8)
    if mode == "1":
        return np.asarray(image.convert("L"), dtype=np.uint8)
    if mode in ("LA", "La", "PA", "RGBa"):  # grey+alpha becomes RGBA, as in SDL_image
        return np.asarray(image.convert("RGBA"), dtype=np.uint8)
    if mode == "P":  # palette -> its colours (map_server would average palette indices)
        return np.asarray(image.convert("RGBA" if "transparency" in image.info else "RGB"), dtype=np.uint8)
    if mode.startswith("I;16") or mode == "I":  # 16-bit grey keeps its high byte, as libpng's strip_16
        wide = np.clip(np.asarray(image).astype(np.int64), 0, 65535)
        return (wide >> 8).astype(np.uint8)
    if mode in ("CMYK", "YCbCr", "LAB", "HSV", "RGBX"):
        return np.asarray(image.convert("RGB"), dtype=np.uint8)
    raise ValueError(f"unsupported image mode {mode!r}")


def save_map(m: OccupancyMap, yaml_path: str | os.PathLike) -> Path:
    """Write m as a ROS map_server pair: <name>.pgm (occupied 0, free 254) and the YAML beside it."""
    yaml_path = Path(yaml_path)
    yaml_path.parent.mkdir(parents=True, exist_ok=True)
    image = yaml_path.with_suffix(".pgm")
    Image.fromarray(np.where(m.occupied[::-1], 0, 254).astype(np.uint8)).save(image)
    yaml_path.write_text(f"image: {image.name}\nresolution: {m.resolution}\norigin: {list(m.origin)}\n"
                         "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    return yaml_path
