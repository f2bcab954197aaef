"""How alive the PF critic's 1-unit joint layer is at the end of a training run: the fraction of replay samples on
which the unit is active (> 0), per agent, read from a run directory's checkpoint.

python bench/experiments/pf_critic_unit.py RUN_DIR  # a run of `autorl-nav train --task pf` with the critic [62, 1]
python bench/experiments/pf_critic_unit.py --smoke  # a run of a few chunks, trained into a temporary folder first

Prints one JSON line per agent.

Where the unit is off, Q is constant and the actor gets no gradient (bench/experiments/README.md,
"pf_critic_unit.py")."""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

sys.path[:0] = [str(Path(__file__).resolve().parents[i]) for i in (2, 1)]  # the repository root, then bench/

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from autorl_nav.policies.networks import mlp, obs_scale  # noqa: E402
from autorl_nav.train.config import make_train_config  # noqa: E402
from autorl_nav.train.replay import Replay, sample  # noqa: E402
from smoke import HELP, TRAIN  # noqa: E402

SAMPLES = 8192


def active_fraction(ckpt, agent: int, history: int, scale: np.ndarray) -> float:
    """Fraction of SAMPLES replay (obs, action) pairs on which the critic's last hidden layer (width 1) is > 0."""
    rb = Replay(**{f: jnp.asarray(ckpt[f".replay.{f}"][agent]) for f in Replay._fields})
    batch = sample(rb, jax.random.key(0), SAMPLES, history)
    layer = lambda part, i: {k: ckpt[f".critic['{part}'][{i}]['{k}']"][agent] for k in ("w", "b")}
    h = jax.nn.relu(mlp([layer("embed", 0), layer("embed", 1)], batch.obs * scale))
    pre = mlp([layer("joint", 0), layer("joint", 1)], jnp.concatenate([h, batch.actions], -1))
    return float((pre > 0).mean())


def main() -> None:
    """Print one line per agent."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir", nargs="?", help="a run directory of autorl-nav train --task pf (not with --smoke)")
    p.add_argument("--smoke", action="store_true", help=HELP)
    args = p.parse_args()
    if args.smoke == bool(args.run_dir):
        p.error("give RUN_DIR or --smoke")
    if args.run_dir:
        report(args.run_dir)
        return
    from autorl_nav.train.config import make_hparams, stack_hparams
    from autorl_nav.train.loop import train

    with tempfile.TemporaryDirectory() as tmp:
        train(make_train_config("pf", **TRAIN), stack_hparams([make_hparams("pf")]),
              jax.random.split(jax.random.key(0), 1), out_dir=tmp, progress=False)
        report(tmp)


def report(run_dir: str) -> None:
    """Print one JSON line per agent of the run's checkpoint: how often its 1-unit layer is active."""
    ckpt = np.load(f"{run_dir}/checkpoint.npz")
    cfg = make_train_config("pf")
    for agent in range(ckpt[".replay.frames"].shape[0]):
        frac = active_fraction(ckpt, agent, cfg.env.history, obs_scale(cfg.env))
        print(json.dumps({"agent": agent, "active_fraction": round(frac, 4), "samples": SAMPLES}))


if __name__ == "__main__":
    main()
