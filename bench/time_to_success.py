"""Time to success: our learners (the hand-tuned DDPG, PPO, DDPG with the parallel-environment options; a population
of seeds each) against SB3 DDPG on P2P in train_gdc3_wing.

Prints one JSON line per method: held-out success against wall-clock time and env steps, the time to the
paper's hand-tuned training figure (0.54), and the final success with its spread over seeds. Writes
bench/out/time_to_success_<M>min.png. Usage: python bench/time_to_success.py [--minutes 30] [--seeds 3] [--algo ddpg,ppo,ddpg-parallel] [--ppo-lr LR] [--no-sb3] [--backend torch]
                                       [--widths A0,A1,A2/E0,E1/J0,J1 --tag _wide] [--ours-from LINES.jsonl]
                                       [--target-noise 0.2] [--n-step 1] [--buffer-size 200000] [--sb3-seed 1] [--sb3-threads 1]
                                       [--sb3-nets stock] [--sb3-envs 1] [--sb3-preact-penalty]
                                       [--checkpoint-minutes 0] [--smoke]
(--smoke: one evaluation of each method after a few hundred steps, short episodes, the figure in a temporary folder)
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from autorl_nav.env.config import eval_params, make_params  # noqa: E402
from autorl_nav.env.env import NavEnv  # noqa: E402
from autorl_nav.train.config import (PARALLEL_DDPG, TrainConfig, make_hparams, make_train_config,  # noqa: E402
                                     stack_hparams)
from autorl_nav.train.widths import NetworkWidths, parse_widths  # noqa: E402
from autorl_nav.train.evaluate import eval_scenarios  # noqa: E402
from autorl_nav.train.devices import use_cpu_cores  # noqa: E402
from autorl_nav.train.loop import train, worlds  # noqa: E402
from autorl_nav.train.ppo import make_ppo_hparams  # noqa: E402
from smoke import HELP, SMOKE, TRAIN  # noqa: E402

TARGET = 0.54  # the paper's hand-tuned P2P training objective
LEARNERS = ("ddpg", "ppo", "ddpg-parallel")  # ours; SB3's DDPG runs after them unless --no-sb3
MAP = "train_gdc3_wing"
EVAL_EPISODES, EVAL_STEPS = (TRAIN["eval_episodes"], TRAIN["eval_max_steps"]) if SMOKE else (100, 500)  # held-out
# episodes per evaluation of each method, SB3's episode limit [steps]
SMOKE_TRAIN = {k: v for k, v in TRAIN.items() if k not in ("total_steps", "eval_every")} if SMOKE else {}
SMOKE_PPO = dict(n_envs=8, rollout_steps=8, minibatches=2, iters_per_chunk=1,  # 64 steps a chunk
                 eval_max_steps=TRAIN["eval_max_steps"]) if SMOKE else {}
SMOKE_PARALLEL = dict(n_envs=8, batch_size=64) if SMOKE else {}  # ddpg-parallel's smoke: 8 environments


def first_time(points: list[tuple[float, int, float]], target: float):
    """(wall_s, env_steps) of the first evaluation at or above target, else None."""
    return next(((w, s) for w, s, v in points if v >= target), None)


def widths_suffix(widths: NetworkWidths | None) -> str:
    """'-A0xA1xA2-E0xE1-J0xJ1' of non-default widths, '' for the paper's."""
    if not widths:
        return ""
    return "-" + widths.text().replace(",", "x").replace("/", "-")


def defaults_suffix(n_step: int, buffer_size: int) -> str:
    """'-nstepN-bufferM' for the settings that differ from TrainConfig's defaults, '' where none does."""
    return ((f"-nstep{n_step}" if n_step != TrainConfig.n_step else "")
            + (f"-buffer{buffer_size}" if buffer_size != TrainConfig.buffer_size else ""))


def learner_settings(algo: str, preset: str, backend: str, n_step: int, buffer_size: int, target_noise: float,
                     ppo_lr: float | None = None):
    """(TrainConfig overrides, one agent's hparams) of a learner: DDPG's replay and update settings, PPO's
    defaults (they have no replay memory; the others are DDPG's; ppo_lr None: make_ppo_hparams'), or
    parallel-environment DDPG's (PARALLEL_DDPG, target noise 0.2)."""
    if algo == "ppo":
        return {"algo": "ppo", **SMOKE_PPO}, make_ppo_hparams(make_params("p2p", preset),
                                                            **({} if ppo_lr is None else {"lr": ppo_lr}))
    if algo == "ddpg-parallel":
        return ({**PARALLEL_DDPG, "buffer_size": buffer_size, **SMOKE_TRAIN, **SMOKE_PARALLEL},
                make_hparams("p2p", preset, target_noise=0.2))
    return ({**dict(update_backend=backend, n_step=n_step, buffer_size=buffer_size), **SMOKE_TRAIN},
            make_hparams("p2p", preset, target_noise=target_noise))


