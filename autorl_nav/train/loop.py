"""train(cfg, hparams, key) -> TrainResult: compiled chunks of a learner (DDPG or PPO) for a whole population, with
held-out evaluations, learning curves (CSV + TensorBoard), checkpoints and saved policies."""

from __future__ import annotations

import functools
import importlib.util
import os
import time
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from autorl_nav.sim.grid import cache_dir
from autorl_nav.train.buildings import run_worlds, training_names
from autorl_nav.train.curriculum import learnability_weights, population_success
from autorl_nav.train.config import Hparams, TrainConfig
from autorl_nav.train import learners
from autorl_nav.train.devices import placed_like, population_sharding, spread
from autorl_nav.train.huge_pages import advise_huge_pages, huge_pages_enabled
from autorl_nav.train.run_dir import RunDir
from autorl_nav.train.evaluate import EVAL_SEED, EvalStats, eval_scenarios, evaluate



def _placed(tree, sharding):
    """tree (inside jit) constrained to lie along sharding, so that a fresh state is placed as a chunk returns it
    (each device holding its own agents) and the second chunk reuses the first one's program; unchanged for None."""
    return tree if sharding is None else jax.lax.with_sharding_constraint(tree, sharding)


@functools.partial(jax.jit, static_argnums=(0, 4), donate_argnums=3)
def _chunk(cfg: TrainConfig, hparams, world, state, sharding=None):
    """One compiled chunk of the whole (K, ...) population: (state, ChunkStats), both along sharding."""
    return _placed(jax.vmap(learners.chunk, in_axes=(None, 0, None, 0))(cfg, hparams, world, state), sharding)


@functools.partial(jax.jit, static_argnums=(0, 4))
def _init(cfg: TrainConfig, hparams, world, key: jax.Array, sharding=None):
    """Fresh (K, ...) agent states, placed along sharding as _chunk returns them."""
    return _placed(jax.vmap(learners.init, in_axes=(None, 0, None, 0))(cfg, hparams, world, key), sharding)


_evaluate = jax.jit(jax.vmap(evaluate, in_axes=(None, 0, 0, None, None)), static_argnums=0)
_evaluate_scaled = jax.jit(jax.vmap(evaluate, in_axes=(None, 0, 0, None, None, None, 0)), static_argnums=(0, 5))


def _evaluate_population(cfg: TrainConfig, state, env_params, world, scenarios) -> EvalStats:
    """(K,) EvalStats of every agent's deterministic actor (DDPG's with the fixed obs_scale, PPO's with its own)."""
    if cfg.algo == "ddpg":
        return _evaluate(cfg.for_eval(), state.actor, env_params, world, scenarios)
    actors, scales = jax.vmap(lambda s: learners.actor(cfg, s))(state)
    return _evaluate_scaled(cfg.for_eval(), actors, env_params, world, scenarios, EVAL_SEED, scales)


class TrainResult(NamedTuple):
    """Arrays only; K = population size, T = evaluation points."""

    state: object  # (K, ...) final agent states (ddpg.AgentState or ppo.PPOState)
    eval_steps: np.ndarray  # (T,) env steps per agent at each evaluation
    curves: dict  # name -> (T, K): objective, objective_se, success, collision, shaped_return
    failed: np.ndarray  # (K,) bool: diverged (NaN/inf) and stopped learning
    wall_s: float


def population_size(hp) -> int:
    """K for batched Hparams or PPOHparams (leading axis on every leaf)."""
    return int(np.shape(hp.gamma)[0])


def enable_compilation_cache() -> None:
    """With AUTORL_NAV_XLA_CACHE=1, keep compiled XLA programs on disk so that a later process skips compiling the
    same shapes. Off by default: with JAX 0.10.2 on the CPU, reading an executable that another process wrote
    (a search worker, a search killed and resumed) sometimes aborted the reader inside XLA's deserializer. Within
    one process every shape compiles once either way. A size limit turns on JAX's file lock around cache reads and
    writes, so processes that compile the same program at once never share a half-written file."""
    if os.environ.get("AUTORL_NAV_XLA_CACHE", "0") != "1":
        return
    jax.config.update("jax_compilation_cache_dir", str(cache_dir() / "xla"))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    jax.config.update("jax_compilation_cache_max_size", 8 * 2**30)  # [bytes]; least recently used go first


