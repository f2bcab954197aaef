"""What one control period costs on the robot's computer: resampling a LaserScan and the deploy controller's
command (NumPy only, one thread), for the bundled P2P policy; prints one JSON line.

Run from the repository root: python bench/deploy_controller.py [--smoke]   (--smoke: a few calls of each)
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from autorl_nav.deploy.controller import Controller  # noqa: E402
from autorl_nav.deploy.node_core import NavCore  # noqa: E402
from autorl_nav.deploy.scan import resample_scan  # noqa: E402
from smoke import SMOKE  # noqa: E402

POLICY, CALLS = "ddpg-hand", 20 if SMOKE else 2000
SCANNER = dict(angle_min=-math.radians(135.0), angle_increment=math.radians(0.5), count=541)  # a 270 deg scanner


def per_call_ms(fn, calls: int = CALLS) -> float:
    """Median over 5 repeats of the mean time of fn(i) [ms]."""
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        for i in range(calls):
            fn(i)
        times.append((time.perf_counter() - t0) / calls * 1e3)
    return float(np.median(times))


def main() -> None:
    rng = np.random.default_rng(0)
    scans = rng.uniform(0.3, 25.0, (64, SCANNER["count"]))
    ctl = Controller(POLICY)
    ctl.set_goal([8.0, 3.0])
    cfg = ctl.actor.config
    resample = lambda i: resample_scan(scans[i % 64], SCANNER["angle_min"], SCANNER["angle_increment"], 0.05, 25.0,
                                       int(cfg["n_beams"]), float(cfg["fov"]), float(cfg["max_range"]))
    ranges = resample(0).ranges
    command = lambda i: ctl.command(ranges, np.array([1.0 + 1e-3 * i, 2.0, 0.1]))
    core = NavCore(Controller(POLICY))
    core.on_goal(8.0, 3.0)

    def period(i):
        """A whole node tick: a scan and a pose arrive, then the control decision."""
        t = 0.2 * i
        core.on_scan(scans[i % 64], SCANNER["angle_min"], SCANNER["angle_increment"], 0.05, 25.0, t)
        core.on_pose(1.0, 2.0, 0.1, t)
        core.control(t)

    print(json.dumps({"policy": POLICY, "scanner_beams": SCANNER["count"], "resample_ms": round(per_call_ms(resample), 4),
                      "command_ms": round(per_call_ms(command), 4), "node_period_ms": round(per_call_ms(period), 4),
                      "budget_ms": 200.0}))


if __name__ == "__main__":
    main()
