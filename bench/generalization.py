"""How well policies drive in buildings they never trained in: issue 45's table, one JSON line per policy.

Every policy runs the same evaluation episodes (autorl-nav evaluate's cells) in the bundled evaluation buildings
(radish_aces, radish_intel, utexas_gdc_1, willow_garage: no training or validation pool holds them), without and with
a crowd, and the line holds its success in each building, their mean and minimum, and its forward/reverse switches:

    python bench/generalization.py --policies ddpg-hand ddpg-hand-pf runs/pool/policies/agent_0_best \
        --episodes 100 --tag _pool

The evaluation directory (bench/out/generalization<tag>/, resumable) keeps the per-episode rows and the report;
bench/out/generalization.jsonl gets the lines. Targets (issue 45): P2P mean >= 0.90 with none below 0.80, >= 0.85
among 20 pedestrians; PF mean >= 0.95 with none below 0.90, >= 0.90 among 20 pedestrians; <= 5 switches per episode.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autorl_nav.eval.cells import DEFAULT_BUCKET, Cell, building_label  # noqa: E402
from autorl_nav.eval.episodes import EPISODE_SEED  # noqa: E402
from autorl_nav.eval.evaluate import Evaluation, resolve  # noqa: E402
from autorl_nav.eval.report import write_report  # noqa: E402
from autorl_nav.sim.maps import bundled_map_names  # noqa: E402

TRAINING_MAP = "train_gdc3_wing"
CROWD = 20  # pedestrians of the crowded cells (the targets' "with 20 pedestrians")
TARGETS = {"p2p": {"mean": 0.90, "min": 0.80, "crowd": 0.85}, "pf": {"mean": 0.95, "min": 0.90, "crowd": 0.90},
           "reversals": 5.0}


def lines(aggregates: Path, entrants, buildings: list[str], episodes: int, wall_s: float) -> list[dict]:
    """One line per policy from an evaluation's aggregates.csv."""
    rows = list(csv.DictReader(aggregates.open()))
    out = []
    for e in entrants:
        mine = [r for r in rows if r["policy"] == e.label]
        at = lambda peds: {r["building"]: r for r in mine if int(r["pedestrians"]) == peds}
        calm, crowd = at(0), at(CROWD)
        success = {building_label(b): float(calm[building_label(b)]["success"]) for b in buildings}
        crowded = {building_label(b): float(crowd[building_label(b)]["success"]) for b in buildings}
        rev = [float(r["reversals"]) for r in mine]
        target = TARGETS[e.cfg.task]
        line = {"policy": e.spec, "task": e.cfg.task, "episodes_per_cell": episodes, "success": success,
                "success_mean": round(float(np.mean(list(success.values()))), 4),
                "success_min": round(min(success.values()), 4), f"success_{CROWD}_pedestrians": crowded,
                f"success_{CROWD}_pedestrians_mean": round(float(np.mean(list(crowded.values()))), 4),
                "reversals_per_episode": round(float(np.mean(rev)), 2), "reversals_max_cell": round(max(rev), 2),
                "targets": target, "evaluation_wall_s": round(wall_s, 1), "date": time.strftime("%Y-%m-%d")}
        line["meets"] = {"mean": line["success_mean"] >= target["mean"], "min": line["success_min"] >= target["min"],
                         "crowd": line[f"success_{CROWD}_pedestrians_mean"] >= target["crowd"],
                         "reversals": line["reversals_per_episode"] <= TARGETS["reversals"]}
        out.append(line)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policies", nargs="+", help="bundled names, saved policy files, autorl:DIR")
    ap.add_argument("--episodes", type=int, default=100, help="episodes per cell")
    ap.add_argument("--tag", default="", help="suffix of the evaluation directory")
    ap.add_argument("--out", default="bench/out/generalization.jsonl", help="JSON lines file to append to")
    ap.add_argument("--smoke", action="store_true", help="2 episodes per cell, into a temporary directory")
    args = ap.parse_args()
    if args.smoke:
        import tempfile

        args.episodes, args.out = 2, str(Path(tempfile.mkdtemp()) / "generalization.jsonl")
        args.policies = args.policies or ["ddpg-hand"]
    if not args.policies:
        ap.error("--policies is required")
    buildings = [m for m in bundled_map_names() if m != TRAINING_MAP]
    entrants = [resolve(s) for s in args.policies]
    cells = [Cell(b, t, "pedestrians", n, DEFAULT_BUCKET[t]) for t in dict.fromkeys(e.cfg.task for e in entrants)
             for b in buildings for n in (0, CROWD)]
    directory = Path(args.out).with_suffix("").parent / f"generalization{args.tag}"
    t0 = time.perf_counter()
    Evaluation(entrants, cells, args.episodes, directory, EPISODE_SEED).run()
    write_report(directory)  # aggregates.csv, figures, report.md
    found = lines(directory / "aggregates.csv", entrants, buildings, args.episodes, time.perf_counter() - t0)
    with open(args.out, "a") as f:
        for line in found:
            f.write(json.dumps(line) + "\n")
            print(json.dumps(line))


if __name__ == "__main__":
    main()