def worlds(cfg: TrainConfig, copies: int = 1):
    """(training world, validation world) of a run (train/buildings.run_worlds); copies: devices that hold them."""
    return run_worlds(cfg, copies)


def _drawing(world, weights, sharding):
    """The world with the curriculum's (B,) building draw weights, copied to each device of sharding."""
    return world._replace(building_weights=spread(jnp.asarray(weights, jnp.float32), sharding, replicate=True))


def agent_sharding(cfg: TrainConfig, k: int):
    """How train() splits a population of k over the devices (devices.population_sharding); None for the torch
    backend, whose updates run outside JAX."""
    return population_sharding(k) if cfg.update_backend == "jax" else None


def run_chunk(cfg: TrainConfig, hparams, world, state, sharding=None):
    """One chunk of the population with the configured update backend: (state, ChunkStats); sharding is the
    population's placement (agent_sharding), None where it is not split."""
    if cfg.update_backend == "torch":
        from autorl_nav.train.torch_chunk import torch_chunk

        return torch_chunk(cfg, hparams, world, state)
    return _chunk(cfg.for_chunk(), hparams, world, state, sharding)


def budget_total(total: int, done: int, rate: float | None, left_s: float) -> int:
    """Env steps the progress bar expects: total, or fewer where the steps per second (rate) cannot reach it in the
    left_s seconds of wall-clock budget left (so its ETA is the budget's, not that of a total never reached)."""
    return total if not rate else int(min(total, done + rate * max(left_s, 0.0)))


