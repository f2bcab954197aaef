"""DDPG training throughput of the vmapped population trainer vs Stable-Baselines3 DDPG on the same env and networks;
prints one JSON line per population size K, backend and replay frame dtype (RUNS).

Run from the repository root: python bench/train_throughput.py [--smoke]   (progress goes to stderr; ~5 min on 2 CPU
cores; --smoke: one 2-agent population per backend, a small replay memory, short calls)
"""

from __future__ import annotations

import dataclasses
import json
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

import autorl_nav  # noqa: E402,F401  (registers autorl_nav/P2P-v0)
from autorl_nav.policies.networks import mlp_flops  # noqa: E402
from autorl_nav.train.config import TrainConfig, make_hparams, make_train_config, stack_hparams  # noqa: E402
from autorl_nav.train.ddpg import init_agent, update  # noqa: E402
from autorl_nav.train.devices import placed_like, spread, use_cpu_cores  # noqa: E402
from autorl_nav.train.huge_pages import advise_huge_pages  # noqa: E402
from autorl_nav.train.loop import _init, agent_sharding, run_chunk, worlds  # noqa: E402
from smoke import SMOKE, TRAIN  # noqa: E402

MAP = "train_gdc3_wing"
RUNS = (("jax", "float32", 1), ("jax", "float32", 16), ("jax", "float16", 16),  # TrainConfig.update_backend,
        ("torch", "float32", 1), ("torch", "float32", 16))                     # replay_dtype, population size
RUNS = (("jax", "float32", 2), ("torch", "float32", 2)) if SMOKE else RUNS
ITERS_PER_CALL = 2 if SMOKE else 100  # iterations per timed jit call (iters_per_chunk): n_envs * 100 env steps, 200
# updates per agent
REPEATS = 1 if SMOKE else 5  # timed calls per population and buffer state
GEMM_N, GEMM_REPEATS = (128, 1) if SMOKE else (2048, 10)
SB3_WARMUP, SB3_STEPS, SB3_REPEATS = (16, 16, 1) if SMOKE else (1000, 1000, 3)  # env steps: untimed, then timed blocks
# per torch thread count
SB3_THREADS = (2, 1)  # torch intra-op threads, blocks alternate; 2 threads collapse when another process holds a core
EPISODE = 100  # steps per synthetic episode in the pre-filled replay (sets `start`, the episode's first step)


def sig(v: float, digits: int = 3) -> float:
    """v rounded to a few significant digits, for the JSON line."""
    return float(f"{v:.{digits}g}")


def log(msg: str) -> None:
    """Progress to stderr (stdout carries only the JSON lines)."""
    print(f"[train_throughput] {msg}", file=sys.stderr, flush=True)


def analytic_flops(cfg: TrainConfig) -> int:
    """Matmul FLOPs (2 per multiply-add, biases and elementwise ops not counted) of one DDPG update of one agent.

    A dense layer's forward, its weight gradient and its input gradient cost the same; the first layer of a network
    fed by data needs no input gradient. Counted: target actor + target critic forward on next_obs; critic forward,
    weight gradients and input gradients back to the embedding's second layer (the joint layers' input includes h);
    actor forward, fresh critic forward, input gradients through the joint layers to the action, actor weight
    gradients and input gradients down to its second layer. The critic embedding is not differentiated in the
    actor loss (it depends on obs only), so XLA drops that backward pass and it is not counted.
    """
    b, o = cfg.batch_size, cfg.env.obs_dim
    actor = (o, *cfg.actor_widths, 2)
    embed = (o, *cfg.critic_embed)
    joint = (embed[-1] + 2, *cfg.critic_joint, 1)
    fa, fe, fj = mlp_flops(actor, b), mlp_flops(embed, b), mlp_flops(joint, b)
    target = fa + fe + fj
    critic = (fe + fj) + (fe + fj) + mlp_flops(embed[1:], b) + fj
    actor_step = fa + (fe + fj) + fj + fa + mlp_flops(actor[1:], b)
    return target + critic + actor_step


def xla_flops(cfg: TrainConfig, world) -> float:
    """FLOPs XLA's cost analysis counts for one jitted update of one agent (matmuls plus elementwise, Adam, ...)."""
    hp = make_hparams("p2p")
    st = jax.eval_shape(lambda k: init_agent(cfg, hp, world, k), jax.random.key(0))
    ca = jax.jit(lambda h, s, k: update(cfg, h, s, k)).lower(hp, st, jax.random.key(1)).compile().cost_analysis()
    return float((ca[0] if isinstance(ca, list) else ca)["flops"])


def gemm_gflops() -> dict:
    """Best GFLOP/s of a GEMM_N^3 float32 matmul in JAX and in torch (2 threads)."""
    n = GEMM_N
    a, b = jax.random.normal(jax.random.key(0), (2, n, n))
    mm = jax.jit(jnp.matmul)
    mm(a, b).block_until_ready()
    ta, tb = torch.randn(n, n), torch.randn(n, n)
    ta @ tb
    out = {}
    for name, fn in (("jax", lambda: mm(a, b).block_until_ready()), ("torch", lambda: ta @ tb)):
        ts = []
        for _ in range(GEMM_REPEATS):
            t = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t)
        out[name] = 2 * n**3 / min(ts) / 1e9
    return out


