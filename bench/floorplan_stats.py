"""Statistics of the random floor plans (sim/floorplans.py) beside the bundled real maps' (sim/map_stats.py): a JSON
line per map, the markdown table of docs/buildings.md with --markdown, and a figure of sample plans:
python bench/floorplan_stats.py [--seeds N] [--markdown]."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autorl_nav.sim.floorplans import SIZE_M, random_floorplan  # noqa: E402
from autorl_nav.sim.map_stats import WIDTH_BINS_M, floorplan_stats  # noqa: E402
from autorl_nav.sim.maps import bundled_map_names, load_map  # noqa: E402


def stats_line(name: str, kind: str, m) -> dict:
    """A map's statistics as one JSON line."""
    return {"map": name, "kind": kind, "width_m": round(m.width_m, 1), "height_m": round(m.height_m, 1),
            **{k: (round(v, 3) if isinstance(v, float) else v) for k, v in floorplan_stats(m).items()}}


def row(line: dict) -> str:
    """One markdown row of a stats line."""
    hist = " / ".join(f"{v:.2f}" for v in line["width_hist"])
    return (f"| {line['map']} | {line['width_m']:.0f} x {line['height_m']:.0f} | {line['free_fraction']:.2f} | "
            f"{line['clearance_q10']:.2f} / {line['clearance_q50']:.2f} / {line['clearance_q90']:.2f} | {hist} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, default=8, help="floor plans, seeds 0..N-1")
    ap.add_argument("--markdown", action="store_true", help="print docs/buildings.md's table instead of JSON lines")
    ap.add_argument("--figure", default="docs/img/floorplans.png", help="sample plans figure ('' for none)")
    ap.add_argument("--smoke", action="store_true", help="2 small plans, no figure (the tests' check)")
    args = ap.parse_args()
    size = (15.0, 20.0) if args.smoke else SIZE_M
    plans = [random_floorplan(s, size_m=size) for s in range(2 if args.smoke else args.seeds)]
    found = [stats_line(n, "real", load_map(n)) for n in bundled_map_names()]
    found += [stats_line(f"floorplan:{s}", "floorplan", m) for s, m in enumerate(plans)]
    if args.markdown:
        bins = " / ".join(f"{lo:g}-{hi:g}" for lo, hi in zip(WIDTH_BINS_M[:-1], WIDTH_BINS_M[1:]))
        print(f"| map | size [m] | free fraction | clearance q10 / q50 / q90 [m] | passage widths {bins} m |")
        print("|---|---|---|---|---|")
    for line in found:
        print(row(line) if args.markdown else json.dumps(line))
    if args.figure and not args.smoke:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(2, 4, figsize=(16, 8))
        for ax, m in zip(axes.ravel(), plans):
            ax.imshow(~m.occupied, cmap="gray", origin="lower", extent=(0, m.width_m, 0, m.height_m))
            ax.set_title(f"{m.name} ({m.width_m:.0f} x {m.height_m:.0f} m)")
        fig.tight_layout()
        fig.savefig(args.figure, dpi=80)


if __name__ == "__main__":
    main()
