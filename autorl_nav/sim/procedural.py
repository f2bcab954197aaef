"""Procedural office floors (corridors, rows of rooms with doors, furniture) as OccupancyMaps, NumPy only.

Layout, in cells, along the long axis x (the grid is transposed at the end when height_m > width_m):
bands along y of [room row | corridor | room row] repeated k times (one row of rooms beside a single
corridor when the floor is too shallow), walls between bands, and, when k >= 2, a connector corridor
across the inner room rows joining all corridors. Each room row is split into rooms by walls; every
room gets one door onto its corridor. Free space is connected by construction: rooms open onto
corridors, corridors meet the connector, and furniture blocks keep a gap (at least the door width)
from each other, from the door's approach and from every wall they do not touch, touching at most
two adjacent walls, so no block closes off a pocket.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from autorl_nav.sim.maps import OccupancyMap

_MAX_TRIES = 30  # placement attempts per furniture block
_LONG_SIDE_M = (0.8, 2.0)  # furniture long side range [m]
_SHORT_SIDE_M = (0.4, 1.0)  # furniture short side range [m]


class _Rect(NamedTuple):
    """A half-open cell rectangle [x0, x1) x [y0, y1) [cells]."""

    x0: int
    y0: int
    x1: int
    y1: int


def generate_office(
    width_m: float = 30.0,
    height_m: float = 20.0,
    seed: int = 0,
    resolution: float = 0.05,
    *,
    corridor_width_m: float = 2.0,
    min_room_m: float = 3.0,
    door_width_m: float = 1.0,
    wall_thickness_m: float = 0.15,
    furniture_per_room: tuple[int, int] = (0, 3),
) -> OccupancyMap:
    """An office floor of width_m x height_m [m] at resolution [m / cell], deterministic for a seed; origin (0, 0, 0)."""
    for arg, value in (("width_m", width_m), ("height_m", height_m), ("resolution", resolution),
                       ("corridor_width_m", corridor_width_m), ("min_room_m", min_room_m),
                       ("door_width_m", door_width_m), ("wall_thickness_m", wall_thickness_m)):
        _check_positive(arg, value)
    if min_room_m < door_width_m:
        raise ValueError(f"min_room_m ({min_room_m}) must be >= door_width_m ({door_width_m}) so every door fits")
    lo, hi = _check_furniture(furniture_per_room)
    nx, ny = _cells(width_m, resolution), _cells(height_m, resolution)
    transpose = ny > nx
    if transpose:
        nx, ny = ny, nx
    t, c = _cells(wall_thickness_m, resolution), _cells(corridor_width_m, resolution)
    mr, d = _cells(min_room_m, resolution), _cells(door_width_m, resolution)
    short_arg = "width_m" if transpose else "height_m"
    need = 3 * t + mr + c
    if ny < need:
        raise ValueError(f"{short_arg} ({width_m if transpose else height_m}) is too small: the short side needs at "
                         f"least {need * resolution:g} m (walls, one {min_room_m} m room row and a corridor)")

    rng = np.random.default_rng(seed)
    free = np.zeros((ny, nx), dtype=bool)
    bands = _bands(ny, t, c, mr, rng)
    corridors = [r for kind, r in bands if kind == "corridor"]
    for r in corridors:
        _carve(free, _Rect(t, r.y0, nx - t, r.y1))
    xc = None
    if len(corridors) >= 2:
        xc = int(rng.integers(2 * t + mr, nx - 2 * t - mr - c + 1))
        _carve(free, _Rect(xc, corridors[0].y0, xc + c, corridors[-1].y1))
    for i, (kind, band) in enumerate(bands):
        if kind != "room":
            continue
        inner = xc is not None and corridors[0].y1 <= band.y0 and band.y1 <= corridors[-1].y0
        segments = [(t, xc - t), (xc + c + t, nx - t)] if inner else [(t, nx - t)]
        corridor_above = i + 1 < len(bands) and bands[i + 1][0] == "corridor"
        for a, b in segments:
            for x0, x1 in _split(a, b, t, mr, rng):
                room = _Rect(x0, band.y0, x1, band.y1)
                _carve(free, room)
                keepout = _add_door(free, room, corridor_above, t, d, rng)
                count = int(rng.integers(lo, hi + 1))
                _furnish(free, room, keepout, count, d, resolution, rng)
    occupied = ~free
    if transpose:
        occupied = occupied.T
    name = f"office_{width_m:g}x{height_m:g}_seed{seed}"
    return OccupancyMap(occupied=occupied, resolution=resolution, origin=(0.0, 0.0, 0.0), name=name)


def empty_room(
    width_m: float = 10.0, height_m: float = 10.0, resolution: float = 0.05, wall_thickness_m: float = 0.15
) -> OccupancyMap:
    """A width_m x height_m [m] rectangle of free space closed by walls of wall_thickness_m [m]; origin (0, 0, 0)."""
    for arg, value in (("width_m", width_m), ("height_m", height_m), ("resolution", resolution),
                       ("wall_thickness_m", wall_thickness_m)):
        _check_positive(arg, value)
    t = _cells(wall_thickness_m, resolution)
    nx, ny = _cells(width_m, resolution), _cells(height_m, resolution)
    for arg, value, n in (("width_m", width_m, nx), ("height_m", height_m, ny)):
        if n < 2 * t + 1:
            raise ValueError(f"{arg} ({value}) is too small: it needs more than two walls, {2 * t * resolution:g} m")
    occupied = np.ones((ny, nx), dtype=bool)
    occupied[t:ny - t, t:nx - t] = False
    name = f"empty_room_{width_m:g}x{height_m:g}"
    return OccupancyMap(occupied=occupied, resolution=resolution, origin=(0.0, 0.0, 0.0), name=name)


def _check_positive(arg: str, value: float) -> None:
    """Raise ValueError naming arg unless value is a finite number > 0."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{arg} must be a finite number > 0, got {value!r}")