def prefill(st, cfg: TrainConfig):
    """The replay as it is for most of a run: every slot written (the real frames of the first call tiled over the
    capacity), episodes of EPISODE steps, so batches are drawn from the whole buffer (a realistic memory footprint
    for the gathers) instead of the few cache-resident slots a fresh buffer holds."""
    rb = st.replay
    n = int(np.asarray(rb.count).max())
    cap = cfg.capacity_per_env
    src = jnp.arange(cap) % n
    step = jnp.arange(cap)
    tile = lambda x: x[:, :, src]
    mirrored = jnp.arange(rb.frames.shape[2]) % cap % n  # the frames' slots past cap mirror the first ones
    start = jnp.broadcast_to((step // EPISODE) * EPISODE, rb.start.shape)
    replay = rb._replace(frames=rb.frames[:, :, mirrored], actions=tile(rb.actions), rewards=tile(rb.rewards),
                         terminated=jnp.zeros_like(rb.terminated), valid=jnp.ones_like(rb.valid),
                         start=start, count=jnp.full_like(rb.count, cap))
    return st._replace(replay=replay)


def time_calls(cfg, hp, world, st, sharding):
    """REPEATS timed calls of the trainer's jitted vmap(chunk); returns (state, seconds per call)."""
    ts = []
    for _ in range(REPEATS):
        t = time.perf_counter()
        st, _ = run_chunk(cfg, hp, world, st, sharding)
        jax.block_until_ready(st)
        ts.append(time.perf_counter() - t)
    return st, ts


def population(k: int, cfg: TrainConfig, world):
    """A K-agent population (learning rates spread by 10 % steps) as train() builds it: (hparams, world, fresh state,
    sharding), each placed along the sharding train() splits it by."""
    hp = stack_hparams([make_hparams("p2p", actor_lr=3e-4 * (1 + 0.1 * i)) for i in range(k)])
    sharding = agent_sharding(cfg, k)
    hp, keys = spread((hp, jax.random.split(jax.random.key(0), k)), sharding)
    world = spread(world, sharding, replicate=True)
    return hp, world, _init(cfg.for_chunk(), hp, world, keys, sharding), sharding  # train()'s static arguments


def bench_ours(k: int, cfg: TrainConfig, world) -> dict:
    """Env steps and updates per second of a K-agent population (totals over the population), after compilation."""
    hp, world, st, sharding = population(k, cfg, world)
    advise_huge_pages(st.replay)  # as train() does
    t = time.perf_counter()
    st, _ = run_chunk(cfg, hp, world, st, sharding)
    jax.block_until_ready(st)
    compile_s = time.perf_counter() - t
    st, fresh = time_calls(cfg, hp, world, st, sharding)
    st = placed_like(prefill(st, cfg), st)  # placed as the chunk returns it, so no call compiles again
    huge = advise_huge_pages(st.replay)  # as train() does after loading a checkpoint
    st, full = time_calls(cfg, hp, world, st, sharding)
    failed = int(np.asarray(st.diverged).sum())
    per_call_steps = k * ITERS_PER_CALL * cfg.n_envs
    per_call_updates = k * ITERS_PER_CALL * cfg.updates_per_iter
    log(f"{cfg.update_backend} {cfg.replay_dtype} K={k}: compile+first call {compile_s:.1f} s; fresh-buffer calls {[round(x, 2) for x in fresh]} s; "
        f"full-buffer calls {[round(x, 2) for x in full]} s; diverged agents {failed}; "
        f"replay on huge pages {huge / 2**30:.2f} GiB")
    return dict(env_steps_per_s=per_call_steps / min(full), updates_per_s=per_call_updates / min(full),
                env_steps_per_s_median=per_call_steps / statistics.median(full),
                updates_per_s_median=per_call_updates / statistics.median(full),
                env_steps_per_s_fresh_buffer=per_call_steps / min(fresh),
                updates_per_s_fresh_buffer=per_call_updates / min(fresh), compile_s=compile_s, huge_page_bytes=huge)


def bench_sb3(cfg: TrainConfig) -> dict:
    """Env steps per second of single-process SB3 DDPG set up as ours (bench/sb3_ddpg.py: our networks, n_envs,
    update ratio and batch) on our Gymnasium env."""
    from sb3_ddpg import sb3_ddpg

    torch.set_num_threads(SB3_THREADS[0])
    model = sb3_ddpg(cfg, make_hparams("p2p"), lambda: gym.make("autorl_nav/P2P-v0", map=MAP))
    model.learn(SB3_WARMUP)
    ts = {n: [] for n in SB3_THREADS}
    for _ in range(SB3_REPEATS):
        for n in SB3_THREADS:
            torch.set_num_threads(n)
            t = time.perf_counter()
            model.learn(SB3_STEPS, reset_num_timesteps=False)
            ts[n].append(time.perf_counter() - t)
    torch.set_num_threads(SB3_THREADS[0])
    env = gym.make("autorl_nav/P2P-v0", map=MAP)
    env.reset(seed=0)  # the environment alone, through the same wrappers, random actions
    t = time.perf_counter()
    for _ in range(SB3_STEPS):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    env_only = SB3_STEPS / (time.perf_counter() - t)
    log(f"SB3 DDPG: {model.n_envs} envs, {model.gradient_steps} gradient steps per vector step; "
        f"blocks of {SB3_STEPS} steps "
        + "; ".join(f"{n} torch threads {[round(x, 2) for x in v]} s" for n, v in ts.items())
        + f"; env alone {env_only:.0f} steps/s")
    best = {n: SB3_STEPS / min(v) for n, v in ts.items()}
    n_best = max(best, key=best.get)
    out = dict(sb3_env_steps_per_s=best[n_best], sb3_torch_threads=n_best,
               sb3_env_steps_per_s_median=SB3_STEPS / statistics.median(ts[n_best]),
               sb3_n_envs=model.n_envs, sb3_gradient_steps=model.gradient_steps, gym_env_alone_steps_per_s=env_only)
    out.update({f"sb3_env_steps_per_s_torch_threads_{n}": v for n, v in best.items()})
    return out


def main() -> None:
    devices = use_cpu_cores()  # before JAX computes: populations split over the cores, as the CLI does
    load = os.getloadavg()[0]
    log(f"JAX {jax.__version__} on {jax.devices()[0].platform}, torch {torch.__version__}, "
        f"{os.cpu_count()} CPUs, load average {load:.2f}")
    torch.set_num_threads(2)
    cfg = make_train_config("p2p", learning_starts=0, iters_per_chunk=ITERS_PER_CALL,
                            **({"buffer_size": TRAIN["buffer_size"]} if SMOKE else {}))
    world, _ = worlds(cfg)
    flops = analytic_flops(cfg)
    flops_xla = xla_flops(cfg, world)
    gemm = gemm_gflops()
    log(f"FLOPs per update: analytic {flops / 1e6:.2f} M, XLA cost analysis {flops_xla / 1e6:.2f} M; "
        f"GEMM jax {gemm['jax']:.0f}, torch {gemm['torch']:.0f} GFLOP/s")
    # the machine is shared: the GEMM is measured again after each population and after SB3, and the best of all
    # sittings is the peak, so that a slow minute of the GEMM cannot inflate the mfu
    sittings, ours = [gemm], {}
    for b, d, k in RUNS:
        ours[b, d, k] = bench_ours(k, dataclasses.replace(cfg, update_backend=b, replay_dtype=d), world)
        sittings.append(gemm_gflops())
    sb3 = bench_sb3(cfg)
    sittings.append(gemm_gflops())
    log("GEMM sittings (jax/torch GFLOP/s): " + ", ".join(f"{g['jax']:.0f}/{g['torch']:.0f}" for g in sittings))
    gemm = {n: max(g[n] for g in sittings) for n in gemm}
    peak = max(gemm.values())
    for b, d, k in ours:
        o = ours[b, d, k]
        line = {"population": k, "update_backend": b, "replay_dtype": d, "cpu_devices": devices, "env_steps_per_s": sig(o["env_steps_per_s"]), "updates_per_s": sig(o["updates_per_s"]),
                "flops_per_update": flops, "gemm_gflops": sig(peak), "mfu": sig(flops * o["updates_per_s"] / (peak * 1e9)),
                "sb3_env_steps_per_s": sig(sb3["sb3_env_steps_per_s"]),
                "ratio_vs_sb3": sig(o["env_steps_per_s"] / sb3["sb3_env_steps_per_s"]),
                "env_steps_per_s_median": sig(o["env_steps_per_s_median"]),
                "updates_per_s_median": sig(o["updates_per_s_median"]),
                "env_steps_per_s_fresh_buffer": sig(o["env_steps_per_s_fresh_buffer"]),
                "updates_per_s_fresh_buffer": sig(o["updates_per_s_fresh_buffer"]),
                "flops_per_update_xla": sig(flops_xla), "gemm_gflops_jax": sig(gemm["jax"]),
                "gemm_gflops_torch": sig(gemm["torch"]), "sb3_env_steps_per_s_median": sig(sb3["sb3_env_steps_per_s_median"]),
                "gym_env_alone_steps_per_s": sig(sb3["gym_env_alone_steps_per_s"]),
                "sb3_torch_threads": sb3["sb3_torch_threads"],
                **{k: sig(v) for k, v in sb3.items() if k.startswith("sb3_env_steps_per_s_torch")},
                "updates_per_iter": cfg.updates_per_iter, "n_envs": cfg.n_envs, "batch": cfg.batch_size,
                "sb3_n_envs": sb3["sb3_n_envs"], "sb3_gradient_steps": sb3["sb3_gradient_steps"],
                "buffer_size": cfg.buffer_size, "compile_s": sig(o["compile_s"]), "replay_huge_page_bytes": o["huge_page_bytes"],
                "jax_version": jax.__version__, "torch_version": torch.__version__, "cpu_count": os.cpu_count(),
                "load_avg_1m_at_start": sig(load)}
        print(json.dumps(line), flush=True)


if __name__ == "__main__":
    main()
