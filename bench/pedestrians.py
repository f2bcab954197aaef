"""P2P env steps/s with 40 pedestrians against none (batch 1024, willow_garage; calls of the two envs alternate), and
pysocialforce stepping one 40-pedestrian scene, in the same run; prints one JSON line.

Run from the repository root: python bench/pedestrians.py [--smoke]   (progress goes to stderr; needs the test extra;
--smoke: a small batch, a few steps, the liveness of one building)
pysocialforce runs in a subprocess of its own (its numba LLVM stays out of the process that runs XLA).
"""

from __future__ import annotations

import json
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from autorl_nav.env.config import make_config, make_params  # noqa: E402
from autorl_nav.env.env import NavEnv, social_force_params  # noqa: E402
from autorl_nav.eval.crowd import crowd_liveness  # noqa: E402
from autorl_nav.sim.maps import bundled_map_names  # noqa: E402
from autorl_nav.env.world_cache import get_world  # noqa: E402
from smoke import SMOKE  # noqa: E402

MAP, BATCH, PEDS = "willow_garage", 8 if SMOKE else 1024, 40
STEPS, REPEATS = (2, 1) if SMOKE else (20, 15)  # env steps per jit call, timed calls of each env
PSF_STEPS = 5 if SMOKE else 200  # pysocialforce scene steps timed (after 5 untimed)
LIVENESS_STEPS = 5 if SMOKE else 500  # control periods of each building's liveness walk

PSF_SCRIPT = """
import json, sys, time
import numpy as np
import pysocialforce as psf
rng = np.random.default_rng(0)
n = int(sys.argv[1])
state = np.concatenate([rng.uniform(1, 19, (n, 2)), rng.normal(0, 0.5, (n, 2)), rng.uniform(1, 19, (n, 2))], 1)
walls = [[0, 20, 0, 0], [0, 20, 20, 20], [0, 0, 0, 20], [20, 20, 0, 20], [8, 12, 10, 10]]
sim = psf.Simulator(state, obstacles=walls)
sim.scene_config.config["enable_group"] = False
sim.forces = sim.make_forces(sim.config)
sim.step(5)
t0 = time.perf_counter()
sim.step(int(sys.argv[2]))
print(json.dumps({"steps_per_s": int(sys.argv[2]) / (time.perf_counter() - t0)}))
"""


def cpu_name() -> str:
    """The CPU's model name (Linux), or the platform's processor string."""
    try:
        return next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name"))
    except (OSError, StopIteration):
        return platform.processor()


def log(msg: str) -> None:
    """Progress to stderr (stdout carries only the JSON line)."""
    print(f"[pedestrians] {msg}", file=sys.stderr, flush=True)


def env_runner(n_peds: int, world):
    """(run, carry): a jitted STEPS-step call of scan(vmap(autoreset_step)) over BATCH robots with n_peds pedestrians
    each, compiled and warmed, and its first carry."""
    env = NavEnv(make_config("p2p", n_pedestrians=n_peds))
    params = make_params("p2p", ped_count=n_peds)
    step = jax.vmap(env.autoreset_step, in_axes=(0, 0, 0, None, None))

    @jax.jit
    def run(state, key):
        """STEPS steps of random actions; the final state and key."""
        def body(carry, _):
            s, k = carry
            k, k_act, k_step = jax.random.split(k, 3)
            act = jax.random.uniform(k_act, (BATCH, 2), minval=jnp.array([-0.2, -1.0]), maxval=jnp.array([1.0, 1.0]))
            s = step(jax.random.split(k_step, BATCH), s, act, params, world)[0]
            return (s, k), None
        return jax.lax.scan(body, (state, key), None, length=STEPS)[0]

    state, _ = jax.jit(jax.vmap(env.reset, in_axes=(0, None, None)))(jax.random.split(jax.random.key(0), BATCH),
                                                                      params, world)
    return run, jax.block_until_ready(run(state, jax.random.key(1)))  # compile and warm up


def interleaved_rates(world) -> tuple[list[float], list[float]]:
    """Env steps/s without and with PEDS pedestrians, REPEATS calls each, alternating so that a change in the
    machine's load falls on both alike."""
    runners = {n: list(env_runner(n, world)) for n in (0, PEDS)}
    rates = {n: [] for n in runners}
    for _ in range(REPEATS):
        for n, runner in runners.items():
            t0 = time.perf_counter()
            runner[1] = jax.block_until_ready(runner[0](*runner[1]))
            rates[n].append(STEPS * BATCH / (time.perf_counter() - t0))
    for n, r in rates.items():
        log(f"{n} pedestrians: {statistics.median(r):,.0f} env steps/s (median of {REPEATS})")
    return rates[0], rates[PEDS]


def main() -> None:
    """Time both, print the JSON line."""
    world = get_world(MAP)
    bare_rates, crowded_rates = interleaved_rates(world)
    bare, crowded = statistics.median(bare_rates), statistics.median(crowded_rates)
    kept = [c / b for b, c in zip(bare_rates, crowded_rates)]  # neighbouring calls, one of each env
    with tempfile.TemporaryDirectory() as scratch:  # pysocialforce writes a file.log into its working directory
        done = subprocess.run([sys.executable, "-c", PSF_SCRIPT, str(PEDS), str(PSF_STEPS)], capture_output=True,
                              text=True, timeout=600, cwd=scratch)
    if done.returncode != 0:
        raise SystemExit(f"pysocialforce failed: {done.stderr[-2000:]}")
    psf_rate = json.loads(done.stdout.strip().splitlines()[-1])["steps_per_s"]
    log(f"pysocialforce, one scene of {PEDS}: {psf_rate:,.1f} steps/s")
    live = {}
    for name in bundled_map_names()[:1] if SMOKE else bundled_map_names():  # 40 pedestrians, 500 steps, as the
        # liveness tests
        stats = crowd_liveness(get_world(name), social_force_params(make_params("p2p")), n=PEDS, steps=LIVENESS_STEPS,
                               substeps=make_config("p2p").ped_substeps)
        live[name] = {k: round(v, 4) for k, v in stats.items()}
        log(f"liveness {name}: {live[name]}")
    print(json.dumps({"env_steps_per_s": round(crowded), "batch": BATCH, "pedestrians": PEDS,
                      "pysocialforce_steps_per_s": round(psf_rate, 1), "env_steps_per_s_no_pedestrians": round(bare),
                      "kept_fraction": round(statistics.median(kept), 3),
                      "kept_fraction_range": [round(min(kept), 3), round(max(kept), 3)],
                      "vs_pysocialforce": round(crowded / psf_rate, 1),
                      "map": MAP, "device": jax.devices()[0].platform, "cpu": cpu_name(), "liveness": live}))


if __name__ == "__main__":
    main()
