"""Ship a training run's best policy as a bundled pretrained one (`p2p`, `pf`): the agent with the best validation
objective, its training command in its meta, and the run's validation curve as a figure for docs/pretrained.md.

    python bench/ship_pretrained.py --run runs/pretrained_p2p --name p2p \
        --command "autorl-nav train --algo ppo ... --out runs/pretrained_p2p"

Writes autorl_nav/policies/bundled/pretrained_<name>.{npz,json}, docs/img/pretrained_<name>_validation.{png,svg},
and the run's eval.csv and config.json to bench/out/pretrained_<name>/.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import shutil
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autorl_nav.plots import plot_learning_curves  # noqa: E402
from autorl_nav.policies.saved import BUNDLED, BUNDLED_FILES, NumpyActor, load_policy, save_policy  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def best_agent(run: Path) -> tuple[Path, NumpyActor]:
    """(stem, actor) of the run's policies/agent_<i>_best with the highest validation objective (ties: the lowest i)."""
    stems = sorted((p.with_suffix("") for p in run.glob("policies/agent_*_best.json")),
                   key=lambda p: int(p.name.split("_")[1]))
    if not stems:
        raise SystemExit(f"{run}: no policies/agent_<i>_best.json (is it a finished training run?)")
    actors = [load_policy(p) for p in stems]
    best = max(range(len(stems)), key=lambda i: (actors[i].meta.get("objective", float("-inf")), -i))
    return stems[best], actors[best]


def ship(run: Path, name: str, command: str, bundled: Path, figures: Path, record: Path) -> dict:
    """Ship run's best agent as bundled/<name's file>, its validation curve into figures/, its eval.csv and
    config.json into record/; the JSON line printed."""
    stem, actor = best_agent(run)
    task = actor.config.get("task")
    if task != name:
        raise SystemExit(f"{stem}: a {task} policy, not {name}")
    config = json.loads((run / "config.json").read_text())
    meta = {**actor.meta, "training_command": command, "training_config": config}
    out = bundled / BUNDLED_FILES[name]
    save_policy(out, [(w, b) for w, b in actor.layers], actor.obs_scale, actor.action_low, actor.action_high,
                actor.config, meta)
    figure = plot_learning_curves(run / "eval.csv", figures / f"pretrained_{name}_validation",
                                  metrics=("success", "reversals"))
    record.mkdir(parents=True, exist_ok=True)
    for file in ("eval.csv", "config.json"):  # the validation curve's numbers and the run's whole config
        shutil.copy(run / file, record / file)
    return {"shipped": str(out), "from": str(stem), "objective": actor.meta.get("objective"),
            "env_steps": actor.meta.get("env_steps"), "figure": [str(p) for p in figure]}


def smoke() -> dict:
    """A tiny PPO run shipped into a temporary directory: the whole path, nothing written into the package."""
    from autorl_nav.cli import main as cli

    tmp = Path(tempfile.mkdtemp())
    command = ["train", "--algo", "ppo", "--scatter", "1", "--no-reverse", "--n-envs", "16", "--rollout-steps", "8",
               "--minibatches", "2", "--steps", "512", "--eval-every", "256", "--eval-episodes", "4",
               "--out", str(tmp / "run")]
    with contextlib.redirect_stdout(sys.stderr):
        if cli(command):
            raise SystemExit("the smoke run's training failed")
    return ship(tmp / "run", "p2p", "autorl-nav " + " ".join(command), tmp, tmp, tmp / "record")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, help="a finished autorl-nav train run directory")
    ap.add_argument("--name", choices=["p2p", "pf"], help="the registry name it ships under")
    ap.add_argument("--command", help="the training command, kept in the policy's meta")
    ap.add_argument("--smoke", action="store_true", help="train a tiny run and ship it into a temporary directory")
    args = ap.parse_args()
    if args.smoke:
        print(json.dumps(smoke()))
        return 0
    if not (args.run and args.name and args.command):
        ap.error("--run, --name and --command are required (or --smoke)")
    print(json.dumps(ship(args.run, args.name, args.command, BUNDLED, ROOT / "docs" / "img",
                          ROOT / "bench" / "out" / f"pretrained_{args.name}")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
