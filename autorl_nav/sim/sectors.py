"""Sector distance fields: per ray direction sector, a safe free distance that lets rays skip empty space."""

from __future__ import annotations

import numpy as np


def sector_footprint(k: int, sectors: int, reach: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cell offsets (dx, dy) that a ray of sector k can meet, with their lower-bound distance [cells].

    A ray starting anywhere in cell c with its direction inside sector k meets a point of the occupied
    cell c + s only if the cone of the sector touches the square s +- 1 cell; the distance it travels
    to get there is at least the distance from 0 to that square.
    """
    phi = -np.pi + (k + 0.5) * 2.0 * np.pi / sectors
    half = np.pi / sectors
    r = np.arange(-reach, reach + 1)
    sx, sy = (a.ravel() for a in np.meshgrid(r, r))
    cx = np.stack([sx - 1, sx + 1, sx - 1, sx + 1], 1)
    cy = np.stack([sy - 1, sy - 1, sy + 1, sy + 1], 1)
    rel = np.angle(np.exp(1j * (np.arctan2(cy, cx) - phi)))
    lo, hi = rel.min(1), rel.max(1)
    holds_origin = (np.abs(sx) <= 1) & (np.abs(sy) <= 1)
    touches = holds_origin | ((hi - lo < np.pi) & (hi >= -half) & (lo <= half))
    dist = np.hypot(np.maximum(np.abs(sx) - 1, 0), np.maximum(np.abs(sy) - 1, 0))
    keep = touches & (dist <= reach)
    return sx[keep], sy[keep], dist[keep]


def sector_distance_fields(occupied: np.ndarray, iso_cells: np.ndarray, sectors: int, reach: int) -> np.ndarray:
    """(K, H, W) uint8: for each sector, a lower bound on how far a ray may travel from each cell [cells].

    occupied: (H, W) bool, its border ring occupied. iso_cells: (H, W) lower bound on the distance to
    any obstacle [cells], used where no obstacle lies within `reach` cells of the sector's cone.
    Occupied cells hold 255. Works on rows packed 8 cells a byte: for each whole-cell distance level,
    OR the shifted occupancy of the footprint offsets at that level, nearest level first.
    """
    h, w = occupied.shape
    o = reach + 1
    pad = np.pad(occupied, o, constant_values=True)
    by_dx = {dx: np.packbits(pad[:, o + dx : o + dx + w], axis=1, bitorder="little") for dx in range(-reach, reach + 1)}
    far = np.clip(np.floor(np.maximum(iso_cells, reach)), 0, 254).astype(np.uint8)
    out = np.empty((sectors, h, w), np.uint8)
    for k in range(sectors):
        sx, sy, dist = sector_footprint(k, sectors, reach)
        level = np.floor(dist).astype(np.int64)
        seen = np.zeros_like(by_dx[0][:h])
        field = far.copy()
        found = np.zeros((h, w), bool)
        for lev in range(reach + 1):
            for i in np.flatnonzero(level == lev):
                np.bitwise_or(seen, by_dx[int(sx[i])][o + sy[i] : o + sy[i] + h], out=seen)
            hit = np.unpackbits(seen, axis=1, count=w, bitorder="little").astype(bool)
            field[hit & ~found] = lev
            found |= hit
        field[occupied] = 255
        out[k] = field
    return out
