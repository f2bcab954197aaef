"""Peak resident memory of training a population of paper-P2P agents with full-size replay memories (the issue's
16 agents x 10^6 transitions) split over the CPU cores, against what replay_bytes says the replays take; prints one
JSON line.

Run from the repository root: python bench/experiments/population_memory.py [K] [transitions per agent] [replay dtype]
(defaults 16 1000000 float32; 1-2 min on 2 CPU cores, most of it compiling; --smoke: 2 agents x 2000)
"""

from __future__ import annotations

import json
import resource
import sys
import time
from pathlib import Path

sys.path[:0] = [str(Path(__file__).resolve().parents[i]) for i in (2, 1)]  # the repository root, then bench/

import jax  # noqa: E402

from autorl_nav.train.config import make_hparams, make_train_config, stack_hparams  # noqa: E402
from autorl_nav.train.devices import use_cpu_cores  # noqa: E402
from autorl_nav.train.loop import train  # noqa: E402
from autorl_nav.train.replay import replay_bytes  # noqa: E402
from smoke import ARGS, SMOKE  # noqa: E402


def main() -> None:
    devices = use_cpu_cores()  # before JAX computes, as the CLI does
    k = int(ARGS[0]) if len(ARGS) > 0 else 2 if SMOKE else 16
    transitions = int(ARGS[1]) if len(ARGS) > 1 else 2_000 if SMOKE else 1_000_000
    dtype = ARGS[2] if len(ARGS) > 2 else "float32"
    cfg = make_train_config("p2p", buffer_size=transitions, replay_dtype=dtype, learning_starts=0, iters_per_chunk=2,
                            total_steps=3 * 2 * 8, eval_every=10**9, eval_episodes=4)  # 3 chunks, one evaluation
    hp = stack_hparams([make_hparams("p2p") for _ in range(k)])
    t = time.perf_counter()
    train(cfg, hp, jax.random.split(jax.random.key(0), k), progress=False)
    per_agent = replay_bytes(cfg.n_envs, cfg.capacity_per_env, cfg.env.frame_dim, cfg.env.history, frame_dtype=dtype)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux reports KiB
    print(json.dumps(dict(population=k, transitions_per_agent=transitions, replay_dtype=dtype, devices=devices,
                          replay_gb=round(k * per_agent / 1e9, 2), peak_rss_gb=round(peak / 1e9, 2),
                          wall_s=round(time.perf_counter() - t, 1))))


if __name__ == "__main__":
    main()
