"""AutoRL (the paper's Algorithms 1 and 2): phase 1 shapes the reward for the true objective, phase 2 the
network widths for the shaped return. A thin layer over Optuna ask/tell: ask one CMA-ES generation, train it
as a few vmapped populations (one per static shape), tell all, export the best policy, repeat. How a generation
is trained in rungs is search/halving.py; how a phase's winner is named, search/judging.py."""

from __future__ import annotations

import concurrent.futures as cf
import importlib.util
import json
import time
import warnings
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import optuna
from optuna.trial import TrialState
from tqdm import tqdm

from autorl_nav.search.presets import PHASE2_OBJECTIVES, SearchPreset, hparams_to_numpy, trial_setup
from autorl_nav.search.report import (best_trial, copy_policy, export_best, phase_studies, replace_text,
                                      write_outputs)
from autorl_nav.search.spaces import distributions, search_spaces, seeded_point, space_doc
from autorl_nav.search.storage import (check_storage_url, check_writable, default_url, masked, open_storage,
                                       open_study, stores_study)
from autorl_nav.search.halving import FINISHED, plan, replan, run_generation, steps_trained
from autorl_nav.search.judging import name_winner, steps_judging
from autorl_nav.search.trials import PopulationJob, drop_checkpoint, failed_outcomes, run_population, steps_done
from autorl_nav.train.config import UPDATE_BACKENDS, stack_hparams
from autorl_nav.train.widths import NetworkWidths

optuna.logging.set_verbosity(optuna.logging.WARNING)


@dataclass(frozen=True)
class SearchSettings:
    """One search: what to train, its budget, where its trials are stored."""

    task: str
    map: str
    preset: SearchPreset
    out_dir: str
    storage: str | None = None  # Optuna storage URL; None: sqlite file in out_dir
    study: str = "autorl"  # study name prefix; phases are <study>-phase1 and <study>-phase2
    seed: int = 0  # seeds the samplers and every trial's training key
    ranges: dict = field(default_factory=dict)  # {param: (low, high)} overrides of the default ranges
    phase2_objective: str = "return"  # "return": shaped return as in the paper; "true": the true objective
    backend: str = "jax"  # DDPG update backend
    resume: bool = False
    widths: NetworkWidths | None = None  # phase 1's networks and phase 2's trial 0 (None: the task's paper widths)
    ephemeral_storage: bool = False  # a storage in memory is meant: its trials are lost at the end, never resumed
    pool: dict = field(default_factory=dict)  # TrainConfig's maps, procedural, val_maps, val_procedural and the
    #   env's pedestrians (lo, hi) and no_reverse where set (presets.scene_arguments)

    def __post_init__(self) -> None:
        """Reject values out of range, naming the field, and a backend whose package is not installed."""
        if self.phase2_objective not in PHASE2_OBJECTIVES:
            raise ValueError(f"phase2_objective must be one of {PHASE2_OBJECTIVES}, got {self.phase2_objective!r}")
        if self.backend not in UPDATE_BACKENDS:
            raise ValueError(f"backend must be one of {UPDATE_BACKENDS}, got {self.backend!r}")
        if self.backend == "torch" and importlib.util.find_spec("torch") is None:  # else every trial would fail
            raise ValueError("--backend torch needs PyTorch: pip install 'autorl-nav[torch]' (the CPU build)")
        if self.backend == "torch" and self.preset.algo != "ddpg":
            raise ValueError(f"--backend torch runs DDPG's updates only, not --algo {self.preset.algo}")

    @property
    def storage_url(self) -> str:
        """The storage URL in use."""
        return self.storage or default_url(self.out_dir)


def check_before_start(settings: SearchSettings) -> None:
    """StorageError naming the option unless the search can keep what it makes, checked without creating
    anything: out_dir (or the parent it is made in) writable, the storage URL usable (check_storage_url)."""
    check_writable(settings.out_dir, "--out")
    if settings.storage is not None:  # the default one is a file in out_dir
        check_storage_url(settings.storage, settings.ephemeral_storage)


