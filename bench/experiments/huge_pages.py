"""Paired A/B of the replay memory on transparent huge pages: two copies of one K-agent population with a full
replay memory, one advised (huge_pages.advise_huge_pages) and one not, trained by the same compiled chunk in
alternating calls; prints one JSON line with ms per iteration of each and their ratio per pair.

Run from the repository root: python bench/experiments/huge_pages.py [K] [PAIRS]
(defaults 16 and 12; ~3 min on 2 CPU cores;
K = 8 under `taskset -c 0` times one core; --smoke: 2 agents, a small replay memory, 1 pair of short calls)
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path

sys.path[:0] = [str(Path(__file__).resolve().parents[i]) for i in (2, 1)]  # the repository root, then bench/

from autorl_nav.train.devices import use_cpu_cores  # noqa: E402
from smoke import ARGS, SMOKE, TRAIN  # noqa: E402

ITERS_PER_CALL = 2 if SMOKE else 50


def main() -> None:
    k = int(ARGS[0]) if len(ARGS) > 0 else 2 if SMOKE else 16
    pairs = int(ARGS[1]) if len(ARGS) > 1 else 1 if SMOKE else 12
    devices = use_cpu_cores()
    import jax
    import train_throughput as tt

    from autorl_nav.train.config import make_train_config
    from autorl_nav.train.devices import placed_like
    from autorl_nav.train.huge_pages import advise_huge_pages
    from autorl_nav.train.loop import run_chunk, worlds

    cfg = make_train_config("p2p", learning_starts=0, iters_per_chunk=ITERS_PER_CALL,
                            **({"buffer_size": TRAIN["buffer_size"]} if SMOKE else {}))
    world, _ = worlds(cfg)
    hp, world, first, sharding = tt.population(k, cfg, world)
    first, _ = run_chunk(cfg, hp, world, first, sharding)  # compiles
    full = placed_like(tt.prefill(first, cfg), first)
    del first
    copy = lambda s: placed_like(jax.tree.map(lambda x: x.copy(), s), s)
    states = {"small_pages": copy(full), "huge_pages": copy(full)}
    del full
    t = time.perf_counter()
    advised = advise_huge_pages(states["huge_pages"].replay)
    advise_s = time.perf_counter() - t
    ms = {name: [] for name in states}
    for _ in range(pairs + 1):  # the first pair warms both up and is not counted
        for name in states:
            t = time.perf_counter()
            states[name], _ = run_chunk(cfg, hp, world, states[name], sharding)
            jax.block_until_ready(states[name])
            ms[name].append((time.perf_counter() - t) / ITERS_PER_CALL * 1e3)
    ms = {name: v[1:] for name, v in ms.items()}
    ratios = [a / b for a, b in zip(ms["small_pages"], ms["huge_pages"])]
    print(json.dumps({"population": k, "cpu_devices": devices, "pairs": pairs, "advised_bytes": advised,
                      "advise_s": round(advise_s, 2),
                      **{f"ms_per_iter_{n}_best": round(min(v), 2) for n, v in ms.items()},
                      **{f"ms_per_iter_{n}_median": round(statistics.median(v), 2) for n, v in ms.items()},
                      "speedup_median_of_pairs": round(statistics.median(ratios), 3),
                      "speedup_best": round(min(ms["small_pages"]) / min(ms["huge_pages"]), 3),
                      "ratios": [round(r, 3) for r in ratios]}), flush=True)


if __name__ == "__main__":
    main()