def run_ours(presets: list[str], seeds: int, minutes: float, eval_every: int, backend: str = "jax",
             widths: NetworkWidths | None = None, target_noise: float = 0.0, n_step: int = TrainConfig.n_step,
             buffer_size: int = TrainConfig.buffer_size, checkpoint_every_s: float | None = 600.0,
             algo: str = "ddpg", ppo_lr: float | None = None) -> list[dict]:
    """One population of the learner `algo` holding `seeds` agents per preset (the presets share every static setting, so they train
    side by side in one compiled program, split over the cores when their count divides the population) under a
    wall-clock budget; one result per preset, whose points are (wall_s, env steps per agent, mean success over its
    seeds). Wall-clock is that of the whole population, checkpoint writes included (checkpoint_every_s as
    train()'s; the runs until 2026-12-22 afternoon wrote one, replay memories included, at every evaluation)."""
    settings = {p: learner_settings(algo, p, backend, n_step, buffer_size, target_noise, ppo_lr) for p in presets}
    base = dict(map=MAP, total_steps=eval_every if SMOKE else 10**9, eval_every=eval_every, eval_episodes=EVAL_EPISODES)
    cfgs = {make_train_config("p2p", p, widths, **{**base, **settings[p][0]}) for p in presets}
    if len(cfgs) != 1:
        raise SystemExit(f"presets {presets} differ in static settings; run them one at a time")
    cfg = cfgs.pop()
    hp = stack_hparams([settings[p][1] for p in presets for _ in range(seeds)])
    keys = jax.vmap(jax.random.key)(jnp.arange(len(presets) * seeds))
    with tempfile.TemporaryDirectory() as tmp:
        res = train(cfg, hp, keys, out_dir=tmp, max_wall_s=minutes * 60, checkpoint_every_s=checkpoint_every_s)
        wall = {}  # env steps -> wall-clock seconds of that evaluation (the latest agent's row)
        for r in csv.DictReader((Path(tmp) / "eval.csv").open()):
            wall[int(r["env_steps"])] = max(wall.get(int(r["env_steps"]), 0.0), float(r["wall_s"]))
    if algo == "ddpg":
        suffix = (("" if backend == "jax" else f"-{backend}") + widths_suffix(widths)
                  + (f"-smooth{target_noise:g}" if target_noise else "") + defaults_suffix(n_step, buffer_size))
    else:
        suffix = widths_suffix(widths) + (f"-lr{ppo_lr:g}" if algo == "ppo" and ppo_lr is not None else "")
    out = []
    for j, preset in enumerate(presets):
        per_seed = res.curves["success"][:, j * seeds:(j + 1) * seeds]  # (T, seeds)
        points = [(wall[int(s)], int(s), float(v)) for s, v in zip(res.eval_steps, per_seed.mean(1))]
        out.append({"method": f"ours-{algo}-{preset}{suffix}", "algo": algo, "seeds": seeds,
                    "population": len(presets) * seeds,
                    "points": points, "final_success_std": float(per_seed[-1].std()),
                    "final_per_seed": per_seed[-1].tolist(), "best_per_seed": per_seed.max(0).tolist(),
                    "curve_per_seed": per_seed.T.round(3).tolist()})
    return out


def sb3_success(model, cfg, params, world, scenarios, steps: int) -> dict:
    """Success of an SB3 policy on our held-out scenarios under evaluation rules (all episodes in one batch), with
    the fraction of episodes that ended in a collision and of steps whose action has a component at its bound."""
    env = NavEnv(cfg.env)
    strict = eval_params(params, steps)
    n = scenarios.pose.shape[0]
    keys = jax.random.split(jax.random.key(7), n)
    state, obs = jax.vmap(env.reset_to, in_axes=(0, None, None, 0))(keys, strict, world, scenarios)
    step = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None, None)))
    success, collided, ended = np.zeros(n, bool), np.zeros(n, bool), np.zeros(n, bool)
    saturated, active = 0, 0
    for t in range(steps):
        action, _ = model.predict(np.asarray(obs), deterministic=True)
        at_bound = (np.abs(model.policy.scale_action(action)) > 0.99).any(1)
        saturated, active = saturated + int((at_bound & ~ended).sum()), active + int((~ended).sum())
        state, obs, r, te, tr, info = step(jax.random.split(jax.random.key(t), n), state, jnp.asarray(action), strict, world)
        success |= ~ended & np.asarray(info.success)
        collided |= ~ended & np.asarray(info.collision)
        ended |= np.asarray(te | tr)
        if ended.all():
            break
    return {"success": float(success.mean()), "collided": float(collided.mean()),
            "saturated_steps": round(saturated / max(active, 1), 3)}


