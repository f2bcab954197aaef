"""Training configuration: static TrainConfig (learner, shapes, budgets) and DDPG's traced Hparams (vmapped over a
population; PPO's are train/ppo.PPOHparams)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import NamedTuple

import jax
import jax.numpy as jnp

from autorl_nav.env.config import EnvConfig, EnvParams, make_config, make_params
from autorl_nav.policies.networks import BIAS_INITS
from autorl_nav.train.replay import frame_offsets_fit
from autorl_nav.train.widths import PAPER_WIDTHS, NetworkWidths

ALGOS = ("ddpg", "ppo")  # the learners train() runs: the paper's DDPG (train/ddpg.py), PPO (train/ppo.py)
PPO_FIELDS = ("algo", "rollout_steps", "epochs", "minibatches", "value_clip")  # left out of a DDPG run's files
# DDPG's options beyond the paper (TD3, Fujimoto et al. 2018; LayerNorm in the critic, as in FastTD3 and CrossQ): a
# run's files name them only where they differ from these, the paper's DDPG (files read as before they came)
DDPG_OPTIONS = dict(twin_critics=False, policy_delay=1, critic_layernorm=False)
POOL_DEFAULTS = dict(maps=(), scatter=0, procedural=0, val_maps=(), val_procedural=0, curriculum=False,
                     curriculum_episodes=16)  # one building, drawn always: a run's files name them where set
# parallel-environment DDPG (bench/time_to_success.py's ddpg-parallel; with Hparams target_noise 0.2): 64 environments
# per agent, 4 updates of 512 per step of all of them (update-to-data 1/16), TD3 and LayerNorm; chosen from two
# settings measured for 2.5 minutes (docs/training.md)
PARALLEL_DDPG = dict(n_envs=64, updates_per_iter=4, batch_size=512, iters_per_chunk=200, twin_critics=True,
                     policy_delay=2, critic_layernorm=True)
PPO_DEFAULTS = dict(n_envs=256, iters_per_chunk=2)  # a chunk: 2 rollouts of 256 x 64 env steps, about 1 s on 2 cores
UPDATE_BACKENDS = ("jax", "torch")
REPLAY_DTYPES = ("float16", "float32")


@dataclass(frozen=True)
class TrainConfig:
    """Everything that sets a shape or a loop length; one compile per distinct value."""

    env: EnvConfig = field(default_factory=EnvConfig)
    algo: str = "ddpg"  # the learner: "ddpg" (the paper's) or "ppo"; the fields below say which reads them
    map: str = "train_gdc3_wing"  # bundled map name or ROS map YAML path
    maps: tuple[str, ...] = ()  # further training buildings: each episode draws one of map, these and the floor plans
    scatter: int = 0  # copies of map and each of maps with small obstacles scattered in the open (train/buildings.py)
    procedural: int = 0  # random floor plans in the training pool (sim/floorplans.py, seeds from TRAIN_SEEDS)
    val_maps: tuple[str, ...] = ()  # validation buildings (none of the pool's): evaluations, best policies
    val_procedural: int = 0  # random validation floor plans (seeds from VALIDATION_SEEDS); with no val_maps either,
    #   the evaluations run on held-out episodes of the training pool
    curriculum: bool = False  # draw the pool's buildings for learnability (train/curriculum.py), updated at evaluations
    curriculum_episodes: int = 16  # the curriculum's probe episodes per building and agent at each evaluation
    actor_widths: tuple[int, ...] = (50, 20, 10)  # the three fields of NetworkWidths (widths), each checked there
    critic_embed: tuple[int, ...] = (50, 20)  # observation embedding; () joins the action at the input
    critic_joint: tuple[int, ...] = (10, 10)  # layers after the action joins
    n_envs: int = 8  # parallel environments per agent
    buffer_size: int = 1_000_000  # replay transitions per agent (the DDPG paper's 10**6)
    replay_dtype: str = "float32"  # stored frames: float32, or float16 (half the bytes; relative rounding <= 2**-11)
    batch_size: int = 256
    updates_per_iter: int = 2  # gradient updates per iteration of n_envs env steps (UTD = this / n_envs)
    n_step: int = 3  # 1 to 20 steps of reward summed before bootstrapping (1: the paper's one-step DDPG target)
    learning_starts: int = 5_000  # env steps per agent of uniform random actions before updates
    total_steps: int = 400_000  # env steps per agent
    iters_per_chunk: int = 250  # iterations per compiled chunk (progress, logs and checkpoints between chunks)
    eval_every: int = 50_000  # env steps per agent between evaluations
    eval_episodes: int = 64  # held-out episodes per evaluation
    eval_max_steps: int = 500  # evaluation episode limit [steps]
    update_backend: str = "jax"  # DDPG: "jax" compiles the whole chunk; "torch": updates in PyTorch (bench/experiments)
    twin_critics: bool = False  # DDPG: two critics, the TD target from the smaller target Q (TD3's clipped double Q)
    policy_delay: int = 1  # DDPG: the actor and the targets update every this many critic updates (TD3: 2)
    critic_layernorm: bool = False  # DDPG: every hidden layer of the critic layer-normalized (no learned gain, bias)
    bias_init: str = "fan_in"  # hidden-layer biases at init: "fan_in" uniform +-1/sqrt(fan-in), "zero" (TF-Agents)
    rollout_steps: int = 64  # PPO: steps of every environment per rollout (an iteration: n_envs x this env steps)
    epochs: int = 4  # PPO: passes over each rollout
    minibatches: int = 8  # PPO: minibatches per epoch (n_envs x rollout_steps must divide by it)
    value_clip: bool = False  # PPO: clip the value loss around the rollout's values

    def __post_init__(self) -> None:
        """Reject values out of range, naming the field (the widths: NetworkWidths's check)."""
        _ = self.widths  # ValueError naming the layer field unless the networks can be built
        checks = {
            "n_envs": self.n_envs >= 1,
            "batch_size": self.batch_size >= 1,
            "buffer_size": self.buffer_size >= self.n_envs * (self.env.history + 2)
            and frame_offsets_fit(self.capacity_per_env, self.env.frame_dim, self.env.history),
            "replay_dtype": self.replay_dtype in REPLAY_DTYPES,
            "updates_per_iter": self.updates_per_iter >= 0,
            "n_step": 1 <= self.n_step <= 20,
            "learning_starts": self.learning_starts >= 0,
            "total_steps": self.total_steps >= self.n_envs,
            "iters_per_chunk": self.iters_per_chunk >= 1,
            "eval_every": self.eval_every >= 1,
            "eval_episodes": self.eval_episodes >= 1,
            "eval_max_steps": self.eval_max_steps >= 1,
            "update_backend": self.update_backend in UPDATE_BACKENDS,
            "bias_init": self.bias_init in BIAS_INITS,
            "algo": self.algo in ALGOS and (self.algo == "ddpg" or self.update_backend == "jax"),
            "policy_delay": self.policy_delay >= 1,
            "procedural": isinstance(self.procedural, int) and 0 <= self.procedural < 255,
            "scatter": isinstance(self.scatter, int) and 0 <= self.scatter < 255,
            "val_procedural": isinstance(self.val_procedural, int) and 0 <= self.val_procedural < 255,
            "maps": isinstance(self.maps, tuple) and all(isinstance(m, str) and m for m in self.maps),
            "val_maps": isinstance(self.val_maps, tuple) and all(isinstance(m, str) and m for m in self.val_maps),
            "curriculum": not self.curriculum or len(self.maps) + self.scatter + self.procedural > 0,  # a pool
            "curriculum_episodes": self.curriculum_episodes >= 1,
            "rollout_steps": self.rollout_steps >= 1,
            "epochs": self.epochs >= 1,
            "minibatches": self.minibatches >= 1 and (self.n_envs * self.rollout_steps) % self.minibatches == 0,
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"TrainConfig.{name} out of range: {getattr(self, name)!r}")
        changed = [k for k, v in DDPG_OPTIONS.items() if getattr(self, k) != v]
        if changed and (self.algo != "ddpg" or self.update_backend != "jax"):
            raise ValueError(f"TrainConfig.{changed[0]} is an option of DDPG's JAX update only, not of algo "
                             f"{self.algo!r} with update_backend {self.update_backend!r}")

    def for_chunk(self) -> TrainConfig:
        """The static argument of the compiled init and chunk: this config with what they never read (the budget,
        the evaluation settings, the buildings' names, the backend) at fixed values, so that trainings of one shape and
        different lengths (successive halving's rungs) share one compiled program."""
        return replace(self, map="", total_steps=self.n_envs, eval_every=1, eval_episodes=1, eval_max_steps=1,
                       update_backend="jax", **POOL_DEFAULTS)

    def for_eval(self) -> TrainConfig:
        """The static argument of the compiled evaluation: the env and the evaluation settings only, so that
        every training (and re-evaluation) with equal evaluation shapes shares one program."""
        return TrainConfig(env=self.env, eval_episodes=self.eval_episodes, eval_max_steps=self.eval_max_steps)

    @property
    def widths(self) -> NetworkWidths:
        """The networks' layer widths."""
        return NetworkWidths(self.actor_widths, self.critic_embed, self.critic_joint)

    @property
    def capacity_per_env(self) -> int:
        """Replay slots per environment."""
        return self.buffer_size // self.n_envs

    @property
    def steps_per_iter(self) -> int:
        """Env steps per iteration: one step of every environment (DDPG), a rollout of every environment (PPO)."""
        return self.n_envs * (self.rollout_steps if self.algo == "ppo" else 1)


class Hparams(NamedTuple):
    """Traced hyperparameters of one agent (a leading axis makes a population)."""

    env: EnvParams
    actor_lr: jax.Array  # () Adam learning rate of the actor
    critic_lr: jax.Array  # () Adam learning rate of the critic
    gamma: jax.Array  # () discount per step
    tau: jax.Array  # () soft target update rate
    explore_sigma: jax.Array  # () Gaussian exploration noise on the normalized action
    preact_penalty: jax.Array  # () weight of the mean squared tanh input in the actor loss (keeps it unsaturated)
    target_noise: jax.Array  # () TD3's target-policy smoothing: Gaussian noise on the target action (normalized); 0 off
    target_noise_clip: jax.Array  # () that noise clipped to +-this


def no_learning_warning(cfg: TrainConfig) -> str | None:
    """A warning when the budget does not exceed learning_starts (env steps per agent of random actions before the
    first update), so the agents learn (next to) nothing; else None."""
    if cfg.total_steps > cfg.learning_starts:
        return None
    return (f"--steps {cfg.total_steps} does not exceed --learning-starts {cfg.learning_starts}: the agents act at "
            f"random for (nearly) the whole run and learn (next to) nothing; lower --learning-starts or raise --steps")


def make_train_config(task: str = "p2p", preset: str = "default", widths: NetworkWidths | None = None,
                      **overrides) -> TrainConfig:
    """TrainConfig for a task: the env preset's static shaping, `widths` (None: the paper's for the task) and, with
    algo="ppo", PPO_DEFAULTS where overrides do not say otherwise."""
    env = make_config(task, preset, **overrides.pop("env_overrides", {}))
    learner = PPO_DEFAULTS if overrides.get("algo") == "ppo" else {}
    return TrainConfig(env=env, **{**asdict(widths or PAPER_WIDTHS[task]), **learner, **overrides})


def make_hparams(task: str = "p2p", preset: str = "default", actor_lr: float = 3e-4, critic_lr: float = 3e-4,
                 gamma: float = 0.99, tau: float = 0.005, explore_sigma: float = 0.2, preact_penalty: float = 0.1,
                 target_noise: float = 0.0, target_noise_clip: float = 0.5, **env_overrides) -> Hparams:
    """Hparams with documented defaults; env_overrides go to make_params."""
    for name, value, lo, hi in (("actor_lr", actor_lr, 0, 1), ("critic_lr", critic_lr, 0, 1), ("gamma", gamma, 0, 1),
                                ("tau", tau, 0, 1), ("explore_sigma", explore_sigma, 0, 10),
                                ("preact_penalty", preact_penalty, 0, 10), ("target_noise", target_noise, 0, 10),
                                ("target_noise_clip", target_noise_clip, 0, 10)):
        if not lo < value <= hi and not (name in ("explore_sigma", "preact_penalty", "target_noise") and value == 0):
            raise ValueError(f"Hparams.{name} out of range ({lo}, {hi}]: {value!r}")
    f = lambda v: jnp.asarray(v, jnp.float32)
    return Hparams(env=make_params(task, preset, **env_overrides), actor_lr=f(actor_lr), critic_lr=f(critic_lr),
                   gamma=f(gamma), tau=f(tau), explore_sigma=f(explore_sigma), preact_penalty=f(preact_penalty),
                   target_noise=f(target_noise), target_noise_clip=f(target_noise_clip))


def stack_hparams(items: list[Hparams]) -> Hparams:
    """A population: Hparams with a leading agent axis."""
    return jax.tree.map(lambda *a: jnp.stack(a), *items)