# CMA-ES's initial step as a fraction of each range (None: Optuna's 1/6). Phase 1 starts near its best trial: most
# rewards in the ranges teach nothing (in the first standard search the 15 rewards after the hand-tuned one all
# scored 0, paying for distance or a crash), so a wide first step lands where the objective is flat.
SIGMA0 = {1: 0.05, 2: None}
JUDGING = ("reeval_top", "reeval_episodes", "reeval_seeds")  # preset fields that only decide how a winner is named


def _sampler(settings: SearchSettings, phase: int, generation: int, study: optuna.Study) -> optuna.samplers.BaseSampler:
    """CMA-ES with margin (integers and widths); the first generation random (after the seeded trial); its
    initial mean the best trial of that first generation and its initial step SIGMA0[phase] of each range.
    Seeded per generation, so a resume asks the same."""
    best = best_trial(study)
    x0 = best.params if best else None
    seed = settings.seed * 1_000 + phase * 100 + generation
    with warnings.catch_warnings():  # x0 is deprecated from Optuna 4.9 (removed in 6, above our pin), margin experimental
        warnings.simplefilter("ignore", FutureWarning)
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.samplers.CmaEsSampler(x0=x0, sigma0=SIGMA0[phase], seed=seed,
                                            popsize=settings.preset.generation,
                                            n_startup_trials=settings.preset.generation, with_margin=True,
                                            consider_pruned_trials=True,
                                            independent_sampler=optuna.samplers.RandomSampler(seed=seed),
                                            warn_independent_sampling=False)


