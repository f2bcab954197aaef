"""What limits the DDPG update's mfu on a CPU: the same batched MLP gradient in JAX (vmap/einsum, float32 and
bfloat16) and in PyTorch (bmm), the full JAX update of a 16-agent population under XLA CPU flags, and the same
update in PyTorch (autorl_nav.train.torch_update) with its mfu.

Prints one JSON line per variant. Run from the repository root:
python bench/experiments/update_backends.py [--smoke]
(~3 min; --smoke: 2 agents, a small replay memory, a few gradients, XLA's default flags only).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # bench/, for smoke

from smoke import SMOKE, TRAIN  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
K, BATCH, SIZES = 2 if SMOKE else 16, 256, (198, 50, 20, 10, 2)  # the paper's P2P actor on a theta_n = 3 observation
STEPS = 2 if SMOKE else 100  # gradients per timed call
FLAGS = ("", "--xla_cpu_use_thunk_runtime=false", "--xla_cpu_use_xnnpack=true", "--xla_cpu_use_onednn=true",
         "--xla_cpu_multi_thread_eigen=false", "--xla_cpu_enable_fast_math=true")[: 1 if SMOKE else None]
REPLAY = {"buffer_size": TRAIN["buffer_size"]} if SMOKE else {}  # TrainConfig overrides of the full updates
MLP_FLOPS = 3 * 2 * K * BATCH * sum(a * b for a, b in zip(SIZES[:-1], SIZES[1:]))  # forward + two backward matmuls


def best_seconds(fn, repeats: int = 5) -> float:
    """Fastest of repeats calls of fn (after one warm-up call)."""
    fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return min(ts)


def jax_mlp(dtype_name: str) -> float:
    """GFLOP/s of STEPS batched-MLP gradients (K agents, einsum over the agent axis) in one jitted scan."""
    import jax
    import jax.numpy as jnp

    dtype = getattr(jnp, dtype_name)
    keys = jax.random.split(jax.random.key(0), len(SIZES))
    ws = [(jax.random.normal(k, (K, a, b)) * 0.1).astype(dtype) for k, a, b in zip(keys, SIZES[:-1], SIZES[1:])]
    x = jax.random.normal(keys[-1], (K, BATCH, SIZES[0])).astype(dtype)

    def loss(ws, x):
        for w in ws[:-1]:
            x = jax.nn.relu(jnp.einsum("kbi,kio->kbo", x, w))
        return (jnp.einsum("kbi,kio->kbo", x, ws[-1]).astype(jnp.float32) ** 2).sum()

    grad = jax.grad(loss)

    @jax.jit
    def run(ws, x):
        body = lambda c, _: (c + grad(ws, x + c.astype(dtype))[0].sum().astype(jnp.float32) * 1e-9, None)
        return jax.lax.scan(body, jnp.float32(0), None, length=STEPS)[0]

    return MLP_FLOPS * STEPS / best_seconds(lambda: run(ws, x).block_until_ready()) / 1e9


def torch_mlp(dtype_name: str) -> float:
    """GFLOP/s of the same gradients in PyTorch (bmm over the agent axis, 2 intra-op threads)."""
    import torch

    torch.set_num_threads(2)
    dtype = getattr(torch, dtype_name)
    ws = [(torch.randn(K, a, b) * 0.1).to(dtype).requires_grad_() for a, b in zip(SIZES[:-1], SIZES[1:])]
    x = torch.randn(K, BATCH, SIZES[0]).to(dtype)

    def run():
        for _ in range(STEPS):
            h = x
            for w in ws[:-1]:
                h = torch.relu(torch.bmm(h, w))
            torch.autograd.grad((torch.bmm(h, ws[-1]).float() ** 2).sum(), ws)

    return MLP_FLOPS * STEPS / best_seconds(run) / 1e9


def full_update(flags: str) -> float:
    """Updates per second (all agents) of the trainer's vmapped DDPG update, K agents, in a fresh process."""
    code = (
        "import time, jax, jax.numpy as jnp\n"
        "from autorl_nav.train.config import make_train_config, make_hparams, stack_hparams\n"
        "from autorl_nav.train.ddpg import init_agent, update\n"
        "from autorl_nav.train.loop import worlds\n"
        f"K, N = {K}, {STEPS if SMOKE else 50}\n"
        f"cfg = make_train_config('p2p', learning_starts=0, **{REPLAY!r})\n"
        "world, _ = worlds(cfg)\n"
        "hp = stack_hparams([make_hparams('p2p')] * K)\n"
        "st = jax.jit(jax.vmap(lambda h, k: init_agent(cfg, h, world, k)))(hp, jax.random.split(jax.random.key(0), K))\n"
        "rb = st.replay\n"
        "st = st._replace(replay=rb._replace(frames=jax.random.uniform(jax.random.key(1), rb.frames.shape).astype(rb.frames.dtype),\n"
        "    count=jnp.full_like(rb.count, rb.frames.shape[2]), valid=jnp.ones_like(rb.valid)))\n"
        "step = jax.vmap(lambda h, s, k: update(cfg, h, s, k)[0])\n"
        "run = jax.jit(lambda hp, st: jax.lax.scan(lambda s, k: (step(hp, s, jax.random.split(k, K)), None), st,\n"
        "    jax.random.split(jax.random.key(0), N))[0].actor)\n"
        "jax.block_until_ready(run(hp, st))\n"
        "ts = []\n"
        "for _ in range(5):\n"
        "    t = time.perf_counter(); jax.block_until_ready(run(hp, st)); ts.append(time.perf_counter() - t)\n"
        "print(K * N / min(ts))\n"
    )
    env = {**os.environ, "XLA_FLAGS": flags}
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=ROOT, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def torch_full_update() -> dict:
    """Updates per second (all agents) and mfu of autorl_nav.train.torch_update on pre-drawn batches."""
    import jax
    import torch

    from autorl_nav.policies.networks import obs_scale
    from autorl_nav.train import torch_update as tu
    from autorl_nav.train.config import make_hparams, make_train_config, stack_hparams
    from autorl_nav.train.ddpg import init_agent
    from autorl_nav.train.loop import worlds

    sys.path.insert(0, str(ROOT / "bench"))
    from train_throughput import analytic_flops

    torch.set_num_threads(2)
    cfg = make_train_config("p2p", learning_starts=0, **REPLAY)
    world, _ = worlds(cfg)
    hp = stack_hparams([make_hparams("p2p")] * K)
    st = jax.jit(jax.vmap(lambda h, k: init_agent(cfg, h, world, k)))(hp, jax.random.split(jax.random.key(0), K))
    pop, thp = tu.from_agents(st), tu.torch_hparams(hp)
    g = torch.Generator().manual_seed(0)
    d = cfg.env.obs_dim
    obs, next_obs = torch.rand(K, BATCH, d, generator=g) * 10, torch.rand(K, BATCH, d, generator=g) * 10
    actions = torch.rand(K, BATCH, 2, generator=g) * 2 - 1
    rewards, terminated, weight = torch.randn(K, BATCH, generator=g), torch.zeros(K, BATCH), torch.ones(K, BATCH)
    scale = torch.from_numpy(obs_scale(cfg.env))
    n = STEPS if SMOKE else 50
    run = lambda: [tu.update(pop, thp, obs, actions, rewards, next_obs, terminated, weight, scale) for _ in range(n)]
    ups = K * n / best_seconds(run)
    a, b = torch.randn(2048, 2048), torch.randn(2048, 2048)
    gemm = 2 * 2048**3 / best_seconds(lambda: a @ b, 1 if SMOKE else 10) / 1e9
    return {"updates_per_s": round(ups), "gemm_gflops_torch": round(gemm), "flops_per_update": analytic_flops(cfg),
            "mfu": round(analytic_flops(cfg) * ups / (gemm * 1e9), 3)}


def main() -> None:
    sys.path.insert(0, str(ROOT))
    for name, fn, arg in (("jax-einsum", jax_mlp, "float32"), ("jax-einsum", jax_mlp, "bfloat16"),
                          ("torch-bmm", torch_mlp, "float32"), ("torch-bmm", torch_mlp, "bfloat16")):
        print(json.dumps({"variant": f"{name}-{arg}", "agents": K, "batch": BATCH, "sizes": SIZES,
                          "mlp_grad_gflops": round(fn(arg), 1)}), flush=True)
    print(json.dumps({"variant": "torch-ddpg-update", "agents": K, "batch": BATCH, **torch_full_update()}), flush=True)
    for flags in FLAGS:
        print(json.dumps({"variant": "jax-ddpg-update", "xla_flags": flags, "agents": K,
                          "updates_per_s": round(full_update(flags))}), flush=True)


if __name__ == "__main__":
    main()
