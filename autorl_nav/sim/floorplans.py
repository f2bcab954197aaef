"""Random floor plans for training pools: procedural offices (sim/procedural.py) with drawn dimensions, open halls
with pillars, clutter and the artifacts of SLAM maps (ragged walls, speckle, unknown patches); and scattered copies
of a real map (small obstacles in its open space). NumPy only.

Every parameter is drawn from the seed: the long side log-uniform in size_m, corridors 1.2-3 m, doors 0.8-1.2 m,
rooms from 2.5 m, up to 2-8 pieces of furniture per room, 0-3 corners cut off the outline. What it adds never disconnects a corridor from the rest; a room
that clutter closes off leaves the start region (sim/grid.map_geometry keeps the largest connected part).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from autorl_nav.sim.maps import OccupancyMap
from autorl_nav.sim.procedural import generate_office

SIZE_M = (15.0, 100.0)  # long side of a floor plan [m], log-uniform
CORRIDOR_M = (1.2, 3.0)  # corridor width [m]
DOOR_M = (0.8, 1.2)  # door width [m]
TRAIN_SEEDS = 0  # training pools use seeds from here (train/buildings.py)
VALIDATION_SEEDS = 1_000_000  # validation buildings from here: a range no training pool reaches
SCATTER_PER_100M2 = (5.0, 50.0)  # small obstacles per 100 m^2 of open space in a scattered copy, log-uniform
SCATTER_SIDE_M = (0.05, 0.2)  # their side [m]: speckle kept in a map, chair and table legs, bins
SCATTER_CLEARANCE_M = 0.4  # they stand where the nearest obstacle is at least this far [m]: in the open


def random_floorplan(seed: int, size_m: tuple[float, float] = SIZE_M, resolution: float = 0.05) -> OccupancyMap:
    """A floor plan drawn from the seed (see the module's docstring), deterministic; origin (0, 0, 0)."""
    if not 8.0 <= size_m[0] <= size_m[1]:
        raise ValueError(f"size_m must be (lo, hi) with 8 <= lo <= hi [m], got {size_m!r}")
    rng = np.random.default_rng([seed, 0xF100])
    long_m = math.exp(rng.uniform(math.log(size_m[0]), math.log(size_m[1])))
    short_m = max(8.0, long_m * rng.uniform(0.35, 1.0))
    door = rng.uniform(*DOOR_M)
    office = generate_office(long_m, short_m, seed=int(rng.integers(2**31)), resolution=resolution,
                             corridor_width_m=rng.uniform(*CORRIDOR_M), min_room_m=max(door, rng.uniform(2.5, 5.0)),
                             door_width_m=door, furniture_per_room=(0, int(rng.integers(2, 9))))
    occ = np.array(office.occupied)
    cell = lambda m: max(1, int(round(m / resolution)))
    if rng.random() < 0.5:
        _open_hall(occ, rng, cell)
    _clutter(occ, rng, cell, per_m2=rng.uniform(0.0, 0.2) * resolution**2)
    _outline(occ, rng, n=int(rng.integers(0, 4)))
    _ragged_walls(occ, rng, p=rng.uniform(0.0, 0.4))
    _unknown_patches(occ, rng, cell, n=int(rng.integers(0, 6)))
    _speckle(occ, rng, density=rng.uniform(0.0, 0.0005))
    return OccupancyMap(occupied=occ, resolution=resolution, origin=(0.0, 0.0, 0.0), name=f"floorplan_seed{seed}")


def scattered(m: OccupancyMap, seed: int, per_100m2: tuple[float, float] = SCATTER_PER_100M2) -> OccupancyMap:
    """A copy of map m with small square obstacles (SCATTER_SIDE_M) scattered over its open space, drawn from the
    seed: the isolated speckle and furniture legs that real SLAM maps have in their rooms (docs/buildings.md)."""
    rng = np.random.default_rng([seed, 0x5CA7])
    occ = np.array(m.occupied)
    res = m.resolution
    open_cells = np.flatnonzero(ndimage.distance_transform_edt(~occ).ravel() * res >= SCATTER_CLEARANCE_M)
    density = math.exp(rng.uniform(math.log(per_100m2[0]), math.log(per_100m2[1]))) / 100.0  # per m^2
    n = min(rng.poisson(density * len(open_cells) * res * res), len(open_cells))
    for idx in rng.choice(open_cells, size=n, replace=False):
        y, x = divmod(int(idx), occ.shape[1])
        side = max(1, int(round(rng.uniform(*SCATTER_SIDE_M) / res)))
        occ[y:y + side, x:x + side] = True
    return OccupancyMap(occupied=occ, resolution=res, origin=m.origin, name=f"{m.name}+scattered{seed}")


def _open_hall(occ: np.ndarray, rng: np.random.Generator, cell) -> None:
    """Clear a rectangle of 25-50 % of each side (walls and furniture go: rooms merge into a hall), in place, with
    square pillars of 0.3-0.6 m every 3-6 m inside it."""
    h, w = occ.shape
    hh, ww = int(h * rng.uniform(0.25, 0.5)), int(w * rng.uniform(0.25, 0.5))
    y0, x0 = int(rng.integers(cell(0.2), h - hh - cell(0.2))), int(rng.integers(cell(0.2), w - ww - cell(0.2)))
    occ[y0:y0 + hh, x0:x0 + ww] = False
    side, step = cell(rng.uniform(0.3, 0.6)), cell(rng.uniform(3.0, 6.0))
    for py in range(y0 + step, y0 + hh - step + 1, step):
        for px in range(x0 + step, x0 + ww - step + 1, step):
            occ[py:py + side, px:px + side] = True


def _outline(occ: np.ndarray, rng: np.random.Generator, n: int) -> None:
    """Cut up to n blocks of 20-50 % of each side from the plan's corners (unknown, so occupied), in place: L-, T-
    and U-shaped buildings instead of rectangles; a cut that would split the drivable space is left out."""
    h, w = occ.shape
    for corner in rng.choice(4, size=n, replace=False):
        hh, ww = int(h * rng.uniform(0.2, 0.5)), int(w * rng.uniform(0.2, 0.5))
        ys = slice(0, hh) if corner in (0, 1) else slice(h - hh, h)
        xs = slice(0, ww) if corner in (0, 2) else slice(w - ww, w)
        cut = occ.copy()
        cut[ys, xs] = True
        if _connected_share(cut) >= _connected_share(occ) - 0.05:
            occ[:] = cut


def _connected_share(occ: np.ndarray, margin_cells: int = 4) -> float:
    """The share of the cells a margin_cells from every obstacle that the largest connected set of them holds."""
    room = ndimage.binary_erosion(~occ, iterations=margin_cells)
    labels, n = ndimage.label(room)
    return 0.0 if n == 0 else float(np.bincount(labels.ravel())[1:].max() / room.sum())


def _clutter(occ: np.ndarray, rng: np.random.Generator, cell, per_m2: float) -> None:
    """Small blobs of 0.1-0.35 m (bins, chairs, plants) on free cells at per_m2 per cell, in place."""
    free = np.flatnonzero(~occ.ravel())
    for idx in rng.choice(free, size=rng.binomial(len(free), per_m2), replace=False) if len(free) else []:
        y, x = divmod(int(idx), occ.shape[1])
        r = cell(rng.uniform(0.05, 0.175))
        occ[max(y - r, 0):y + r + 1, max(x - r, 0):x + r + 1] = True


def _ragged_walls(occ: np.ndarray, rng: np.random.Generator, p: float) -> None:
    """Flip each cell of the walls' outer layer, and of the free layer beside it, with probability p, in place: a
    wall keeps its middle, so it stays closed."""
    wall_edge = occ & ndimage.binary_dilation(~occ)
    free_edge = ~occ & ndimage.binary_dilation(occ)
    occ[wall_edge & (rng.random(occ.shape) < p)] = False
    occ[free_edge & (rng.random(occ.shape) < p)] = True


def _unknown_patches(occ: np.ndarray, rng: np.random.Generator, cell, n: int) -> None:
    """n unexplored patches (discs of 0.5-3 m on the outer wall; unknown cells count as occupied), in place."""
    h, w = occ.shape
    gy, gx = np.ogrid[0:h, 0:w]
    for _ in range(n):
        r = cell(rng.uniform(0.5, 3.0))
        along = int(rng.integers(0, 2 * (h + w)))
        y, x = (0, along) if along < w else (along - w, w - 1) if along < w + h else \
            (h - 1, along - w - h) if along < 2 * w + h else (along - 2 * w - h, 0)
        occ[(gy - min(y, h - 1)) ** 2 + (gx - min(x, w - 1)) ** 2 <= r * r] = True


def _speckle(occ: np.ndarray, rng: np.random.Generator, density: float) -> None:
    """Single occupied cells (sensor noise kept in the map) on a fraction `density` of the free cells, in place."""
    occ[~occ & (rng.random(occ.shape) < density)] = True
