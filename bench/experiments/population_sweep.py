"""Population sweep: one DDPG population whose agents differ in traced hyperparameters, P2P in train_gdc3_wing,
under a wall-clock budget; prints each agent's held-out success and collision curves.

Usage (from the repository root):
  python bench/experiments/population_sweep.py "[dict(actor_lr=3e-4, critic_lr=3e-4), dict(gamma=0.98)]" 12
  python bench/experiments/population_sweep.py "[dict()]*3" 60 eval_every=25000 total_steps=150000 "critic_embed=()" \
      "critic_joint=(50,20,10,10)"
The first argument is a Python list of make_hparams keyword dicts (one agent each; env fields such as reward
or goal_min_dist go to make_params), the second the budget in minutes; then static TrainConfig overrides k=v.
With --smoke and no arguments: 2 default agents train a few chunks.
"""

from __future__ import annotations

import ast
import json
import sys
import tempfile
from pathlib import Path

sys.path[:0] = [str(Path(__file__).resolve().parents[i]) for i in (2, 1)]  # the repository root, then bench/

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from autorl_nav.train.config import make_hparams, make_train_config, stack_hparams  # noqa: E402
from autorl_nav.train.devices import use_cpu_cores  # noqa: E402
from autorl_nav.train.loop import train  # noqa: E402
from smoke import ARGS, SMOKE, TRAIN  # noqa: E402


def main() -> None:
    use_cpu_cores()  # before JAX computes: the population split over the cores (train.devices)
    args = ARGS or (["[dict()]*2", "10"] if SMOKE else [])
    variants, minutes = eval(args[0], {"dict": dict}), float(args[1])  # a list of dicts, by design
    static = {k: ast.literal_eval(v) for k, v in (kv.split("=", 1) for kv in args[2:])}
    cfg = make_train_config("p2p", **{**dict(map="train_gdc3_wing", total_steps=10**9, eval_every=50_000,
                                             eval_episodes=100), **(TRAIN if SMOKE else {}), **static})
    hp = stack_hparams([make_hparams("p2p", **v) for v in variants])
    keys = jax.vmap(jax.random.key)(jnp.arange(len(variants)))
    with tempfile.TemporaryDirectory() as out:
        res = train(cfg, hp, keys, out_dir=out, max_wall_s=minutes * 60, progress=False)
    for i, v in enumerate(variants):
        print(json.dumps({"agent": i, "hparams": v, "env_steps": res.eval_steps.tolist(),
                          "success": np.round(res.curves["success"][:, i], 3).tolist(),
                          "collision": np.round(res.curves["collision"][:, i], 3).tolist()}))


if __name__ == "__main__":
    main()