class Search:
    """The driver: runs both phases against one storage, their jobs on the executor given to run."""

    def __init__(self, settings: SearchSettings, progress: bool = True):
        self.s, self.progress = settings, progress
        self.out = Path(settings.out_dir).resolve()  # trials remember absolute run directories
        self.spaces = search_spaces(settings.task, settings.ranges, settings.widths)
        check_before_start(settings)
        if settings.storage is None:  # the default storage lives in the search directory
            self.out.mkdir(parents=True, exist_ok=True)
        self.storage = open_storage(settings.storage_url, settings.ephemeral_storage)
        self.out.mkdir(parents=True, exist_ok=True)
        self.t0 = self.mark = time.perf_counter()

    def stored(self) -> bool:
        """Whether the storage already holds this search (its phase-1 study): what --resume continues."""
        return stores_study(self.storage, f"{self.s.study}-phase1")

    def tick(self, study: optuna.Study, every_s: float = 30.0) -> None:
        """Add the seconds since the last tick to the study's "wall_s" (at most every `every_s`), so that a phase's
        wall-clock adds up over resumes; a kill loses at most `every_s` of it."""
        now = time.perf_counter()
        if now - self.mark >= every_s:
            study.set_user_attr("wall_s", round(study.user_attrs.get("wall_s", 0.0) + now - self.mark, 1))
            self.mark = now

    # --- identity, trial setups and scores ------------------------------------------------------
    def identity(self, phase: int, reward: dict | None) -> dict:
        """What a study's trials were made from; a resumed study must match it exactly. How its winner is judged
        (JUDGING) is left out: a finished phase can be judged again with more seeds or episodes."""
        s = self.s
        preset = {k: v for k, v in asdict(s.preset).items() if k not in JUDGING
                  and not (k == "algo" and v == "ddpg")}  # (a study stored before --algo has no such key)
        widths = {"widths": asdict(s.widths)} if s.widths else {}  # (a study stored before --widths has no such key)
        pool = {"pool": s.pool} if s.pool else {}  # (nor one of a single building, or stored before pools came)
        return json.loads(json.dumps({"task": s.task, "map": s.map, "preset": preset, "seed": s.seed,
                                      "phase": phase, "space": space_doc(self.spaces[phase]), "reward": reward,
                                      "phase2_objective": s.phase2_objective, "backend": s.backend, **widths,
                                      **pool}))

    def setup(self, phase: int, params: dict, reward: dict | None, steps: int | None = None):
        """(TrainConfig, Hparams) of a trial of this phase, trained for `steps` (default: the preset's): phase 1's
        params are its reward, phase 2's its networks."""
        reward_values, widths = ((params, self.s.widths) if phase == 1
                                 else (reward, NetworkWidths.from_params(params)))
        return trial_setup(self.s.task, self.s.map, self.s.preset, reward_values, widths, self.s.backend, steps,
                           self.s.pool)

    def score(self, phase: int, outcome: dict) -> float:
        """The value a phase maximizes: the true objective in phase 1, the shaped return (or objective) in
        phase 2."""
        use_return = phase == 2 and self.s.phase2_objective == "return"
        return float(outcome["shaped_return" if use_return else "objective"])

    # --- ask, train, tell -----------------------------------------------------------------------
    def ask_generation(self, study: optuna.Study, phase: int, generation: int, n: int) -> list[optuna.Trial]:
        """n new trials of one CMA-ES generation."""
        study.sampler = _sampler(self.s, phase, generation, study)
        dists = distributions(self.spaces[phase])
        trials = [study.ask(fixed_distributions=dists) for _ in range(n)]
        for t in trials:
            t.set_user_attr("generation", generation)
        return trials

    def job(self, phase: int, members: list[tuple[int, tuple]], run_dir: Path,
            replicas: tuple[int, ...] = ()) -> PopulationJob:
        """One population job of trials (number, setup: self.setup's (TrainConfig, Hparams)) that share a static
        shape and step budget (with the training seeds `replicas`; (): each trial's own)."""
        numbers, setups = zip(*members)
        hp = hparams_to_numpy(stack_hparams([hp for _, hp in setups]))
        return PopulationJob(setups[0][0], hp, numbers, self.s.seed, phase, str(run_dir), replicas=replicas)

    def run_jobs(self, study: optuna.Study, phase: int, label: str, jobs: list[PopulationJob], steps: int,
                 tell: list[optuna.Trial], n_total: int, executor, on_result=None) -> list[dict]:
        """Train the populations on `executor`; tell each trial of `tell` and call on_result(job, outcomes) as its
        population finishes; every agent's outcome."""
        by_number = {t.number: t for t in tell}
        if getattr(executor, "in_process", False):  # jobs run inside submit: their own bars show progress
            jobs = [replace(job, progress=self.progress) for job in jobs]
        futures = {executor.submit(run_population, job): job for job in jobs}
        total = sum(len(j.numbers) for j in jobs) * steps
        done_before = len(study.get_trials(deepcopy=False, states=FINISHED))
        bar = tqdm(total=total, unit="step", unit_scale=True, disable=not self.progress, smoothing=0.05, desc=label)
        pending, told, outcomes = set(futures), 0, []
        while pending:
            finished, pending = cf.wait(pending, timeout=2.0)
            for fut in [f for f in futures if f in finished]:  # in submission order
                job = futures[fut]
                try:
                    result = fut.result()
                except Exception as err:  # noqa: BLE001 - a lost worker fails its trials, not the search
                    result = failed_outcomes(job, f"{type(err).__name__}: {err}")
                outcomes += result
                if on_result:
                    on_result(job, result)
                for o in result:
                    if o["number"] in by_number:
                        self.tell(study, phase, by_number[o["number"]], o)
                        told += 1
                if tell:
                    drop_checkpoint(job.run_dir)  # every member is told: nothing will resume this population
            steps_now = sum(len(j.numbers) * (steps if f not in pending else steps_done(j.run_dir))
                            for f, j in futures.items())
            bar.set_postfix(trials=f"{done_before + told}/{n_total}", best=_best_text(study), refresh=False)
            bar.update(max(steps_now - bar.n, 0))
            self.tick(study)
        bar.close()
        self.tick(study, every_s=0.0)
        return outcomes

    def store(self, trial: optuna.Trial, outcome: dict) -> None:
        """A trial's outcome as user attributes (parameters are already stored)."""
        for key in ("objective", "objective_se", "success", "collision", "shaped_return", "eval_steps", "curve",
                    "policy", "run_dir", "agent", "wall_s", "error"):
            if key in outcome and outcome[key] is not None:
                trial.set_user_attr(key, outcome[key])

    def tell(self, study: optuna.Study, phase: int, trial: optuna.Trial, outcome: dict) -> None:
        """Store a trial's outcome and finish it: COMPLETE with the phase's score, or FAIL."""
        self.store(trial, outcome)
        if outcome.get("failed"):
            study.tell(trial, state=TrialState.FAIL)
        else:
            study.tell(trial, self.score(phase, outcome))

    # --- one phase, both phases -----------------------------------------------------------------
    def run_phase(self, phase: int, reward: dict | None, executor) -> dict:
        """Run a phase to its trial budget on `executor` (continuing a stored one), re-evaluate its top trials,
        name the winner: {'number', 'params', 'policy', 'objective', ...}."""
        n_total = self.s.preset.phase1_trials if phase == 1 else self.s.preset.phase2_trials
        study = open_study(self.storage, f"{self.s.study}-phase{phase}", self.identity(phase, reward), self.s.resume,
                           ignored={"preset": JUDGING})
        self.mark = time.perf_counter()
        if not study.get_trials(deepcopy=False):
            study.enqueue_trial(seeded_point(self.spaces[phase]), user_attrs={"seeded": "hand-tuned defaults"})
        while True:
            running = study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
            finished = len(study.get_trials(deepcopy=False, states=FINISHED))
            if running:  # a generation interrupted by a kill: train the same trials again, from their checkpoints
                generation = int(running[0].user_attrs["generation"])
                for t in [t for t in running if "run_dir" not in t.user_attrs]:  # killed while being asked
                    study.tell(optuna.Trial(study, t._trial_id), state=TrialState.FAIL)
                running = [t for t in running if "run_dir" in t.user_attrs]
                trials = [optuna.Trial(study, t._trial_id) for t in running]
                jobs = replan(self, study, phase, running, reward)
            elif finished < n_total:
                generation = 1 + max((int(t.user_attrs.get("generation", -1))
                                      for t in study.get_trials(deepcopy=False)), default=-1)
                trials = self.ask_generation(study, phase, generation, min(self.s.preset.generation, n_total - finished))
                jobs = plan(self, phase, generation, trials, reward, 0)
            else:
                break
            if jobs:
                run_generation(self, study, phase, generation, trials, jobs, reward, n_total, executor)
                export_best(study, phase, self.out)
                write_outputs(self.storage, self.s.study, self.out, self.s.phase2_objective)
        return name_winner(self, study, phase, reward, executor)

    def run(self, executor) -> dict:
        """Both phases with jobs on `executor`; returns and writes summary.json."""
        w1 = self.run_phase(1, None, executor)
        w2 = self.run_phase(2, w1["params"], executor)
        copy_policy(w2["policy"], self.out / "best_policy")
        replace_text(self.out / "best_policy_trial.json", json.dumps(
            {"phase": 2, "number": w2["number"], "params": w2["params"], "reward": w1["params"]}, indent=1))
        write_outputs(self.storage, self.s.study, self.out, self.s.phase2_objective)
        studies = list(phase_studies(self.storage, self.s.study).values())
        summary = {"task": self.s.task, "map": self.s.map, **({"pool": self.s.pool} if self.s.pool else {}),
                   "preset": self.s.preset.name, "algo": self.s.preset.algo,
                   "env_steps_trained": sum(steps_trained(st, self.s.preset.rung_steps) for st in studies),
                   "env_steps_without_halving": (self.s.preset.phase1_trials + self.s.preset.phase2_trials)
                   * self.s.preset.steps,
                   "env_steps_judging": sum(steps_judging(st, self.s.preset.steps) for st in studies),
                   "storage": masked(self.s.storage_url),
                   "wall_s": round(sum(st.user_attrs.get("wall_s", 0.0) for st in studies), 1),  # over resumes
                   "wall_s_this_run": round(time.perf_counter() - self.t0, 1),
                   "phase1": w1, "phase2": w2, "best_policy": str(self.out / "best_policy.npz"),
                   "trials_table": str(self.out / "trials.csv"),
                   "figures": [str(self.out / f"{n}.png") for n in ("search_progress", "best_learning_curves")],
                   "dashboard": f"optuna-dashboard {masked(self.s.storage_url)}"}
        replace_text(self.out / "summary.json", json.dumps(summary, indent=1))
        return summary


def _best_text(study: optuna.Study) -> str:
    """'0.42 (#7)' for the best completed trial so far, '-' before one exists."""
    best = best_trial(study)
    return f"{best.value:.3g} (#{best.number})" if best else "-"
