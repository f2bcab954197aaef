"""The AutoRL search end to end: the quick P2P preset (or another) in train_gdc3_wing on this machine.

Prints one JSON line: wall-clock, trials, trials per hour, the best policy's true objective and the hand-tuned
trial's, both re-evaluated on the same fresh held-out episodes, with standard errors. Appends it to
bench/out/autorl_<preset>.jsonl and keeps the search directory in bench/out/autorl_<preset>[_pf][_halving<ETA>]/
(plots, trials.csv). With --halving ETA the search runs successive halving and the line says how many env steps it
trained. With --algo ppo every trial trains PPO with the preset's PPO budget (search/presets.py), into
bench/out/autorl_<preset>_ppo/. Usage: python bench/autorl_quick.py [--preset quick|standard] [--algo ddpg|ppo]
[--task p2p|pf] [--widths A/E/J] [--workers 1] [--seed 0] [--halving ETA] [--smoke]
(--smoke: a tiny search of the preset's shape, 4 reward trials and 1 width trial of a few hundred steps, in a temporary
folder; nothing is appended)
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from autorl_nav.search.autorl import Search, SearchSettings  # noqa: E402
from autorl_nav.search.executors import LocalExecutor  # noqa: E402
from autorl_nav.search.presets import get_preset  # noqa: E402
from autorl_nav.train.widths import parse_widths  # noqa: E402
from smoke import HELP, TRAIN  # noqa: E402

# the tiny search of --smoke: one generation of reward trials, the seeded width trial, short evaluations
SMOKE_PRESET = dict(phase1_trials=4, phase2_trials=1, generation=4, population=4, steps=TRAIN["total_steps"],
                    n_envs=4, buffer_size=TRAIN["buffer_size"], eval_every=TRAIN["eval_every"],
                    eval_episodes=TRAIN["eval_episodes"], eval_max_steps=TRAIN["eval_max_steps"], reeval_top=1,
                    reeval_episodes=TRAIN["eval_episodes"])


def main() -> None:
    """Run the search in a fresh directory and print its figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--algo", default="ddpg", choices=("ddpg", "ppo"), help="the learner every trial trains")
    ap.add_argument("--task", default="p2p")
    ap.add_argument("--map", default="train_gdc3_wing")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--halving", type=int, default=1, metavar="ETA", help="successive halving (1: off)")
    ap.add_argument("--widths", help="phase 1's networks, as autorl-nav search --widths (PF: 323,47,560/522,41/62)")
    ap.add_argument("--smoke", action="store_true", help=HELP)
    args = ap.parse_args()
    if args.smoke:
        with tempfile.TemporaryDirectory() as tmp:
            run(args, Path(tmp) / "search", get_preset(args.preset, args.algo, halving=args.halving, **SMOKE_PRESET))
        return
    task = "" if args.task == "p2p" else f"_{args.task}"
    algo = "" if args.algo == "ddpg" else f"_{args.algo}"
    out = ROOT / "bench" / "out" / f"autorl_{args.preset}{task}{algo}{f'_halving{args.halving}' if args.halving > 1 else ''}"
    shutil.rmtree(out, ignore_errors=True)
    line = run(args, out, get_preset(args.preset, args.algo, halving=args.halving))
    with (ROOT / "bench" / "out" / f"autorl_{args.preset}.jsonl").open("a") as f:
        f.write(json.dumps(line) + "\n")


def run(args, out: Path, preset) -> dict:
    """Search into out with the command line's settings and the given preset; print and return its JSON line."""
    settings = SearchSettings(task=args.task, map=args.map, preset=preset, out_dir=str(out), seed=args.seed,
                              widths=parse_widths(args.widths))
    executor = LocalExecutor(args.workers)
    try:
        summary = Search(settings).run(executor)
    finally:
        executor.close()
    n = settings.preset.phase1_trials + settings.preset.phase2_trials
    w1, w2 = summary["phase1"], summary["phase2"]
    line = {"preset": args.preset, "algo": args.algo, "task": args.task, "map": args.map, "workers": args.workers, "seed": args.seed,
            "halving": args.halving, "widths": args.widths, "env_steps_trained": summary["env_steps_trained"],
            "env_steps_without_halving": summary["env_steps_without_halving"],
            "wall_s": summary["wall_s_this_run"], "trials": n,
            "trials_per_hour": round(3600 * n / summary["wall_s_this_run"], 1),
            "steps_per_trial": settings.preset.steps, "reeval_episodes": w1["reeval_episodes"],
            "best_true_objective": w2["reeval"]["objective"], "best_true_objective_se": w2["reeval"]["objective_se"],
            "phase1_winner_true_objective": w1["reeval"]["objective"],
            "phase1_winner_true_objective_se": w1["reeval"]["objective_se"],
            "hand_tuned_true_objective": w1["seeded_reeval"]["objective"],
            "hand_tuned_true_objective_se": w1["seeded_reeval"]["objective_se"],
            "phase1_winner": w1["number"], "phase2_winner": w2["number"]}
    print(json.dumps(line))
    return line


if __name__ == "__main__":
    main()