def train(cfg: TrainConfig, hparams: Hparams, key: jax.Array, *, out_dir: str | Path | None = None,
          resume: bool = False, progress: bool = True, world=None, eval_world=None,
          max_wall_s: float | None = None, split: bool = True, checkpoint_every_s: float | None = None) -> TrainResult:
    """Train a population (hparams and key with a leading agent axis K) for cfg.total_steps env steps each,
    or until max_wall_s seconds have passed (then it evaluates once more and stops at that chunk). The run directory's
    checkpoint (replay memories included) is rewritten at every evaluation, or with checkpoint_every_s at the first
    evaluation that many seconds after the last one, and at the end. A directory that holds a run is refused without
    resume (RunDirError); resume continues from its checkpoint, with the learning curves cut back to it, or without
    one starts over from step 0 (RunDirWarning), and is refused before anything is written when the checkpoint or
    config.json is another config's. With split, the
    agents are spread over the JAX devices when their count divides K (devices.use_cpu_cores: one CPU device per
    core); each device then compiles for its share of K, so results agree with one device's to float32 rounding."""
    enable_compilation_cache()
    huge_pages_enabled()  # a bad AUTORL_NAV_HUGE_PAGES fails before anything is written
    if cfg.update_backend == "torch" and importlib.util.find_spec("torch") is None:
        raise ValueError("TrainConfig.update_backend 'torch' needs PyTorch: pip install torch==2.13.0 (CPU build)")
    if checkpoint_every_s is not None and not checkpoint_every_s >= 0:
        raise ValueError(f"checkpoint_every_s must be >= 0 s (None: at every evaluation), got {checkpoint_every_s}")
    t0 = time.perf_counter()
    k = population_size(hparams)
    if np.shape(jax.random.key_data(key))[0] != k:
        raise ValueError(f"key must hold one key per agent: {k} agents, got shape {np.shape(jax.random.key_data(key))}")
    run = RunDir(out_dir, cfg, hparams) if out_dir is not None else None
    from_checkpoint = run is not None and run.prepare(resume)  # a refused directory costs no compile
    sharding = agent_sharding(cfg, k) if split else None
    if world is None:
        world, eval_world = worlds(cfg, copies=1 if sharding is None else len(sharding.device_set))
    eval_world = world if eval_world is None else eval_world
    scenarios = eval_scenarios(cfg, jax.tree.map(lambda a: a[0], hparams.env), eval_world)
    hparams, key = spread((hparams, key), sharding)
    world, eval_world, scenarios = spread((world, eval_world, scenarios), sharding, replicate=True)
    state = _init(cfg.for_chunk(), hparams, world, key, sharding)
    history: list[tuple[int, EvalStats]] = []
    weights = None  # the curriculum's (B,) draw weights; None: uniform
    if from_checkpoint:
        loaded, history = run.load(state)
        state = placed_like(loaded, state)
        weights = run.building_weights
        if weights is not None:
            world = _drawing(world, weights, sharding)
    if run is not None:
        run.begin()
    advise_huge_pages(learners.replay_memory(state))  # for the whole run: chunks donate the state, buffers stay put
    per_chunk = cfg.iters_per_chunk * cfg.steps_per_iter
    n_chunks = -(-cfg.total_steps // per_chunk)
    done_chunks = int(np.asarray(state.steps)[0]) // per_chunk
    next_eval = (int(np.asarray(state.steps)[0]) // cfg.eval_every + 1) * cfg.eval_every
    bar = tqdm(total=n_chunks * per_chunk * k, initial=done_chunks * per_chunk * k, unit="step", unit_scale=True,
               desc=f"train {cfg.env.task} x{k}", disable=not progress, smoothing=0.1)
    last_eval = history[-1][1] if history else None
    saved_at = time.perf_counter()
    for _ in range(done_chunks, n_chunks):
        state, stats = run_chunk(cfg, hparams, world, state, sharding)
        steps = int(np.asarray(state.steps)[0])
        train_success = float(np.asarray(stats.successes).sum() / max(int(np.asarray(stats.episodes).sum()), 1))
        if run is not None:
            run.log_chunk(steps, stats, time.perf_counter() - t0)
        out_of_time = max_wall_s is not None and time.perf_counter() - t0 >= max_wall_s
        last = steps >= cfg.total_steps or out_of_time
        if steps >= next_eval or last:
            ev = _evaluate_population(cfg, state, hparams.env, eval_world, scenarios)
            last_eval = jax.tree.map(np.asarray, ev)
            history.append((steps, last_eval))
            next_eval = (steps // cfg.eval_every + 1) * cfg.eval_every
            if cfg.curriculum:
                success = population_success(cfg, state, hparams.env, world, steps)
                weights = learnability_weights(success)
                world = _drawing(world, weights, sharding)
                if run is not None:
                    run.log_curriculum(steps, training_names(cfg), success, weights)
            if run is not None:
                run.log_eval(steps, last_eval, np.asarray(state.diverged), time.perf_counter() - t0)
                run.save_best(state, history)
                if checkpoint_every_s is None or last or time.perf_counter() - saved_at >= checkpoint_every_s:
                    run.save(state, history, weights)
                    saved_at = time.perf_counter()
        bar.update(per_chunk * k)
        budget = {}
        if max_wall_s is not None:
            left = max_wall_s - time.perf_counter() + t0
            bar.total = budget_total(n_chunks * per_chunk * k, bar.n, bar.format_dict["rate"], left)
            budget = {"budget_left_s": f"{max(left, 0):.0f}"}
        bar.set_postfix(train_success=f"{train_success:.2f}",
                        eval_objective=f"{float(np.mean(last_eval.objective)):.2f}" if last_eval is not None else "-",
                        **budget)
        if out_of_time:
            break
    bar.close()
    curves = {name: np.stack([getattr(e, name) for _, e in history]) for name in EvalStats._fields}
    result = TrainResult(state=state, eval_steps=np.array([s for s, _ in history]), curves=curves,
                         failed=np.asarray(state.diverged), wall_s=time.perf_counter() - t0)
    if run is not None:
        run.finish(result)
    return result
