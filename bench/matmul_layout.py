"""The paper P2P networks' widest products in the two layouts the update can write them in: batch first ((B, n_in)
activations, as networks.mlp) and features first ((n_in, B), as networks.mlp_features_first, which the update uses),
and the mixed layout XLA picks when the (B, n_in) input's transpose is left to it (ddpg.network_inputs); prints one
JSON line per product.

Run from the repository root: taskset -c 0 python bench/matmul_layout.py   (one core, as each device of a split
population runs; ~30 s; --smoke: a few calls of each)
"""

from __future__ import annotations

import json
import sys
import time

import jax
import jax.numpy as jnp

from smoke import SMOKE

AGENTS, BATCH, N_IN, N_OUT = 8, 256, 198, 50  # the actor's and critic embedding's first layer, 8 agents vmapped
CALLS, REPEATS = (2, 1) if SMOKE else (200, 5)
GEMM_N = 256 if SMOKE else 2048


def best_seconds(fn, *args, calls: int = CALLS) -> float:
    """Best mean seconds per call of the jitted fn over REPEATS blocks of calls calls."""
    fn = jax.jit(fn)
    jax.block_until_ready(fn(*args))
    best = float("inf")
    for _ in range(REPEATS):
        t = time.perf_counter()
        for _ in range(calls):
            out = fn(*args)
        jax.block_until_ready(out)
        best = min(best, (time.perf_counter() - t) / calls)
    return best


def main() -> None:
    k = jax.random.split(jax.random.key(0), 3)
    x = jax.random.normal(k[0], (AGENTS, BATCH, N_IN))  # batch first
    w = jax.random.normal(k[1], (AGENTS, N_IN, N_OUT))  # stored (n_in, n_out), as the networks store it
    dy = jax.random.normal(k[2], (AGENTS, BATCH, N_OUT))
    xt, dyt = jnp.swapaxes(x, 1, 2), jnp.swapaxes(dy, 1, 2)  # features first
    products = {  # name: (function, arguments)
        "forward, batch first (B, n_in) @ (n_in, n_out)": (lambda x, w: jnp.einsum("abi,aio->abo", x, w), (x, w)),
        "forward, features first (n_in, n_out)^T @ (n_in, B)": (lambda w, xt: jnp.einsum("aio,aib->aob", w, xt), (w, xt)),
        "weight gradient as (n_in, n_out): x^T dy": (lambda x, dy: jnp.einsum("abi,abo->aio", x, dy), (x, dy)),
        "weight gradient features first: dy_t x_t^T as (n_in, n_out)": (
            lambda xt, dyt: jnp.einsum("aib,aob->aio", xt, dyt), (xt, dyt)),
        "forward, features-first output from batch-first x (what XLA wrote without the barrier)": (
            lambda w, x: jnp.einsum("aio,abi->aob", w, x), (w, x)),
        "weight gradient from batch-first x and features-first dy_t (ditto)": (
            lambda x, dyt: jnp.einsum("abi,aob->aio", x, dyt), (x, dyt)),
    }
    flops = 2 * AGENTS * BATCH * N_IN * N_OUT
    a = jax.random.normal(k[0], (GEMM_N, GEMM_N))
    gemm = 2 * GEMM_N**3 / best_seconds(jnp.matmul, a, a, calls=5) / 1e9
    for name, (fn, args) in products.items():
        s = best_seconds(fn, *args)
        print(json.dumps({"product": name, "agents": AGENTS, "shape": [BATCH, N_IN, N_OUT], "us": round(s * 1e6, 1),
                          "gflops": round(flops / s / 1e9, 1), "gemm_gflops": round(gemm, 1)}), flush=True)
    print(f"[matmul_layout] JAX {jax.__version__}, GEMM {GEMM_N}^3 {gemm:.0f} GFLOP/s", file=sys.stderr)


if __name__ == "__main__":
    main()
