"""`autorl-nav evaluate`: every policy on every cell of the requested sweeps, vmapped over each cell's episodes,
stored block by block so that an interrupted evaluation resumes where it stopped (a stored block counts only for
the same policy and map content: eval/fingerprints.py)."""

from __future__ import annotations

import dataclasses
import math
import sys
import zlib
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from autorl_nav.env.config import EnvConfig, eval_params, make_params
from autorl_nav.env.env import NavEnv
from autorl_nav.env.world_cache import get_world
from autorl_nav.eval.cells import PEDESTRIAN_COUNTS, Cell, building_label, sweep_cells
from autorl_nav.eval.episodes import EPISODE_SEED, rollout_batch
from autorl_nav.eval.fingerprints import map_sha256, policy_sha256
from autorl_nav.eval.metrics import episode_metrics
from autorl_nav.eval.results import COLUMNS, ResultsDir, check_out, write_table
from autorl_nav.eval.rollout import Trajectory
from autorl_nav.eval.scenario_sets import EpisodeSet, ScenarioError, episode_set, limit_steps
from autorl_nav.policies.base import Policy
from autorl_nav.policies.registry import make_policy, saved_file
from autorl_nav.sim.maps import load_map

PED_SLOTS = max(PEDESTRIAN_COUNTS)  # one compiled crowd size for every cell with pedestrians
STEP_ROUNDING = 100  # rollout lengths are rounded up to this, so cells share compilations [steps]


class Entrant(NamedTuple):
    """A policy to evaluate: its label in the results, what was asked for, its config and itself."""

    label: str
    spec: str
    cfg: EnvConfig
    policy: Policy
    run_dir: str | None  # the AutoRL run it came from (autorl:RUN_DIR), for the report's search figures


def resolve(spec: str) -> Entrant:
    """An Entrant of a registry name, a saved policy file, or autorl:RUN_DIR (the search's best policy)."""
    if spec.startswith("autorl:"):
        run = Path(spec[len("autorl:"):])
        cfg, policy = make_policy(saved_file(spec))
        return Entrant(f"autorl-{building_label(run.resolve().name)}", spec, cfg, policy, str(run))
    cfg, policy = make_policy(spec)
    label = spec if "/" not in spec and not spec.endswith((".npz", ".json")) else Path(spec).stem
    return Entrant(building_label(label), spec, cfg, policy, None)


def _runner(env: NavEnv, policy: Policy, n_steps: int):
    """jit(params, world, scenarios (n, ...), keys (n,), limits (n,)) -> Trajectory (n, ...) of
    episodes.rollout_batch; each episode ends at its own time limit."""
    return jax.jit(lambda params, world, scns, keys, limits: rollout_batch(env, policy, params, world, scns, keys,
                                                                         limits, n_steps))


def cell_keys(cell: Cell, n: int, seed: int) -> jax.Array:
    """(n,) rollout keys of a cell (noise, crowd): the same for every policy."""
    return jax.random.split(jax.random.fold_in(jax.random.key(seed), zlib.crc32(cell.id.encode())), n)


