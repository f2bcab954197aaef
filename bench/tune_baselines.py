"""The small, documented parameter search behind the APF and DWA defaults: random search in train_gdc3_wing.

Each candidate (the current defaults first, then N drawn uniformly from the ranges below, log-uniform where marked)
runs the same 100 P2P episodes (5-10 m, default noise, evaluation rules, 500 steps) drawn from TUNE_SEED, which
the baseline benchmark (bench/baselines.py, EPISODE_SEED) does not use. Prints one JSON line per method with the
best candidate; writes every candidate to bench/out/tune_<method>.json. Copy the winner into APF_DEFAULTS /
DWA_DEFAULTS by hand (docs/baselines.md records the result).

Run from the repository root: python bench/tune_baselines.py [--method apf|dwa|both] [--candidates 64] [--smoke]
(--smoke: the defaults and one candidate on 4 short episodes; the candidates' files go to a temporary folder)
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
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from autorl_nav.env.config import eval_params, make_config, make_params  # noqa: E402
from autorl_nav.env.env import NavEnv  # noqa: E402
from autorl_nav.env.world_cache import get_world  # noqa: E402
from autorl_nav.eval.episodes import rollout_batch, scenarios  # noqa: E402
from autorl_nav.policies.apf import APF_DEFAULTS, APFParams, apf_policy  # noqa: E402
from autorl_nav.policies.dwa import DWA_DEFAULTS, DWAParams, dwa_policy  # noqa: E402
from smoke import HELP, SMOKE  # noqa: E402

MAP, EPISODES, STEPS, TUNE_SEED = "train_gdc3_wing", 4 if SMOKE else 100, 20 if SMOKE else 500, 4_000_037
RANGES = {  # name: (low, high, log)
    "apf": {"attract": (0.3, 3.0, True), "repulse": (0.01, 2.0, True), "influence": (0.4, 2.5, False),
            "turn_gain": (0.5, 3.0, False), "slow_radius": (0.2, 1.5, False), "clearance_slow": (0.1, 1.0, False),
            "vortex": (0.0, 2.0, False)},
    "dwa": {"accel_v": (0.5, 2.5, False), "accel_w": (1.0, 6.0, False), "horizon": (0.8, 3.0, False),
            "heading": (0.1, 2.0, True), "clearance": (0.0, 1.5, False), "velocity": (0.0, 1.0, False),
            "progress": (0.1, 3.0, True), "clearance_cap": (0.5, 3.0, False), "margin": (0.02, 0.3, False),
            "stuck_speed": (0.0, 0.3, False)},
}
METHODS = {"apf": (APF_DEFAULTS, APFParams, apf_policy), "dwa": (DWA_DEFAULTS, DWAParams, dwa_policy)}


def candidates(method: str, n: int, seed: int) -> list[dict]:
    """The defaults, then n random points of the method's ranges (other fields at their defaults)."""
    defaults = METHODS[method][0]
    rng = np.random.default_rng(seed)
    out = [dict(defaults)]
    for _ in range(n):
        c = dict(defaults)
        for name, (lo, hi, log) in RANGES[method].items():
            c[name] = float(np.exp(rng.uniform(np.log(lo), np.log(hi))) if log else rng.uniform(lo, hi))
        out.append(c)
    return out


def score(method: str, cands: list[dict], chunk: int = 2 if SMOKE else 8) -> list[dict]:
    """Success, collision and timeout fractions of every candidate on the tuning episodes."""
    _, params_type, make = METHODS[method]
    cfg = make_config("p2p")
    env, params, world = NavEnv(cfg), make_params("p2p"), get_world(MAP)
    scns = scenarios(env, params, world, EPISODES, seed=TUNE_SEED)
    keys = jax.random.split(jax.random.key(TUNE_SEED + 1), EPISODES)
    strict = eval_params(params, STEPS)
    limits = jnp.broadcast_to(strict.max_steps, (EPISODES,))

    @jax.jit
    def run(p):
        tr = jax.vmap(lambda q: rollout_batch(env, make(cfg, q), strict, world, scns, keys, limits, STEPS))(p)
        return tr.success.mean(-1), jnp.any(tr.collision, -1).mean(-1)

    rows = []
    for i in tqdm(range(0, len(cands), chunk), desc=f"tune {method}", unit="chunk"):
        part = cands[i : i + chunk]
        part = part + [part[-1]] * (chunk - len(part))  # one compiled shape
        stacked = params_type(**{k: jnp.asarray([c[k] for c in part], jnp.float32) for k in params_type._fields})
        success, collision = (np.asarray(x) for x in run(stacked))
        for j, c in enumerate(cands[i : i + chunk]):
            rows.append({"params": c, "success": float(success[j]), "collision": float(collision[j]),
                         "timeout": float(1.0 - success[j] - collision[j])})
    return rows


def main() -> None:
    """Search each method, print its best, save all candidates."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", choices=("apf", "dwa", "both"), default="both")
    ap.add_argument("--candidates", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--smoke", action="store_true", help=HELP)
    args = ap.parse_args()
    methods = ("apf", "dwa") if args.method == "both" else (args.method,)
    if args.smoke:
        with tempfile.TemporaryDirectory() as tmp:
            tune(methods, 1, args.seed, Path(tmp))
    else:
        out = Path(__file__).parent / "out"
        out.mkdir(exist_ok=True)
        tune(methods, args.candidates, args.seed, out)


def tune(methods: tuple[str, ...], n: int, seed: int, out: Path) -> None:
    """Search each method with n random candidates; print its best, save all of them to out/tune_<method>.json."""
    for method in methods:
        t0 = time.perf_counter()
        rows = score(method, candidates(method, n, seed))
        (out / f"tune_{method}.json").write_text(json.dumps(rows, indent=1))
        best = max(rows, key=lambda r: (r["success"], -r["collision"]))
        print(json.dumps({"method": method, "candidates": len(rows), "defaults_success": rows[0]["success"],
                          "best": best, "episodes": EPISODES, "map": MAP, "wall_s": round(time.perf_counter() - t0)}))


if __name__ == "__main__":
    main()