def _check_furniture(furniture_per_room: tuple[int, int]) -> tuple[int, int]:
    """(lo, hi) blocks per room, 0 <= lo <= hi integers, or ValueError naming furniture_per_room."""
    try:
        lo, hi = (int(v) for v in furniture_per_room)
        ok = all(int(v) == v for v in furniture_per_room) and 0 <= lo <= hi
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"furniture_per_room must be (lo, hi) integers with 0 <= lo <= hi, got {furniture_per_room!r}")
    return lo, hi


def _cells(meters: float, resolution: float) -> int:
    """A length [m] -> a whole number of cells, at least 1."""
    return max(1, int(round(meters / resolution)))


def _carve(free: np.ndarray, r: _Rect) -> None:
    """Mark the rectangle r free in the (ny, nx) grid, in place."""
    free[r.y0:r.y1, r.x0:r.x1] = True


def _split_excess(excess: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """excess cells -> (n,) random non-negative integers summing to excess."""
    parts = np.floor(rng.dirichlet(np.full(n, 2.0)) * excess).astype(int)
    parts[rng.integers(n)] += excess - parts.sum()
    return parts


def _bands(ny: int, t: int, c: int, mr: int, rng: np.random.Generator) -> list[tuple[str, _Rect]]:
    """Bottom-to-top ('room' | 'corridor', y-extent) bands filling the interior, walls of t cells between them."""
    inner = ny - 2 * t
    k_max = (inner + t) // (2 * mr + c + 3 * t)
    if k_max == 0:
        kinds = ["room", "corridor"] if rng.random() < 0.5 else ["corridor", "room"]
    else:
        depth = [(inner - (3 * k - 1) * t - k * c) / (2 * k) for k in range(1, k_max + 1)]
        k_lo = next((k for k, dk in enumerate(depth, start=1) if dk <= 3 * mr), k_max)
        kinds = ["room", "corridor", "room"] * int(rng.integers(k_lo, k_max + 1))
    n_rooms, n_corr = kinds.count("room"), kinds.count("corridor")
    extra = iter(_split_excess(inner - (len(kinds) - 1) * t - n_corr * c - n_rooms * mr, n_rooms, rng))
    bands, y = [], t
    for kind in kinds:
        h = c if kind == "corridor" else mr + int(next(extra))
        bands.append((kind, _Rect(0, y, 0, y + h)))
        y += h + t
    return bands


def _split(a: int, b: int, t: int, mr: int, rng: np.random.Generator) -> list[tuple[int, int]]:
    """Split [a, b) into rooms [x0, x1) at least mr cells wide (most at most 2 mr) with walls of t cells between."""
    length = b - a
    n_hi = max(1, (length + t) // (mr + t))
    n_lo = min(n_hi, max(1, math.ceil((length + t) / (2 * mr + t))))
    n = int(rng.integers(n_lo, n_hi + 1))
    widths = mr + _split_excess(length - n * mr - (n - 1) * t, n, rng)
    rooms, x = [], a
    for w in widths:
        rooms.append((x, x + int(w)))
        x += int(w) + t
    return rooms


def _add_door(free: np.ndarray, room: _Rect, corridor_above: bool, t: int, d: int, rng: np.random.Generator) -> _Rect:
    """Carve a d-cell door through the room's corridor wall, in place -> the keep-clear zone inside the room."""
    dx = int(rng.integers(room.x0, room.x1 - d + 1))
    depth = min(d, room.y1 - room.y0)
    if corridor_above:
        _carve(free, _Rect(dx, room.y1, dx + d, room.y1 + t))
        return _Rect(dx, room.y1 - depth, dx + d, room.y1)
    _carve(free, _Rect(dx, room.y0 - t, dx + d, room.y0))
    return _Rect(dx, room.y0, dx + d, room.y0 + depth)


def _furnish(free: np.ndarray, room: _Rect, keepout: _Rect, count: int, gap: int, resolution: float,
             rng: np.random.Generator) -> None:
    """Place up to count rectangular blocks in the room, in place, each keeping free space connected."""
    placed = [keepout]
    long_lo, long_hi = (_cells(m, resolution) for m in _LONG_SIDE_M)
    short_lo, short_hi = (_cells(m, resolution) for m in _SHORT_SIDE_M)
    for _ in range(count):
        for _ in range(_MAX_TRIES):
            w, h = int(rng.integers(long_lo, long_hi + 1)), int(rng.integers(short_lo, short_hi + 1))
            if rng.random() < 0.5:
                w, h = h, w
            if w > room.x1 - room.x0 or h > room.y1 - room.y0:
                continue
            x0, y0 = int(rng.integers(room.x0, room.x1 - w + 1)), int(rng.integers(room.y0, room.y1 - h + 1))
            side = int(rng.integers(6))  # 0..3: push against that wall; 4, 5: leave where drawn
            x0 = room.x0 if side == 0 else room.x1 - w if side == 1 else x0
            y0 = room.y0 if side == 2 else room.y1 - h if side == 3 else y0
            box = _Rect(x0, y0, x0 + w, y0 + h)
            if _fits(box, room, placed, gap):
                placed.append(box)
                free[box.y0:box.y1, box.x0:box.x1] = False
                break


def _fits(box: _Rect, room: _Rect, placed: list[_Rect], gap: int) -> bool:
    """Whether box keeps >= gap cells from walls it does not touch and from placed boxes, touching no opposite walls."""
    gaps = (box.x0 - room.x0, room.x1 - box.x1, box.y0 - room.y0, room.y1 - box.y1)
    if any(g < 0 or 0 < g < gap for g in gaps):
        return False
    if (gaps[0] == 0 and gaps[1] == 0) or (gaps[2] == 0 and gaps[3] == 0):
        return False
    return all(
        box.x1 + gap <= o.x0 or o.x1 + gap <= box.x0 or box.y1 + gap <= o.y0 or o.y1 + gap <= box.y0 for o in placed
    )
