"""Successive halving inside one CMA-ES generation: every trial trains to the first rung's steps, the best 1/eta
(by the phase's score) go on to the next rung and the others are pruned, until the survivors reach the full budget.
Without halving a generation has one rung, the full budget. A trial remembers its rung and population directory,
so that a resume rebuilds the same populations (replan)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import optuna
from optuna.trial import TrialState

from autorl_nav.search.trials import PopulationJob, drop_checkpoint

if TYPE_CHECKING:
    from autorl_nav.search.autorl import Search

FINISHED = (TrialState.COMPLETE, TrialState.FAIL, TrialState.PRUNED)  # a trial in these states trains no more


def plan(search: Search, phase: int, generation: int, trials: list[optuna.Trial], reward: dict | None,
         rung: int) -> list[PopulationJob]:
    """Trials of a generation (at a rung) as populations: grouped by static shape, at most preset.population
    per job; each trial remembers its rung and population directory (a resume rebuilds the same jobs)."""
    preset = search.s.preset
    steps = preset.rung_steps[rung]
    groups: dict = {}
    for t in sorted(trials, key=lambda t: t.number):
        setup = search.setup(phase, t.params, reward, steps)
        groups.setdefault(setup[0], []).append((t, setup))
    tag = f"gen{generation:03d}" + (f"_rung{rung}" if len(preset.rung_steps) > 1 else "")
    jobs = []
    for members in groups.values():
        for j in range(0, len(members), preset.population):
            part = members[j:j + preset.population]
            run_dir = search.out / "trials" / f"phase{phase}" / f"{tag}_pop{len(jobs)}"
            for t, _ in part:
                t.set_user_attr("run_dir", str(run_dir))
                t.set_user_attr("rung", rung)
            jobs.append(search.job(phase, [(t.number, setup) for t, setup in part], run_dir))
    return jobs


def replan(search: Search, study: optuna.Study, phase: int, running: list, reward: dict | None) -> list[PopulationJob]:
    """The jobs of an interrupted generation, rebuilt from the run directories its trials remember (with
    every member, told or not, so that each population matches its checkpoint)."""
    everyone = study.get_trials(deepcopy=False)
    jobs = []
    for run_dir in sorted({t.user_attrs["run_dir"] for t in running}):
        members = [t for t in everyone if t.user_attrs.get("run_dir") == run_dir]
        steps = search.s.preset.rung_steps[int(members[0].user_attrs.get("rung", 0))]
        jobs.append(search.job(phase, [(n, search.setup(phase, params, reward, steps))
                                       for n, params in sorted((t.number, t.params) for t in members)],
                               Path(run_dir)))
    return jobs


def run_generation(search: Search, study: optuna.Study, phase: int, generation: int, trials: list[optuna.Trial],
                   jobs: list[PopulationJob], reward: dict | None, n_total: int, executor) -> None:
    """Train a generation on `executor` from the rung of `jobs` on: every rung but the last keeps the best 1/eta
    of the trials (by the phase's score) and prunes the rest; the last rung tells everyone."""
    rungs = search.s.preset.rung_steps
    rung = int(trials[0].user_attrs.get("rung", 0)) if trials else 0
    alive = trials
    while True:
        last = rung == len(rungs) - 1
        label = f"phase {phase} generation {generation}" + (f" rung {rung}" if len(rungs) > 1 else "")
        outcomes = search.run_jobs(study, phase, label, jobs, rungs[rung], alive if last else [], n_total, executor)
        if last:
            return
        alive = prune(search, study, phase, alive, {o["number"]: o for o in outcomes}, rungs[rung])
        for job in jobs:
            drop_checkpoint(job.run_dir)
        rung += 1
        jobs = plan(search, phase, generation, alive, reward, rung)


def prune(search: Search, study: optuna.Study, phase: int, alive: list[optuna.Trial], outcomes: dict,
          steps: int) -> list[optuna.Trial]:
    """Successive halving at one rung: fail the failed, keep the best ceil(n / eta), prune the others (their
    rung score is their reported value, which CMA-ES counts). The survivors, in trial order."""
    ok = []
    for t in alive:
        o = outcomes[t.number]
        if o.get("failed"):
            search.tell(study, phase, t, o)
        else:
            ok.append(t)
    ranked = sorted(ok, key=lambda t: (-search.score(phase, outcomes[t.number]), t.number))
    keep = ranked[:max(1, -(-len(alive) // search.s.preset.halving))]
    for t in ranked[len(keep):]:
        o = outcomes[t.number]
        search.store(t, o)
        t.set_user_attr("pruned_at_steps", steps)
        t.report(search.score(phase, o), steps)
        study.tell(t, state=TrialState.PRUNED)
    return sorted(keep, key=lambda t: t.number)


def steps_trained(study: optuna.Study, rungs: tuple[int, ...]) -> int:
    """Env steps a phase's finished trials trained, every rung they reached counted (rungs: env steps per trial
    at each rung, preset.rung_steps)."""
    return sum(sum(rungs[:int(t.user_attrs.get("rung", 0)) + 1])
               for t in study.get_trials(deepcopy=False, states=FINISHED))