def run_sb3(minutes: float, eval_every: int, widths: NetworkWidths | None = None, n_step: int = TrainConfig.n_step,
            seed: int = 0, threads: int = 2, nets: str = "ours", n_envs: int | None = None,
            preact_penalty: bool = False, buffer_size: int = TrainConfig.buffer_size) -> dict:
    """SB3 DDPG set up as ours (bench/sb3_ddpg.py: nets "ours" or "stock", n_envs default ours, optionally our
    tanh-input penalty) under the same wall-clock budget; seed is SB3's, threads torch's intra-op threads."""
    import gymnasium as gym
    import torch

    import autorl_nav  # noqa: F401
    from sb3_ddpg import sb3_ddpg

    torch.set_num_threads(threads)
    cfg = make_train_config("p2p", widths=widths, **{**dict(map=MAP, eval_episodes=EVAL_EPISODES, n_step=n_step,
                                                           buffer_size=buffer_size), **SMOKE_TRAIN})
    hp = make_hparams("p2p")  # our defaults (SB3 uses one learning rate for both nets and has no tanh-input penalty)
    params = hp.env
    world, eval_world = worlds(cfg)
    scenarios = eval_scenarios(cfg, params, eval_world)
    model = sb3_ddpg(cfg, hp, lambda: gym.make("autorl_nav/P2P-v0", map=MAP), n_envs, nets, seed, preact_penalty)
    n_envs = model.n_envs
    t0, spent_eval, points, diagnostics = time.perf_counter(), 0.0, [], []
    while time.perf_counter() - t0 - spent_eval < minutes * 60:
        model.learn(total_timesteps=eval_every, reset_num_timesteps=False)
        e0 = time.perf_counter()
        diagnostics.append(sb3_success(model, cfg, params, eval_world, scenarios, EVAL_STEPS))
        points.append((round(e0 - t0 - spent_eval, 1), model.num_timesteps, diagnostics[-1]["success"]))
        spent_eval += time.perf_counter() - e0
        print(f"[sb3] {points[-1]} {diagnostics[-1]}", file=sys.stderr, flush=True)
    name = ("sb3-ddpg" + ("" if nets == "ours" else "-stock-nets") + ("-preact-penalty" if preact_penalty else "")
            + widths_suffix(widths)
            + defaults_suffix(n_step, buffer_size)
            + (f"-envs{n_envs}" if n_envs != cfg.n_envs else ""))
    return {"method": name, "seeds": 1, "seed": seed, "n_steps": n_step, "nets": nets, "n_envs": n_envs,
            "preact_penalty": float(hp.preact_penalty) * preact_penalty,
            "points": points, "collided": [d["collided"] for d in diagnostics],
            "saturated_steps": [d["saturated_steps"] for d in diagnostics],
            "eval_time_excluded_s": round(spent_eval, 1)}


