"""Statistics of the random floor plans (sim/floorplans.py) beside the bundled real maps' (sim/map_stats.py), as the
markdown table of docs/buildings.md, and a figure of sample plans: python bench/floorplan_stats.py [--seeds N]."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autorl_nav.sim.floorplans import random_floorplan  # noqa: E402
from autorl_nav.sim.map_stats import WIDTH_BINS_M, floorplan_stats  # noqa: E402
from autorl_nav.sim.maps import bundled_map_names, load_map  # noqa: E402


def row(name: str, m) -> str:
    """One markdown row of a map's statistics."""
    s = floorplan_stats(m)
    hist = " / ".join(f"{v:.2f}" for v in s["width_hist"])
    return (f"| {name} | {m.width_m:.0f} x {m.height_m:.0f} | {s['free_fraction']:.2f} | {s['clearance_q10']:.2f} / "
            f"{s['clearance_q50']:.2f} / {s['clearance_q90']:.2f} | {hist} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, default=8, help="floor plans, seeds 0..N-1")
    ap.add_argument("--figure", default="docs/img/floorplans.png", help="sample plans figure ('' for none)")
    args = ap.parse_args()
    bins = " / ".join(f"{lo:g}-{hi:g}" for lo, hi in zip(WIDTH_BINS_M[:-1], WIDTH_BINS_M[1:]))
    print(f"| map | size [m] | free fraction | clearance q10 / q50 / q90 [m] | passage widths {bins} m |")
    print("|---|---|---|---|---|")
    for name in bundled_map_names():
        print(row(name, load_map(name)))
    plans = [random_floorplan(s) for s in range(args.seeds)]
    for s, m in enumerate(plans):
        print(row(f"floorplan:{s}", m))
    if args.figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(2, 4, figsize=(16, 8))
        for ax, m in zip(axes.ravel(), plans):
            ax.imshow(~m.occupied, cmap="gray", origin="lower", extent=(0, m.width_m, 0, m.height_m))
            ax.set_title(f"{m.name} ({m.width_m:.0f} x {m.height_m:.0f} m)")
        fig.tight_layout()
        fig.savefig(args.figure, dpi=80)
        print(f"figure: {args.figure}")


if __name__ == "__main__":
    main()
