"""Random floor plans (sim/floorplans.py): deterministic, of the documented sizes, and with the statistics that
docs/buildings.md gives beside the bundled real maps'."""

import numpy as np
import pytest
from scipy import ndimage

from autorl_nav.sim.floorplans import (SCATTER_CLEARANCE_M, SCATTER_PER_100M2, SCATTER_SIDE_M, random_floorplan,
                                       scattered)
from autorl_nav.sim.grid import map_geometry
from autorl_nav.sim.map_stats import floorplan_stats
from autorl_nav.sim.maps import load_map

SEEDS = range(12)
SMALL = (15.0, 40.0)  # [m] the plans of this test (the default reaches 100 m)


@pytest.fixture(scope="module")
def plans():
    return [random_floorplan(s, size_m=SMALL) for s in SEEDS]


def test_a_seed_makes_one_plan_and_seeds_differ(plans):
    again = random_floorplan(SEEDS[3], size_m=SMALL)
    assert np.array_equal(again.occupied, plans[3].occupied)
    assert len({p.occupied.tobytes() for p in plans}) == len(plans)


def test_sizes_span_the_range(plans):
    long_sides = [max(p.width_m, p.height_m) for p in plans]
    assert all(SMALL[0] - 0.1 <= s <= SMALL[1] + 0.1 for s in long_sides), long_sides
    assert max(long_sides) - min(long_sides) > 0.4 * (SMALL[1] - SMALL[0])


def test_statistics_are_those_documented(plans):
    stats = [floorplan_stats(p) for p in plans]
    median = lambda key: float(np.median([s[key] for s in stats]))
    narrow = float(np.mean([s["width_hist"][0] for s in stats]))  # passages under 1 m
    under_3m = float(np.mean([sum(s["width_hist"][:3]) for s in stats]))
    # docs/buildings.md: a median clearance of 0.40-0.55 m (the real maps' 0.27-0.39 m), 20-37 % of the passages
    # under 1 m (the real maps' 46-73 %), nearly all under 3 m, and a higher free fraction than the real maps'
    assert 0.35 <= median("clearance_q50") <= 0.55
    assert 0.15 <= narrow <= 0.45
    assert under_3m >= 0.9
    assert 0.55 <= median("free_fraction") <= 0.95
    real = floorplan_stats(load_map("train_gdc3_wing"))
    assert real["free_fraction"] < median("free_fraction")


def test_every_plan_has_room_to_drive(plans):
    for p in plans:
        region = map_geometry(p, 0.15).region
        assert region.sum() >= 0.3 * (~p.occupied).sum(), p.name


def test_bad_sizes_are_refused():
    with pytest.raises(ValueError, match="size_m"):
        random_floorplan(0, size_m=(30.0, 20.0))


def test_a_scattered_copy_adds_small_obstacles_in_the_open_only():
    real = load_map("train_gdc3_wing")
    copies = [scattered(real, s) for s in range(4)]
    assert np.array_equal(scattered(real, 2).occupied, copies[2].occupied)
    res = real.resolution
    clearance = ndimage.distance_transform_edt(~real.occupied) * res
    open_m2 = (clearance >= SCATTER_CLEARANCE_M).sum() * res * res
    for c in copies:
        added = c.occupied & ~real.occupied
        assert not (real.occupied & ~c.occupied).any()  # nothing of the map is removed
        pieces, n = ndimage.label(added, structure=np.ones((3, 3)))
        assert n >= 1 and np.bincount(pieces.ravel())[1:].max() * res * res <= 4 * SCATTER_SIDE_M[1] ** 2
        # each piece starts in the open: its cells stand at most one piece's side nearer to the walls
        assert clearance[added].min() >= SCATTER_CLEARANCE_M - 2 * SCATTER_SIDE_M[1]
        assert n <= 2 * SCATTER_PER_100M2[1] * open_m2 / 100
    assert len({c.occupied.tobytes() for c in copies}) == 4
