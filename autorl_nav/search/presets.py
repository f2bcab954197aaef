"""Search budgets (quick, standard, paper) and how a trial's parameters become a training setup."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import jax
import numpy as np

from autorl_nav.env.config import make_params, reward_terms
from autorl_nav.train.config import ALGOS, Hparams, TrainConfig, make_hparams, make_train_config
from autorl_nav.train.ppo import PPOHparams, make_ppo_hparams
from autorl_nav.train.widths import NetworkWidths

PHASE2_OBJECTIVES = ("return", "true")


@dataclass(frozen=True)
class SearchPreset:
    """Budget of a two-phase search; every trial trains `steps` env steps and is judged on its last evaluation."""

    name: str
    phase1_trials: int  # n_g of phase 1 (reward shaping)
    phase2_trials: int  # n_g of phase 2 (network shaping)
    generation: int  # n_mc: trials trained at once, the CMA-ES population size
    population: int  # most trials trained as one vmapped population (one process)
    steps: int  # env steps per trial
    n_envs: int  # parallel environments per agent
    buffer_size: int  # replay transitions per agent
    eval_every: int  # env steps between evaluations (the learning curve)
    eval_episodes: int  # held-out episodes of each evaluation (the objective is the last one)
    eval_max_steps: int  # evaluation episode limit [steps]
    reeval_top: int  # best trials of a phase re-evaluated before a winner is named
    reeval_episodes: int  # episodes of that re-evaluation, from seeds no evaluation used
    halving: int = 1  # successive halving: eta >= 2 keeps the best 1/eta of a generation at each rung (1: off)
    rungs: int = 2  # rungs below the full budget when halving (trained for steps / eta**rungs, ..., steps / eta)
    reeval_seeds: int = 1  # training seeds a re-evaluated trial is judged over: its own and reeval_seeds - 1 fresh
    algo: str = "ddpg"  # the learner every trial trains: "ddpg" (the paper's) or "ppo" (PPO_DEFAULTS' rollouts)

    def __post_init__(self) -> None:
        """Reject values out of range, naming the field."""
        if self.algo not in ALGOS:
            raise ValueError(f"SearchPreset.algo must be one of {ALGOS}, got {self.algo!r}")
        for name in ("phase1_trials", "phase2_trials", "generation", "population", "steps", "n_envs", "buffer_size",
                     "eval_every", "eval_episodes", "eval_max_steps", "reeval_top", "reeval_episodes",
                     "reeval_seeds"):
            if getattr(self, name) < 1:
                raise ValueError(f"SearchPreset.{name} must be >= 1, got {getattr(self, name)!r}")
        if self.halving < 1 or self.rungs < 1:
            raise ValueError(f"SearchPreset.halving and .rungs must be >= 1, got {self.halving}, {self.rungs}")
        if self.generation < 4:  # below 4, CMA-ES has a single parent and its weights divide by zero
            raise ValueError(f"SearchPreset.generation must be >= 4 (the CMA-ES population), got {self.generation}")


    @property
    def rung_steps(self) -> tuple[int, ...]:
        """Env steps per trial at each rung, the full budget last ((steps,) without halving)."""
        if self.halving < 2:
            return (self.steps,)
        return tuple(max(self.n_envs, self.steps // self.halving ** (self.rungs - r)) for r in range(self.rungs + 1))


PRESETS = {  # name -> learner -> budget; --algo picks the learner (default: the paper's DDPG)
    "quick": {
        # 2 cores, at most 15 minutes: 2 generations of rewards, 1 of widths (bench/autorl_quick.py measures it); the
        # winners are judged on their own training seed only (retraining the top trials would take minutes more)
        "ddpg": SearchPreset("quick", phase1_trials=8, phase2_trials=4, generation=4, population=4, steps=40_000,
                             n_envs=8, buffer_size=40_000, eval_every=20_000, eval_episodes=100, eval_max_steps=500,
                             reeval_top=2, reeval_episodes=200),
        # the same trials and judging; PPO steps the simulator about 6 x faster than DDPG learns from it, so each
        # trial trains 2**20 env steps (256 environments x 64-step rollouts) in about the same wall-clock
        "ppo": SearchPreset("quick", phase1_trials=8, phase2_trials=4, generation=4, population=4,
                            steps=1_048_576, n_envs=256, buffer_size=40_000, eval_every=262_144, eval_episodes=100,
                            eval_max_steps=500, reeval_top=2, reeval_episodes=200, algo="ppo"),
    },
    "standard": {
        # one workstation, a few hours: 6 generations of rewards, 3 of widths, successive halving (8 trials to 44k
        # steps, the best 3 to 133k, the best 1 to 400k: 64 % fewer steps than training all 8 to 400k); the top 4
        # trials and trial 0 are judged over 3 training seeds (one seed moves a trial's success by 0.1 or more)
        "ddpg": SearchPreset("standard", phase1_trials=48, phase2_trials=24, generation=8, population=8,
                             steps=400_000, n_envs=8, buffer_size=200_000, eval_every=50_000, eval_episodes=200,
                             eval_max_steps=500, reeval_top=4, reeval_episodes=500, halving=3, reeval_seeds=3),
        # the same generations, halving and judging; 2**23 env steps per full trial
        "ppo": SearchPreset("standard", phase1_trials=48, phase2_trials=24, generation=8, population=8,
                            steps=8_388_608, n_envs=256, buffer_size=40_000, eval_every=1_048_576, eval_episodes=200,
                            eval_max_steps=500, reeval_top=4, reeval_episodes=500, halving=3, reeval_seeds=3,
                            algo="ppo"),
    },
    # the paper's budget and learner, for a cluster: 1000 trials per phase, 100 at a time, 5M steps each
    "paper": {"ddpg": SearchPreset("paper", phase1_trials=1000, phase2_trials=1000, generation=100, population=10,
                                   steps=5_000_000, n_envs=8, buffer_size=1_000_000, eval_every=250_000,
                                   eval_episodes=200, eval_max_steps=500, reeval_top=10, reeval_episodes=1000,
                                   reeval_seeds=3)},
}


def get_preset(name: str, algo: str = "ddpg", **overrides) -> SearchPreset:
    """A named preset for a learner, with field overrides; ValueError listing the names, or the learners the
    preset offers, if unknown."""
    if name not in PRESETS:
        raise ValueError(f"search preset must be one of {tuple(PRESETS)}, got {name!r}")
    if algo not in PRESETS[name]:
        offered = [n for n, by_algo in PRESETS.items() if algo in by_algo]
        raise ValueError(f"search preset {name!r} trains {' or '.join(PRESETS[name])} only, got --algo {algo!r} "
                         f"(the presets for {algo}: {', '.join(offered) or 'none'})")
    return dataclasses.replace(PRESETS[name][algo], **overrides)


def reward_overrides(task: str, values: dict) -> tuple[dict, dict]:
    """Phase-1 values -> (EnvConfig overrides, EnvParams overrides)."""
    static = {k: int(values[k]) for k in ("history", "n_partial") if k in values}
    params = {k: float(v) for k, v in values.items() if not k.startswith("reward.") and k not in static}
    params["reward"] = tuple(float(values[f"reward.{t}"]) for t in reward_terms(task))
    return static, params


def scene_arguments(pool: dict) -> dict:
    """make_train_config's arguments of a pool dict: TrainConfig fields, and the env's: 'pedestrians' (lo, hi) or
    None (EnvConfig's n_pedestrians = hi slots, each episode drawing lo..hi walking) and 'no_reverse' (v_min = 0:
    an action space without reverse, so without forward/reverse switches)."""
    pool = dict(pool)
    env = dict(pool.pop("env_overrides", {}))
    crowd = pool.pop("pedestrians", None)
    if crowd:
        env.update(n_pedestrians=int(crowd[1]), ped_count_min=int(crowd[0]))
    if pool.pop("no_reverse", False):
        env["v_min"] = 0.0
    return {**pool, "env_overrides": env}


def trial_setup(task: str, map_: str, preset: SearchPreset, reward: dict, widths: NetworkWidths | None = None,
                backend: str = "jax", steps: int | None = None, pool: dict | None = None
                ) -> tuple[TrainConfig, Hparams | PPOHparams]:
    """(TrainConfig, hparams of the preset's learner) of one trial: phase-1 values `reward`, networks `widths`
    (None: the task's paper widths), trained for `steps` (None: the preset's), over the buildings and crowds of
    `pool` (scene_arguments; None: map alone, no pedestrians). Only total_steps depends on
    `steps`, so a shorter run is exactly the start of the full one."""
    static, params = reward_overrides(task, reward)
    where = scene_arguments({**(pool or {}), "env_overrides": static})
    cfg = make_train_config(task, "default", widths, algo=preset.algo, map=map_, total_steps=steps or preset.steps,
                            n_envs=preset.n_envs, buffer_size=preset.buffer_size, eval_every=preset.eval_every,
                            eval_episodes=preset.eval_episodes, eval_max_steps=preset.eval_max_steps,
                            update_backend=backend, learning_starts=min(5_000, preset.steps // 4), **where)
    if preset.algo == "ppo":
        return cfg, make_ppo_hparams(make_params(task, "default", **params))
    return cfg, make_hparams(task, "default", **params)


def hparams_to_numpy(hp: Hparams | PPOHparams) -> Hparams | PPOHparams:
    """Hparams with NumPy leaves (they pickle to worker processes without JAX device state)."""
    return jax.tree.map(np.asarray, hp)
