"""Learning smoke tests: DDPG and PPO learn point to point in an empty 10 x 10 m room.

The training runs in a fresh process at XLA's default optimization level (the suite's -O0, tests/conftest.py,
rounds differently, and the room's seeds were measured at the default): `python -m tests.test_learning [SEEDS]`
prints the held-out success per seed as JSON (SEEDS: 4, the test's, unless given; `ppo` after it: PPO's)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from tests.search_runs import ROOT
from tests.xla_level import default_level_env

STEPS = 60_000  # env steps per agent
SEEDS = 4  # one population, one compiled call
# The room's recipe: the package's default P2P reward and 3-step returns, Adam 1e-3 and TD3's target smoothing
# (bench/experiments/room_seeds.py, bench/experiments/README.md: 16 seeds, mean held-out success after 60k steps 0.95 with 3-step
# returns, 0.65 with one-step targets, 0.20 for the older recipe of collision -10, progress +2 and a reward for
# turning).
ROOM = dict(actor_lr=1e-3, critic_lr=1e-3, target_noise=0.2)


def room_setup(steps: int = STEPS, eval_every: int = STEPS, n_step: int = 3, **hparams):
    """(world, cfg, hp) of the room's training: the 10 x 10 m room, its config, and one agent's Hparams of the
    room's recipe with make_hparams overrides (bench/experiments/room_seeds.py trains variants of it)."""
    from autorl_nav.env.world_cache import get_world
    from autorl_nav.sim.grid import WorldConfig
    from autorl_nav.sim.procedural import empty_room
    from autorl_nav.train.config import make_hparams, make_train_config

    world = get_world(empty_room(10.0, 10.0), WorldConfig(path_min_m=3.0, path_max_m=8.0, n_paths=8))
    cfg = make_train_config("p2p", n_envs=8, updates_per_iter=4, learning_starts=2_000, buffer_size=100_000,
                            total_steps=steps, eval_every=eval_every, eval_episodes=100, eval_max_steps=500,
                            iters_per_chunk=250, n_step=n_step)
    return world, cfg, make_hparams("p2p", max_steps=200, **{**ROOM, **hparams})


PPO_STEPS = 400_000  # env steps per agent


def ppo_room_setup():
    """(world, cfg, hp) of PPO in the room: its defaults but 64 environments per agent, the room's episodes."""
    from autorl_nav.env.config import make_params
    from autorl_nav.train.config import make_train_config
    from autorl_nav.train.ppo import make_ppo_hparams

    world, cfg, _ = room_setup()
    cfg = make_train_config("p2p", algo="ppo", n_envs=64, total_steps=PPO_STEPS, eval_every=PPO_STEPS,
                            eval_episodes=100, eval_max_steps=500)
    return world, cfg, make_ppo_hparams(make_params("p2p", max_steps=200))


def room_training(seeds: int = SEEDS, algo: str = "ddpg") -> dict:
    """Train the room's population; {'success': (seeds,) held-out success, 'failed', 'returns_finite'}."""
    import jax

    from autorl_nav.train.config import stack_hparams
    from autorl_nav.train.loop import train

    world, cfg, hp = room_setup() if algo == "ddpg" else ppo_room_setup()
    # one device, as measured: split over two, each device compiles for 2 agents and the same seeds round
    # differently (other seeds learn). The margin is one of seeds, not of the recipe.
    res = train(cfg, stack_hparams([hp] * seeds), jax.random.split(jax.random.key(0), seeds), world=world,
                progress=False, split=False)
    return {"success": np.asarray(res.curves["success"][-1]).tolist(), "failed": np.asarray(res.failed).tolist(),
            "returns_finite": bool(np.isfinite(res.curves["shaped_return"]).all())}


def _room_result(*args: str) -> dict:
    """room_training's JSON from `python -m tests.test_learning ARGS`, at XLA's default optimization level."""
    done = subprocess.run([sys.executable, "-m", "tests.test_learning", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=1800, env=default_level_env())
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.slow  # about 2.5 min
def test_ddpg_reaches_90_percent_success_in_an_empty_room():
    """Measured after 60k steps: held-out success [0.89 0.70 1.00 0.95] on a 2-core AMD EPYC (2026-12-18). The
    test asserts that half of the seeds reach 0.9, that the mean reaches 0.8, and that none diverged. 16 seeds of
    this recipe in one population gave a mean of 0.95, 15 of them >= 0.9 (bench/experiments/room_seeds.py; which seed learns
    hangs on rounding, so the test's 4 seeds on one device draw anew from that spread: docs/rewards.md)."""
    got = _room_result()
    success = np.asarray(got["success"])
    print("held-out success per seed:", np.round(success, 2))
    assert not any(got["failed"])
    assert (success >= 0.9).sum() >= SEEDS // 2, f"held-out success after {STEPS} steps: {success}"
    assert success.mean() >= 0.8, f"mean held-out success {success.mean():.2f} after {STEPS} steps ({success})"
    assert got["returns_finite"]


@pytest.mark.slow  # about 1 min
def test_ppo_reaches_90_percent_success_in_the_same_room():
    """Measured after 400k steps per agent (64 environments each, 1 min for the population): held-out success
    [0.91 0.91 0.94 0.96] on a 2-core AMD EPYC (2026-12-24); at 200k [0.85 0.70 0.88 0.92]. The test asserts the
    issue's bar, the best of 4 seeds at 0.9, with a mean of 0.8 and none diverged."""
    got = _room_result(str(SEEDS), "ppo")
    success = np.asarray(got["success"])
    print("held-out success per seed:", np.round(success, 2))
    assert not any(got["failed"]) and got["returns_finite"]
    assert success.max() >= 0.9 and success.mean() >= 0.8, f"held-out success after {PPO_STEPS} steps: {success}"


if __name__ == "__main__":
    from autorl_nav.train.devices import use_cpu_cores

    use_cpu_cores(2)  # as in the test suite: the population stays on one device (split=False)
    print(json.dumps(room_training(int(sys.argv[1]) if len(sys.argv) > 1 else SEEDS, *sys.argv[2:3])))
