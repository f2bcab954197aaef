"""Ship a training run's best policy as a bundled pretrained one (`p2p`, `pf`): the agent with the best validation
objective, its training command in its meta, and the run's validation curve as a figure for docs/pretrained.md.

    python bench/ship_pretrained.py --run runs/pretrained_p2p --name p2p \
        --command "autorl-nav train --algo ppo ... --out runs/pretrained_p2p"

Writes autorl_nav/policies/bundled/pretrained_<name>.{npz,json}, docs/img/pretrained_<name>_validation.{png,svg},
and the run's eval.csv and config.json to bench/out/pretrained_<name>/.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autorl_nav.plots import plot_learning_curves  # noqa: E402
from autorl_nav.policies.saved import BUNDLED, BUNDLED_FILES, load_policy, save_policy  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def best_agent(run: Path) -> Path:
    """The run's policies/agent_<i>_best stem with the highest validation objective (ties: the lowest i)."""
    stems = sorted(run.glob("policies/agent_*_best.json"), key=lambda p: int(p.stem.split("_")[1]))
    if not stems:
        raise SystemExit(f"{run}: no policies/agent_<i>_best.json (is it a finished training run?)")
    scored = [(load_policy(p.with_suffix("")).meta.get("objective", float("-inf")), -i, p.with_suffix(""))
              for i, p in enumerate(stems)]
    return max(scored)[2]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, required=True, help="a finished autorl-nav train run directory")
    ap.add_argument("--name", required=True, choices=["p2p", "pf"], help="the registry name it ships under")
    ap.add_argument("--command", required=True, help="the training command, kept in the policy's meta")
    args = ap.parse_args()
    stem = best_agent(args.run)
    actor = load_policy(stem)
    task = actor.config.get("task")
    if task != args.name:
        raise SystemExit(f"{stem}: a {task} policy, not {args.name}")
    config = json.loads((args.run / "config.json").read_text())
    meta = {**actor.meta, "training_command": args.command, "training_config": config}
    out = BUNDLED / BUNDLED_FILES[args.name]
    save_policy(out, [(w, b) for w, b in actor.layers], actor.obs_scale, actor.action_low, actor.action_high,
                actor.config, meta)
    figure = plot_learning_curves(args.run / "eval.csv", ROOT / "docs" / "img" / f"pretrained_{args.name}_validation",
                                  metrics=("success", "reversals"))
    record = ROOT / "bench" / "out" / f"pretrained_{args.name}"
    record.mkdir(parents=True, exist_ok=True)
    for name in ("eval.csv", "config.json"):  # the validation curve's numbers and the run's whole config
        shutil.copy(args.run / name, record / name)
    print(json.dumps({"shipped": str(out), "from": str(stem), "objective": actor.meta.get("objective"),
                      "env_steps": actor.meta.get("env_steps"), "figure": [str(p) for p in figure]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
