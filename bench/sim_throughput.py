"""P2P simulator throughput (JAX vmap+scan vs NumPy) and lidar accuracy on willow_garage; prints one JSON line.

Run from the repository root: python bench/sim_throughput.py [--smoke]   (progress goes to stderr; --smoke: tiny
sizes, a few seconds after the compiles, the same JSON line, whose figures mean nothing)
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from autorl_nav.env.config import make_config, make_params  # noqa: E402
from autorl_nav.env.env import NavEnv  # noqa: E402
from autorl_nav.env.world_cache import get_world  # noqa: E402
from autorl_nav.sim.grid import map_geometry  # noqa: E402
from autorl_nav.sim.lidar import beam_angles, cast_rays  # noqa: E402
from autorl_nav.sim.maps import load_map  # noqa: E402
from numpy_step import NumpyP2P  # noqa: E402
from smoke import SMOKE  # noqa: E402
from tests.reference.lidar_ref import exact_scan  # noqa: E402

MAP = "willow_garage"
BATCH = 32 if SMOKE else 1024  # timed envs
PARITY_BATCH = 1024  # envs of the NumPy step's parity check, whose 99 % needs many (one step of each)
JAX_STEPS, JAX_REPEATS = (5, 2) if SMOKE else (100, 10)  # scan length per jit call [steps], timed calls
NP_STEPS, NP_REPEATS, NP_WARMUP = (2, 2, 1) if SMOKE else (20, 5, 2)  # NumPy steps per timed block, timed blocks,
# untimed steps first
LIDAR_POSES = 100 if SMOKE else 500
ITERS_SWEEP = (8, 16, 24, 32, 48, 64)  # lidar_iters values whose error stats are reported too
AGREE_TOL_M, AGREE_FRAC = 1e-3, 0.99  # NumPy vs JAX lidar: this fraction of beams within this tolerance [m]


def sig(v: float, digits: int = 3) -> float:
    """v rounded to a few significant digits, for the JSON line."""
    return float(f"{v:.{digits}g}")


def log(msg: str) -> None:
    """Progress to stderr (stdout carries only the JSON line)."""
    print(f"[sim_throughput] {msg}", file=sys.stderr, flush=True)


def random_actions(key: jax.Array, cfg, shape: tuple[int, ...]) -> jax.Array:
    """(*shape, 2) uniform (v [m/s], omega [rad/s]) within the action bounds."""
    lo, hi = (jnp.asarray(b) for b in cfg.action_bounds)
    return jax.random.uniform(key, (*shape, 2), minval=lo, maxval=hi)


def bench_jax(env: NavEnv, params, world) -> dict:
    """Best and median env steps/s of jit(scan(vmap(autoreset_step))) over BATCH envs, JAX_STEPS steps a call."""
    step = jax.vmap(env.autoreset_step, in_axes=(0, 0, 0, None, None))

    @jax.jit
    def rollout(state, key, actions, params, world):
        """Run actions (T, B, 2); return the final state and key, and per-step reward sums and episode ends."""
        def body(carry, act):
            s, k = carry
            k, sub = jax.random.split(k)
            s, _, reward, term, trunc, _ = step(jax.random.split(sub, BATCH), s, act, params, world)
            return (s, k), (reward.sum(), (term | trunc).sum())
        (state, key), ys = jax.lax.scan(body, (state, key), actions)
        return state, key, ys

    k_reset, k_act, key = jax.random.split(jax.random.key(0), 3)
    state, _ = jax.jit(jax.vmap(env.reset, in_axes=(0, None, None)))(jax.random.split(k_reset, BATCH), params, world)
    actions = random_actions(k_act, env.cfg, (JAX_STEPS, BATCH))
    t0 = time.perf_counter()
    state, key, ys = jax.block_until_ready(rollout(state, key, actions, params, world))
    compile_s = time.perf_counter() - t0
    times, ends = [], 0
    for _ in range(JAX_REPEATS):
        t0 = time.perf_counter()
        state, key, ys = jax.block_until_ready(rollout(state, key, actions, params, world))
        times.append(time.perf_counter() - t0)
        ends += int(ys[1].sum())
    rates = [BATCH * JAX_STEPS / t for t in times]
    log(f"JAX compile+first call {compile_s:.1f} s, calls {[round(t, 3) for t in times]} s, {ends} episode ends")
    return {"median": statistics.median(rates), "best": max(rates), "compile_s": compile_s}


def lidar_poses(world, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) poses [m, m, rad]: uniform inside random start-region cells, uniform heading."""
    free, w = np.asarray(world.free_cells)[: int(world.n_free[0])], world.sector_dist.shape[2]
    idx = free[rng.integers(0, free.size, n)]
    xy = np.asarray(world.origin) + (np.stack([idx % w, idx // w], -1) + rng.random((n, 2))) * float(world.resolution)
    return np.concatenate([xy, rng.uniform(-np.pi, np.pi, (n, 1))], -1).astype(np.float32)


def jax_lidar(world, poses: np.ndarray, cfg, iters: int) -> np.ndarray:
    """(n, n_beams) JAX cast_rays ranges [m] from poses (n, 3), as NavEnv.lidar casts them."""
    angles = jnp.asarray(beam_angles(cfg.n_beams, cfg.fov))
    cast = jax.jit(jax.vmap(lambda p, w: cast_rays(w, p[:2], p[2] + angles, cfg.max_range, iters), (0, None)))
    return np.asarray(cast(jnp.asarray(poses), world))


def lidar_accuracy(cfg, world, poses: np.ndarray) -> tuple[dict, np.ndarray]:
    """Error stats of the JAX lidar (default and swept lidar_iters) against exact_scan; also its default ranges."""
    geo = map_geometry(load_map(MAP), cfg.robot_radius)
    assert geo.occupied.shape == world.sector_dist.shape[1:], "map_geometry grid != World grid"
    assert np.allclose(geo.origin, np.asarray(world.origin)) and np.isclose(geo.resolution, float(world.resolution))
    angles = beam_angles(cfg.n_beams, cfg.fov).astype(np.float64)
    t0 = time.perf_counter()
    exact = np.stack([exact_scan(geo.occupied, geo.resolution, geo.origin, p[:2].astype(np.float64),
                                 float(p[2]) + angles, cfg.max_range) for p in poses])
    log(f"exact reference: {exact.size} beams in {time.perf_counter() - t0:.1f} s")
    fast = jax_lidar(world, poses, cfg, cfg.lidar_iters)
    err = np.abs(fast - exact)
    stats = {"lidar_p99_error_m": float(np.percentile(err, 99)), "lidar_max_error_m": float(err.max()),
             "lidar_frac_over_one_cell": float(np.mean(err > geo.resolution)),
             "lidar_mean_error_m": float(err.mean()), "lidar_iters": cfg.lidar_iters,
             "lidar_p99_error_m_by_iters": {}, "lidar_frac_over_one_cell_by_iters": {}}
    for iters in ITERS_SWEEP:
        e = np.abs(jax_lidar(world, poses, cfg, iters) - exact)
        stats["lidar_p99_error_m_by_iters"][str(iters)] = sig(float(np.percentile(e, 99)))
        stats["lidar_frac_over_one_cell_by_iters"][str(iters)] = sig(float(np.mean(e > geo.resolution)))
    return stats, fast


def check_numpy_parity(env: NavEnv, world, poses: np.ndarray, jax_ranges: np.ndarray) -> dict:
    """Fail loudly unless the NumPy lidar and a noise-free NumPy step agree with JAX; return agreement stats."""
    cfg = env.cfg
    quiet = make_params("p2p", sigma_lidar=0.0, sigma_v=0.0, sigma_omega=0.0, sigma_localize=0.0)
    npenv = NumpyP2P(cfg, quiet, world)
    lidar_agree = float(np.mean(np.abs(npenv.lidar(poses) - jax_ranges) <= AGREE_TOL_M))
    if lidar_agree < AGREE_FRAC:
        raise SystemExit(f"NumPy lidar agrees with JAX on only {lidar_agree:.4f} of beams (need {AGREE_FRAC})")
    k_reset, k_act, k_step = jax.random.split(jax.random.key(1), 3)
    state, _ = jax.vmap(env.reset, in_axes=(0, None, None))(jax.random.split(k_reset, PARITY_BATCH), quiet, world)
    act = random_actions(k_act, cfg, (PARITY_BATCH,))
    step = jax.jit(jax.vmap(env.autoreset_step, in_axes=(0, 0, 0, None, None)))
    j_state, j_obs, j_rew, j_term, j_trunc, _ = step(jax.random.split(k_step, PARITY_BATCH), state, act, quiet, world)
    n_state, n_obs, n_rew, n_term, n_trunc = npenv.autoreset_step(
        np.random.default_rng(0), jax.tree.map(np.asarray, state), np.asarray(act))
    checks = {
        "pose": np.all(np.abs(n_state.pose - np.asarray(j_state.pose)) <= 1e-4, -1),
        "reward": np.abs(n_rew - np.asarray(j_rew)) <= 1e-3,
        "done": (n_term == np.asarray(j_term)) & (n_trunc == np.asarray(j_trunc)),
        "obs": np.mean(np.abs(n_obs - np.asarray(j_obs)) <= AGREE_TOL_M, -1) >= AGREE_FRAC,
    }
    step_agree = {k: float(np.mean(v)) for k, v in checks.items()}
    if min(step_agree.values()) < AGREE_FRAC:
        raise SystemExit(f"noise-free NumPy step disagrees with JAX: fraction of envs agreeing {step_agree}")
    j_scn = jax.vmap(env.sample_scenario, in_axes=(0, None, None))(jax.random.split(k_reset, 4096), quiet, world)
    j_dist = np.linalg.norm(np.asarray(j_scn.goal - j_scn.pose[:, :2]), axis=-1)
    n_dist = npenv._start(np.random.default_rng(1), 4096).task.remaining
    if abs(j_dist.mean() - n_dist.mean()) > 0.15 or abs(np.median(j_dist) - np.median(n_dist)) > 0.15:
        raise SystemExit(f"NumPy start-goal distances differ from JAX: mean {n_dist.mean():.2f} "
                         f"vs {j_dist.mean():.2f} m")
    log(f"NumPy parity: lidar {lidar_agree:.4f} of beams within {AGREE_TOL_M} m, step {step_agree}, "
        f"mean start-goal distance {n_dist.mean():.2f} vs JAX {j_dist.mean():.2f} m")
    return {"numpy_lidar_agree_frac": lidar_agree, "numpy_step_agree_frac": min(step_agree.values())}


def bench_numpy(cfg, params, world) -> float:
    """Best env steps/s of the NumPy autoreset step over BATCH envs: NP_REPEATS blocks of NP_STEPS steps."""
    npenv, rng = NumpyP2P(cfg, params, world), np.random.default_rng(0)
    state, _ = npenv.reset(rng, BATCH)
    lo, hi = cfg.action_bounds
    actions = rng.uniform(lo, hi, (NP_STEPS, BATCH, 2)).astype(np.float32)
    for a in actions[:NP_WARMUP]:
        state, *_ = npenv.autoreset_step(rng, state, a)
    times = []
    for _ in range(NP_REPEATS):
        t0 = time.perf_counter()
        for a in actions:
            state, *_ = npenv.autoreset_step(rng, state, a)
        times.append(time.perf_counter() - t0)
    log(f"NumPy: blocks of {NP_STEPS} steps in {[round(t, 3) for t in times]} s")
    return BATCH * NP_STEPS / min(times)


def main() -> None:
    """Measure everything and print the JSON line."""
    load = round(os.getloadavg()[0], 2)  # other work on the machine skews the timings
    cfg, params = make_config("p2p"), make_params("p2p")
    env, world = NavEnv(cfg), get_world(MAP)
    log(f"world {world.sector_dist.shape}, {world.free_cells.shape[0]} start cells, backend {jax.default_backend()}")
    poses = lidar_poses(world, LIDAR_POSES, np.random.default_rng(0))
    accuracy, jax_ranges = lidar_accuracy(cfg, world, poses)
    parity = check_numpy_parity(env, world, poses, jax_ranges)
    jax_rate = bench_jax(env, params, world)
    numpy_rate = bench_numpy(cfg, params, world)
    out = {"env_steps_per_s": round(jax_rate["best"]), "batch": BATCH, "beams": cfg.n_beams,
           "lidar_p99_error_m": sig(accuracy.pop("lidar_p99_error_m")),
           "numpy_env_steps_per_s": round(numpy_rate), "env_steps_per_s_median": round(jax_rate["median"]),
           "speedup_vs_numpy": round(jax_rate["best"] / numpy_rate, 1),
           **{k: sig(v) if isinstance(v, float) else v for k, v in accuracy.items()},
           **{k: round(v, 4) for k, v in parity.items()},
           "cell_m": sig(float(world.resolution)), "map": MAP, "steps_measured": JAX_STEPS * JAX_REPEATS,
           "numpy_steps_measured": NP_STEPS * NP_REPEATS, "jit_compile_s": round(jax_rate["compile_s"], 1),
           "backend": jax.default_backend(), "jax_version": jax.__version__, "numpy_version": np.__version__,
           "cpu_count": os.cpu_count(),
           "load_avg_1m_at_start": load}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
