"""Evaluation throughput: DWA on 1,000 P2P episodes (5-10 m) in willow_garage among 20 pedestrians, as
`autorl-nav evaluate` runs them (one vmapped batch, each episode to its own time limit); prints one JSON line.

Run from the repository root: python bench/evaluation.py [--episodes 1000] [--policy dwa] [--smoke]
(--smoke: 4 episodes)
The episodes are drawn (NumPy, PRM-checked) and the rollout compiled before the timed run.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax  # noqa: E402

from autorl_nav.eval.cells import DEFAULT_BUCKET, Cell  # noqa: E402
from autorl_nav.eval.evaluate import Evaluation, resolve  # noqa: E402
from smoke import HELP  # noqa: E402

MAP, PEDESTRIANS = "willow_garage", 20


def main() -> None:
    """Draw, compile, then time one block."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--policy", default="dwa")
    ap.add_argument("--smoke", action="store_true", help=HELP)
    args = ap.parse_args()
    args.episodes = 4 if args.smoke else args.episodes
    cell = Cell(MAP, "p2p", "pedestrians", PEDESTRIANS, DEFAULT_BUCKET["p2p"])
    with tempfile.TemporaryDirectory() as out:
        ev = Evaluation([resolve(args.policy)], [cell], args.episodes, out)
        t0 = time.perf_counter()
        ev.plan()
        draw_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        ev.run_block(ev.entrants[0], cell)  # compiles
        first_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        rows, traj, _ = ev.run_block(ev.entrants[0], cell)
        run_s = time.perf_counter() - t0
    steps = int(sum(r["time_s"] for r in rows) / 0.2)
    print(json.dumps({"episodes_per_s": round(args.episodes / run_s, 2), "policy": args.policy,
                      "pedestrians": PEDESTRIANS, "episodes": args.episodes, "map": MAP,
                      "env_steps_in_episodes": steps, "rollout_steps": int(traj.alive.shape[1]),
                      "run_s": round(run_s, 1), "compile_and_first_run_s": round(first_s, 1),
                      "draw_episodes_s": round(draw_s, 1),
                      "success": round(sum(r["outcome"] == "success" for r in rows) / len(rows), 3),
                      "device": jax.devices()[0].platform}))


if __name__ == "__main__":
    main()
