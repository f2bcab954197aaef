"""Exact grid ray casting (Amanatides & Woo 1987), plain NumPy, one ray at a time: the lidar's reference."""

from __future__ import annotations

import math

import numpy as np


def exact_range(occupied: np.ndarray, gx: float, gy: float, angle: float, max_cells: float) -> float:
    """Distance [cells] from grid point (gx, gy) [cells] along angle [rad] to the first occupied cell, capped."""
    h, w = occupied.shape
    dx, dy = math.cos(angle), math.sin(angle)
    ix, iy = math.floor(gx), math.floor(gy)
    sx, sy = (1 if dx > 0 else -1), (1 if dy > 0 else -1)
    t_dx = abs(1.0 / dx) if dx != 0 else math.inf
    t_dy = abs(1.0 / dy) if dy != 0 else math.inf
    t_x = ((ix + (sx > 0)) - gx) / dx if dx != 0 else math.inf
    t_y = ((iy + (sy > 0)) - gy) / dy if dy != 0 else math.inf
    t = 0.0
    while t < max_cells:
        if not (0 <= ix < w and 0 <= iy < h) or occupied[iy, ix]:
            return min(t, max_cells)
        if t_x < t_y:
            t, t_x, ix = t_x, t_x + t_dx, ix + sx
        else:
            t, t_y, iy = t_y, t_y + t_dy, iy + sy
    return max_cells


def exact_scan(occupied: np.ndarray, resolution: float, origin: tuple[float, float], xy: np.ndarray,
               angles: np.ndarray, max_range: float) -> np.ndarray:
    """(N,) exact ranges [m] from world point xy (2,) [m] along absolute angles (N,) [rad]."""
    gx, gy = (xy[0] - origin[0]) / resolution, (xy[1] - origin[1]) / resolution
    cells = max_range / resolution
    return np.array([exact_range(occupied, gx, gy, float(a), cells) for a in angles]) * resolution
