"""What a floor plan looks like in numbers, to compare generated plans with real ones (docs/floorplans.md)."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from autorl_nav.sim.maps import OccupancyMap

WIDTH_BINS_M = (0.0, 1.0, 2.0, 3.0, 5.0, np.inf)  # passage-width histogram edges [m]
CLEARANCE_QUANTILES = (0.1, 0.5, 0.9)


def floorplan_stats(m: OccupancyMap) -> dict:
    """free_fraction: free cells in the bounding box of the free cells; clearance_q10/50/90: distance from free cells
    to the nearest obstacle [m]; width_hist: the fraction of ridge cells (local maxima of that distance, the medial
    axis) per passage width 2 x clearance in WIDTH_BINS_M."""
    free = ~m.occupied
    ys, xs = np.nonzero(free)
    box = free[ys.min():ys.max() + 1, xs.min():xs.max() + 1]
    clearance = ndimage.distance_transform_edt(np.pad(box, 1)) [1:-1, 1:-1] * m.resolution
    on_free = clearance[box]
    ridge = box & (clearance >= ndimage.maximum_filter(clearance, size=3)) & (clearance > 2 * m.resolution)
    hist, _ = np.histogram(2 * clearance[ridge], bins=WIDTH_BINS_M)
    stats = {"free_fraction": float(box.mean())}
    stats.update({f"clearance_q{int(q * 100)}": float(np.quantile(on_free, q)) for q in CLEARANCE_QUANTILES})
    stats["width_hist"] = (hist / max(hist.sum(), 1)).round(3).tolist()
    return stats