def plot(results: list[dict], out: Path) -> None:
    """Success against wall-clock minutes, one line per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for r in results:
        w, _, v = np.array(r["points"]).T
        ax.plot(w / 60, v, marker="o", ms=3, label=f"{r['method']} ({r['seeds']} seed{'s' * (r['seeds'] > 1)})")
    ax.axhline(TARGET, ls="--", color="gray", label="paper hand-tuned (0.54)")
    ax.set_xlabel("wall-clock [min], 2 CPU cores")
    ax.set_ylabel("held-out success (0.25 m, first collision ends)")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)


def main() -> None:
    """Run the methods one after the other (never side by side: they share the 2 cores)."""
    use_cpu_cores()  # before JAX computes: the population split over the cores (train.devices)
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--minutes", type=float, default=30.0)
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--eval-every", type=int, default=25_000)
    p.add_argument("--presets", default="default,paper")
    p.add_argument("--algo", default="ddpg",
                   help=f"our learners, one after the other, comma-separated: {', '.join(LEARNERS)} (e.g. ppo,ddpg-parallel)")
    p.add_argument("--no-sb3", action="store_true")
    p.add_argument("--ppo-lr", type=float, help="PPO's Adam learning rate (default: make_ppo_hparams')")
    p.add_argument("--backend", choices=("jax", "torch"), default="jax", help="our update backend")
    p.add_argument("--widths", help="network widths 'A0,A1,A2/E0,E1/J0,J1' for both methods (default: the paper's)")
    p.add_argument("--target-noise", type=float, default=0.0, help="our TD3 target smoothing sigma (0: DDPG)")
    p.add_argument("--n-step", type=int, default=TrainConfig.n_step,
                   help="n-step returns of both methods (default: TrainConfig's; 1: DDPG's one-step target)")
    p.add_argument("--buffer-size", type=int, default=TrainConfig.buffer_size,
                   help="replay transitions per agent of both methods (default: TrainConfig's; 200000 before 2026-12-22)")
    p.add_argument("--sb3-seed", type=int, default=0, help="SB3's seed")
    p.add_argument("--sb3-threads", type=int, default=2, help="torch threads of SB3 (1 when two runs share the cores)")
    p.add_argument("--sb3-nets", choices=("ours", "stock"), default="ours",
                   help="SB3's networks: ours (bench/sb3_ddpg.py) or its MlpPolicy of the same widths")
    p.add_argument("--sb3-envs", type=int, help="SB3's parallel environments (default: ours, TrainConfig.n_envs)")
    p.add_argument("--sb3-preact-penalty", action="store_true", help="give SB3 our tanh-input penalty (a diagnosis)")
    p.add_argument("--checkpoint-minutes", type=float, default=10.0,
                   help="minutes between our checkpoints, as autorl-nav train's (0: every evaluation, as before)")
    p.add_argument("--tag", default="", help="suffix of the figure's file name")
    p.add_argument("--ours-from", type=Path, help="take our lines from this earlier output instead of training again")
    p.add_argument("--smoke", action="store_true", help=HELP)
    args = p.parse_args()
    if args.smoke:
        args.seeds, args.presets, args.minutes, args.eval_every = 1, "default", 0.01, 64  # one chunk of 8 envs
    widths = parse_widths(args.widths)
    if not args.algo or set(args.algo.split(",")) - set(LEARNERS):
        raise SystemExit(f"--algo: a comma-separated list of {', '.join(LEARNERS)}, got {args.algo!r}")
    if args.ours_from:
        results = [r for r in map(json.loads, args.ours_from.read_text().splitlines()) if r["method"].startswith("ours")]
    else:
        results = [r for algo in args.algo.split(",")
                   for r in run_ours(args.presets.split(","), args.seeds, args.minutes, args.eval_every, args.backend,
                                     widths, args.target_noise, args.n_step, args.buffer_size,
                                     60 * args.checkpoint_minutes, algo, args.ppo_lr)]
    if not args.no_sb3:
        results.append(run_sb3(args.minutes, args.eval_every, widths, args.n_step, args.sb3_seed, args.sb3_threads,
                               args.sb3_nets, args.sb3_envs, args.sb3_preact_penalty, args.buffer_size))
    for r in results:
        hit = first_time(r["points"], TARGET)
        wall, steps = r["points"][-1][:2]
        print(json.dumps({"method": r["method"], "seeds": r["seeds"], "budget_min": args.minutes,
                          "algo": r.get("algo", "sb3"),
                          "budget_minutes": args.minutes, "env_steps_per_s": round(steps / wall),
                          "minutes_to_0.54": round(hit[0] / 60, 2) if hit else None,
                          "success_at_budget": r["points"][-1][2],
                          "success_at_budget_se": (r["final_success_std"] / (r["seeds"] - 1) ** 0.5  # over the seeds
                                                   if r["seeds"] > 1 else None),
                          "final_success": r["points"][-1][2], "final_env_steps": r["points"][-1][1],
                          "time_to_0.54_s": hit[0] if hit else None, "steps_to_0.54": hit[1] if hit else None,
                          **{k: v for k, v in r.items() if k not in ("method", "seeds")}}))
    name = f"time_to_success_{args.minutes:g}min{args.tag}.png"
    if args.smoke:
        with tempfile.TemporaryDirectory() as tmp:
            plot(results, Path(tmp) / name)
    else:
        plot(results, ROOT / "bench" / "out" / name)


if __name__ == "__main__":
    main()
