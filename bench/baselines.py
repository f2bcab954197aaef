"""Every baseline on the same 100 P2P episodes (5-10 m) in train_gdc3_wing without pedestrians, and its control
steps per second under vmap at batch 1024; prints one JSON line per baseline.

P2P policies (apf, dwa, bc, ddpg-hand) run the P2P episodes. Guided policies (prm-apf, prm-dwa, prm-rl,
ddpg-hand-pf) run path-following episodes with the same start poses, guided by a PRM path to the same goal
(eval/guidance.py); their success is the PF task's (every waypoint reached without collision). Default noise,
evaluation rules (the first collision ends an episode), 500 steps. Episodes come from EPISODE_SEED, which the
parameter search of APF and DWA (bench/tune_baselines.py) does not use.

Run from the repository root: python bench/baselines.py [--episodes 100] [--only NAME ...]
(writes bench/out/baselines.jsonl; with --only, replaces those baselines' lines and keeps the others;
--smoke: dwa and ddpg-hand-pf unless --only, 4 short episodes, a small batch, bench/out/ left alone)
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from autorl_nav.env.config import make_config, make_params  # noqa: E402
from autorl_nav.env.env import NavEnv  # noqa: E402
from autorl_nav.env.world_cache import get_world  # noqa: E402
from autorl_nav.eval.episodes import run_episodes, scenarios, summarize  # noqa: E402
from autorl_nav.eval.guidance import guided_scenarios, roadmap_of  # noqa: E402
from autorl_nav.policies.registry import REGISTRY, make_policy  # noqa: E402
from autorl_nav.sim.grid import WorldConfig, map_geometry  # noqa: E402
from autorl_nav.sim.maps import load_map  # noqa: E402
from smoke import HELP, SMOKE  # noqa: E402

MAP, STEPS, BATCH = "train_gdc3_wing", 20 if SMOKE else 500, 8 if SMOKE else 1024
SMOKE_BASELINES = ("dwa", "ddpg-hand-pf")  # one P2P and one guided baseline, one classical and one learned


def control_rate(cfg, policy) -> float:
    """Median policy.act calls per second, vmapped over BATCH observations (after compilation)."""
    obs = jax.random.uniform(jax.random.key(0), (BATCH, cfg.obs_dim), maxval=5.0)
    keys = jax.random.split(jax.random.key(1), BATCH)
    carry = jax.vmap(policy.init)(keys)
    act = jax.jit(jax.vmap(policy.act))
    jax.block_until_ready(act(carry, obs, keys))
    times = []
    for _ in range(7):
        t0 = time.perf_counter()
        jax.block_until_ready(act(carry, obs, keys))
        times.append(time.perf_counter() - t0)
    return BATCH / statistics.median(times)


def main() -> None:
    """Evaluate every registered baseline; print and save one line each."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--only", nargs="+", choices=list(REGISTRY), help="run these baselines only")
    ap.add_argument("--smoke", action="store_true", help=HELP)
    args = ap.parse_args()
    args.episodes = 4 if args.smoke else args.episodes
    args.only = args.only or (list(SMOKE_BASELINES) if args.smoke else None)
    out = Path(__file__).parent / "out" / "baselines.jsonl"
    kept = {}
    if args.only and out.exists():
        kept = {line["baseline"]: line for line in map(json.loads, filter(None, out.read_text().splitlines()))}
    world = get_world(MAP)
    geo = map_geometry(load_map(MAP), WorldConfig().robot_radius)
    base = scenarios(NavEnv(make_config("p2p")), make_params("p2p"), world, args.episodes)
    guided = guided_scenarios(geo, roadmap_of(geo), base, base.path.shape[1])
    for name in args.only or REGISTRY:
        cfg, policy = make_policy(name)
        env, params = NavEnv(cfg), make_params(cfg.task)
        scns = base if cfg.task == "p2p" else guided.scenarios
        t0 = time.perf_counter()
        s = summarize(run_episodes(env, policy, params, world, scns, STEPS))
        line = {"baseline": name, "task": cfg.task, "success": round(s.success, 3),
                "success_se": round(s.success_se, 3), "collision": round(s.collision, 3),
                "timeout": round(1.0 - s.success - s.collision, 3), "episodes": s.episodes, "map": MAP,
                "control_steps_per_s": round(control_rate(cfg, policy)), "batch": BATCH,
                "eval_wall_s": round(time.perf_counter() - t0, 1)}
        if cfg.task == "pf":
            line["prm_paths_found"] = int(guided.planned.sum())
        print(json.dumps(line), flush=True)
        kept[name] = line
    if args.smoke:
        return
    out.parent.mkdir(exist_ok=True)
    out.write_text("".join(json.dumps(kept[n]) + "\n" for n in REGISTRY if n in kept))


if __name__ == "__main__":
    main()
