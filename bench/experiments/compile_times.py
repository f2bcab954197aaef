"""Seconds XLA takes to compile train()'s three programs for one population shape (fresh agent states, a chunk of
training, an evaluation), split over the CPU cores as train() splits it; prints one JSON line. Every process
compiles each shape once, unless AUTORL_NAV_XLA_CACHE=1 keeps the programs on disk.

Run from the repository root: python bench/experiments/compile_times.py [task] [K]
(defaults p2p 16; about 30 s on 2 idle cores; --smoke: 2 agents, a small replay memory)
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

sys.path[:0] = [str(Path(__file__).resolve().parents[i]) for i in (2, 1)]  # the repository root, then bench/

import jax  # noqa: E402

from autorl_nav.train import loop  # noqa: E402
from autorl_nav.train.config import make_hparams, make_train_config, stack_hparams  # noqa: E402
from autorl_nav.train.devices import spread, use_cpu_cores  # noqa: E402
from autorl_nav.train.evaluate import eval_scenarios  # noqa: E402
from smoke import ARGS, SMOKE, TRAIN  # noqa: E402


def compile_s(jitted, *args) -> tuple[float, object]:
    """(seconds to lower and compile jitted for args, the compiled program)."""
    t = time.perf_counter()
    compiled = jitted.lower(*args).compile()
    return time.perf_counter() - t, compiled


def main() -> None:
    devices = use_cpu_cores()  # before JAX computes, as the CLI does
    task = ARGS[0] if len(ARGS) > 0 else "p2p"
    k = int(ARGS[1]) if len(ARGS) > 1 else 2 if SMOKE else 16
    cfg = make_train_config(task, **(TRAIN if SMOKE else {}))
    hp = stack_hparams([make_hparams(task) for _ in range(k)])
    world, eval_world = loop.worlds(cfg)
    scenarios = eval_scenarios(cfg, jax.tree.map(lambda a: a[0], hp.env), eval_world)
    sharding = loop.agent_sharding(cfg, k)
    hp, keys = spread((hp, jax.random.split(jax.random.key(0), k)), sharding)
    world, eval_world, scenarios = spread((world, eval_world, scenarios), sharding, replicate=True)
    init_s, init = compile_s(loop._init, cfg.for_chunk(), hp, world, keys, sharding)
    state = init(hp, world, keys)
    chunk_s, _ = compile_s(loop._chunk, cfg.for_chunk(), hp, world, state, sharding)
    eval_s, _ = compile_s(loop._evaluate, cfg.for_eval(), state.actor, hp.env, eval_world, scenarios)
    print(json.dumps(dict(task=task, population=k, devices=devices, init_s=round(init_s, 1),
                          chunk_s=round(chunk_s, 1), evaluate_s=round(eval_s, 1), jax=jax.__version__)))


if __name__ == "__main__":
    main()
