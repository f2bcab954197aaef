"""Sector skip fields: safe (never skip past an obstacle) and equal to a direct per-offset computation."""

import numpy as np
from scipy import ndimage

from autorl_nav.sim.sectors import sector_distance_fields, sector_footprint


def _direct(occupied, iso, sectors, reach):
    """The same fields by writing every footprint offset one at a time, farthest first."""
    h, w = occupied.shape
    o = reach + 1
    pad = np.pad(occupied, o, constant_values=True)
    out = np.empty((sectors, h, w), np.uint8)
    far = np.clip(np.floor(np.maximum(iso, reach)), 0, 254).astype(np.uint8)
    for k in range(sectors):
        sx, sy, dist = sector_footprint(k, sectors, reach)
        field = far.copy()
        for i in np.argsort(-dist, kind="stable"):
            np.putmask(field, pad[o + sy[i] : o + sy[i] + h, o + sx[i] : o + sx[i] + w], np.uint8(np.floor(dist[i])))
        field[occupied] = 255
        out[k] = field
    return out


def _scene(seed):
    rng = np.random.default_rng(seed)
    occ = rng.uniform(size=(60, 70)) < 0.03
    occ[[0, -1], :] = occ[:, [0, -1]] = True
    iso = np.maximum(ndimage.distance_transform_edt(~occ) - np.sqrt(2), 0)
    return occ, iso


def test_packed_fields_equal_direct_computation():
    occ, iso = _scene(0)
    assert np.array_equal(sector_distance_fields(occ, iso, 8, 12), _direct(occ, iso, 8, 12))


def test_skipping_never_passes_an_obstacle():
    occ, iso = _scene(1)
    sectors, reach = 16, 10
    fields = sector_distance_fields(occ, iso, sectors, reach)
    rng = np.random.default_rng(2)
    free = np.argwhere(~occ)
    for _ in range(400):
        iy, ix = free[rng.integers(len(free))]
        p = np.array([ix, iy]) + rng.uniform(0, 1, 2)
        a = rng.uniform(-np.pi, np.pi)
        k = min(int((a + np.pi) / (2 * np.pi) * sectors), sectors - 1)
        skip = fields[k, iy, ix]
        ts = np.linspace(0, skip, 200, endpoint=False)
        pts = np.floor(p + ts[:, None] * [np.cos(a), np.sin(a)]).astype(int)
        inside = (pts[:, 0] >= 0) & (pts[:, 1] >= 0) & (pts[:, 0] < occ.shape[1]) & (pts[:, 1] < occ.shape[0])
        assert inside.all() and not occ[pts[:, 1], pts[:, 0]].any()
