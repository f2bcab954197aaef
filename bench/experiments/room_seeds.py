"""Seed sensitivity: one population of K seeds of the learning test's room recipe (tests/test_learning.py), or a
variant of it, split over the cores; prints each evaluation's per-seed held-out success, then how each seed's
final actor fails: the fractions of evaluation episodes that succeed, collide or time out, and for the time-outs
the median final and closest goal distance [m] and mean v [m/s] and |omega| [rad/s].

Usage (from the repository root):
  python bench/experiments/room_seeds.py 16 60000                       # the test's recipe, 16 seeds
  python bench/experiments/room_seeds.py 16 60000 "dict(target_noise=0.0)"  # a make_hparams variant
  python bench/experiments/room_seeds.py 16 60000 "dict(n_step=1)"      # one-step returns
  python bench/experiments/room_seeds.py 16 200000 "dict()" 50000       # evaluate every 50k steps
  python bench/experiments/room_seeds.py --smoke                        # 2 seeds, a few chunks, short evaluations
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

sys.path[:0] = [str(Path(__file__).resolve().parents[i]) for i in (2, 1)]  # the repository root, then bench/

import jax  # noqa: E402
import numpy as np  # noqa: E402

from autorl_nav.env.config import eval_params  # noqa: E402
from autorl_nav.train.config import stack_hparams  # noqa: E402
from autorl_nav.train.devices import use_cpu_cores  # noqa: E402
from autorl_nav.train.evaluate import eval_scenarios, rollouts  # noqa: E402
from autorl_nav.train.loop import train  # noqa: E402
from smoke import ARGS, SMOKE, TRAIN  # noqa: E402
from tests.test_learning import room_setup  # noqa: E402


def failure_modes(tr) -> dict:
    """How one actor ends its held-out evaluation episodes, from its (n, ...) evaluation-rule trajectories."""
    tr = jax.tree.map(np.asarray, tr)
    crash, win = tr.collision.any(-1), tr.success
    out = ~win & ~crash
    dist = np.where(tr.alive, -tr.terms["goal_dist"], np.nan)  # [m] each step inside the episode
    last = dist[np.arange(len(dist)), tr.alive.sum(1) - 1]
    mean = lambda x: round(float(np.nanmean(x[out])), 2) if out.any() else None
    median = lambda x: round(float(np.nanmedian(x[out])), 2) if out.any() else None
    return {"success": float(win.mean()), "collision": float(crash.mean()), "timeout": float(out.mean()),
            "timeout_final_dist_m": median(last), "timeout_closest_dist_m": median(np.nanmin(dist, 1)),
            "timeout_v": mean(np.where(tr.alive, tr.actions[..., 0], np.nan)),
            "timeout_abs_omega": mean(np.where(tr.alive, np.abs(tr.actions[..., 1]), np.nan))}


def main() -> None:
    use_cpu_cores()  # before JAX computes: the population split over the cores (train.devices)
    args = ARGS or ([2, TRAIN["total_steps"]] if SMOKE else [])
    seeds, steps = int(args[0]), int(args[1])
    variant = eval(args[2], {"dict": dict}) if len(args) > 2 else {}  # a dict, by design
    world, cfg, hp = room_setup(steps, int(args[3]) if len(args) > 3 else steps, **variant)
    if SMOKE:
        cfg = dataclasses.replace(cfg, **{k: v for k, v in TRAIN.items() if k not in ("total_steps", "eval_every")})
    t0 = time.perf_counter()
    res = train(cfg, stack_hparams([hp] * seeds), jax.random.split(jax.random.key(0), seeds), world=world)
    success = np.asarray(res.curves["success"])
    print(json.dumps({"seeds": seeds, "variant": variant, "env_steps": res.eval_steps.tolist(),
                      "success": np.round(success.astype(float), 2).tolist(),
                      "final_mean": round(float(success[-1].mean()), 3),
                      "final_at_least_0.9": int((success[-1] >= 0.9).sum()), "failed": res.failed.tolist(),
                      "wall_s": round(time.perf_counter() - t0)}))
    rules = eval_params(hp.env, cfg.eval_max_steps)
    scenarios = eval_scenarios(cfg, hp.env, world)
    run = jax.jit(lambda actor: rollouts(cfg, actor, rules, world, scenarios))  # one compile for every seed
    for i in range(seeds):
        print(json.dumps({"seed": i, **failure_modes(run(jax.tree.map(lambda a: a[i], res.state.actor)))}))


if __name__ == "__main__":
    main()