class Evaluation:
    """One evaluation: entrants x cells into a ResultsDir."""

    def __init__(self, entrants: list[Entrant], cells: list[Cell], episodes: int, out: str | Path,
                 seed: int = EPISODE_SEED, trajectories: int = 3):
        if episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {episodes}")
        self.entrants, self.cells, self.episodes, self.seed = entrants, cells, episodes, seed
        self.trajectories = min(trajectories, episodes)
        check_out(out)  # a file, a training run or a folder of other files: refused before any work
        self.results = ResultsDir(out)
        self.policy_hashes = {e.label: policy_sha256(e.spec, e.cfg) for e in entrants}
        self._sets: dict[tuple, EpisodeSet] = {}
        self._runners: dict[tuple, object] = {}

    def episode_set(self, cell: Cell) -> EpisodeSet:
        """The cell's episodes (drawn once per building, task and bucket), paths padded as the building's world."""
        key = (cell.building, cell.task, cell.bucket)
        if key not in self._sets:
            max_vertices = get_world(cell.building).paths.shape[1]
            self._sets[key] = episode_set(cell.building, cell.task, cell.bucket, self.episodes, max_vertices,
                                          self.seed)
        return self._sets[key]

    def plan(self) -> tuple[list[Cell], dict[str, str]]:
        """(cells that can run, {cell id: why not}); only length-sweep buckets a building cannot fill are
        skipped, anything else that cannot be drawn is an error."""
        runnable, skipped = [], {}
        for cell in self.cells:
            try:
                self.episode_set(cell)
                runnable.append(cell)
            except ScenarioError as e:
                if cell.sweep != "length":
                    raise
                skipped[cell.id] = str(e)
        return runnable, skipped

    def run_block(self, entrant: Entrant, cell: Cell) -> tuple[list[dict], Trajectory, EpisodeSet]:
        """Rows of one policy on one cell, its trajectories and episodes."""
        slots = 0 if cell.pedestrians == 0 else PED_SLOTS
        cfg = dataclasses.replace(entrant.cfg, n_pedestrians=slots, ped_count_min=-1)  # the cell's count
        world = get_world(cell.building)
        eset = self.episode_set(cell)
        params = make_params(cfg.task, ped_count=cell.pedestrians, **cell.noise_overrides())
        limits = limit_steps(eset.reference_m, int(params.max_steps), cfg.v_max, cfg.dt)
        n_steps = int(math.ceil(limits.max() / STEP_ROUNDING) * STEP_ROUNDING)
        key = (entrant.label, slots, n_steps, cell.building)
        if key not in self._runners:
            self._runners[key] = _runner(NavEnv(cfg), entrant.policy, n_steps)
        traj = self._runners[key](eval_params(params), world, eset.scenarios, cell_keys(cell, self.episodes, self.seed),
                                  jnp.asarray(limits))
        metrics = episode_metrics(traj, eset.reference_m, cfg.dt)
        noise_source, noise_level = cell.noise if cell.noise else ("", math.nan)
        rows = [{"policy": entrant.label, "task": cell.task, "building": building_label(cell.building),
                 "sweep": cell.sweep, "pedestrians": cell.pedestrians, "bucket": str(cell.bucket),
                 "noise_source": noise_source, "noise_level": noise_level, "episode": i,
                 "reference_m": float(eset.reference_m[i]), "limit_steps": int(limits[i]),
                 **{k: v[i].item() for k, v in metrics.items()}} for i in range(self.episodes)]
        return rows, traj, eset

    def run(self, progress: bool = True) -> ResultsDir:
        """Evaluate every missing block, then write results.csv (the report adds aggregates and figures)."""
        map_hashes = {}
        for b in dict.fromkeys(c.building for c in self.cells):
            load_map(b)  # a missing or malformed map fails before any work
            map_hashes[building_label(b)] = map_sha256(b)
        request = {"episodes": self.episodes, "seed": self.seed, "trajectories": self.trajectories,
                   "policies": {e.label: e.spec for e in self.entrants},
                   "configs": {e.label: dataclasses.asdict(e.cfg) for e in self.entrants},
                   "runs": {e.label: e.run_dir for e in self.entrants if e.run_dir},
                   "buildings": {building_label(c.building): c.building for c in self.cells},
                   "hashes": {"policies": self.policy_hashes, "buildings": map_hashes}}
        self.results.check_resume(request)  # before drawing the episodes
        cells, skipped = self.plan()
        jobs = [(e, c) for c in cells for e in self.entrants if e.cfg.task == c.task]
        self.results.open({**request, "cells": [c.id for c in cells]}, skipped)
        todo = [(e, c) for e, c in jobs if not self.results.has_block(e.label, c.id, self.episodes)]
        if len(todo) < len(jobs) and progress:
            print(f"resuming: {len(jobs) - len(todo)} of {len(jobs)} blocks already in {self.results.root}",
                  file=sys.stderr)
        bar = tqdm(total=len(todo) * self.episodes, unit="ep", desc="evaluate", disable=not progress,
                   dynamic_ncols=True)
        for entrant, cell in todo:
            bar.set_postfix_str(f"{entrant.label} {cell.id}")
            rows, traj, eset = self.run_block(entrant, cell)
            k = self.trajectories
            t = int(np.asarray(traj.length[:k]).max()) + 1
            self.results.write_block(entrant.label, cell.id, rows, np.asarray(traj.poses[:k, :t]),
                                     np.asarray(traj.length[:k]), eset.paths[:k],
                                     {"policy_sha256": self.policy_hashes[entrant.label],
                                      "map_sha256": map_hashes[building_label(cell.building)]})
            bar.update(self.episodes)
        bar.close()
        write_table(self.results.root / "results.csv", self.results.rows(), COLUMNS)
        return self.results


def evaluation(specs: list[str], buildings: list[str], sweeps: list[str], episodes: int, out: str | Path,
               task: str | None = None, seed: int = EPISODE_SEED) -> Evaluation:
    """An Evaluation of the named policies (see resolve) on the sweeps' cells of their own tasks; with task
    given, every policy must drive that task."""
    entrants = [resolve(s) for s in specs]
    labels = [e.label for e in entrants]
    if len(set(labels)) != len(labels):
        raise ValueError(f"two policies share a label: {labels}")
    if task is not None:
        wrong = [f"{e.spec} ({e.cfg.task})" for e in entrants if e.cfg.task != task]
        if wrong:
            raise ValueError(f"--task {task}, but these policies drive another task: {', '.join(wrong)}")
    named = {}
    for b in buildings:
        if named.setdefault(building_label(b), b) != b:
            raise ValueError(f"two buildings share the label {building_label(b)!r} ({named[building_label(b)]}, {b}): "
                             f"rename one of the map files")
    tasks = list(dict.fromkeys(e.cfg.task for e in entrants))
    cells = [c for t in tasks for s in sweeps for c in sweep_cells(s, t, buildings)]
    return Evaluation(entrants, list(dict.fromkeys(cells)), episodes, out, seed)
