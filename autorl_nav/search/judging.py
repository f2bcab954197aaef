"""How a phase names its winner: its top trials are trained again with fresh training seeds, and every seed's
policy is re-evaluated on fresh episodes, so that neither a lucky evaluation nor a lucky training seed wins.
Re-evaluations are stored per seed under "number/replica" (replica 0: the trial's own training run)."""

from __future__ import annotations

import hashlib
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
import optuna
from optuna.trial import TrialState

from autorl_nav.search.halving import FINISHED
from autorl_nav.search.report import copy_policy
from autorl_nav.search.trials import PopulationJob, ReevalJob, drop_checkpoint, run_reeval

if TYPE_CHECKING:
    from autorl_nav.search.autorl import Search

METRICS = ("objective", "success", "shaped_return")


def run_key(number: int, replica: int) -> str:
    """'7/2': the key of trial 7's training seed 2 in the stored re-evaluations."""
    return f"{number}/{replica}"


def missing_seeds(runs: dict, numbers, seeds: int) -> list[tuple[int, int]]:
    """(number, replica) pairs, replica 1 .. seeds-1, that have no stored training run yet."""
    return [(n, r) for n in sorted(numbers) for r in range(1, seeds) if run_key(n, r) not in runs]


def split_evenly(items: list, most: int) -> list[list]:
    """items in ceil(len / most) consecutive parts whose sizes differ by at most one."""
    parts = -(-len(items) // most)
    bounds = np.linspace(0, len(items), parts + 1).round().astype(int)
    return [items[a:b] for a, b in zip(bounds[:-1], bounds[1:])]


def members_tag(members: list[tuple[int, int]]) -> str:
    """A short name for a set of (number, replica) agents: a population directory is never reused by another."""
    return hashlib.sha1(repr(sorted(members)).encode()).hexdigest()[:10]


def judged(runs: dict, number: int, seeds: int) -> dict:
    """A trial's re-evaluation over its `seeds` training seeds: the means of METRICS over the seeds that trained
    (seed 0, the trial's own run, always did), objective_se the standard error of the mean over those seeds (one
    seed: its evaluation's), the seeds' own objectives (None: diverged), and how many diverged."""
    got = [runs[run_key(number, r)] for r in range(seeds)]
    ok = [g for g in got if not g.get("failed")]
    out = {"seeds": seeds, "failed_seeds": len(got) - len(ok), "seed_objectives": [g.get("objective") for g in got]}
    out.update({m: float(np.mean([g[m] for g in ok])) for m in METRICS})
    spread = [g["objective"] for g in ok]
    out["objective_se"] = (float(np.std(spread, ddof=1) / np.sqrt(len(ok))) if len(ok) > 1
                           else float(ok[0]["objective_se"]))
    return out


def name_winner(search: Search, study: optuna.Study, phase: int, reward: dict | None, executor) -> dict:
    """Judge the top trials (and the seeded trial 0) on `executor`: each trained with preset.reeval_seeds training
    seeds (its own and fresh ones) and every seed's policy re-evaluated on fresh episodes; the best mean score wins,
    a trial with a diverged seed only after every trial without one. The winner: {'number', 'params', 'policy',
    'objective', ...}, also stored as the study's "winner" and copied to best/phase<phase>_policy."""
    done = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    if not done:
        raise RuntimeError(f"phase {phase}: every trial failed; see {search.out / 'trials.csv'}")
    seeds, episodes = search.s.preset.reeval_seeds, search.s.preset.reeval_episodes
    top = sorted(done, key=lambda t: t.value, reverse=True)[:search.s.preset.reeval_top]
    chosen = {t.number: t for t in top + [t for t in done if t.number == 0]}
    runs = study.user_attrs.get("reeval_runs", {})  # run_key(number, replica) -> {policy, re-evaluation}
    for n, t in chosen.items():
        runs.setdefault(run_key(n, 0), {"policy": t.user_attrs["policy"]})

    def store(job: PopulationJob, outcomes: list[dict]) -> None:  # a killed judging keeps the seeds it trained
        for o in outcomes:
            keep = ("failed", "error") if o.get("failed") else ("policy", "objective")
            runs[run_key(o["number"], o["replica"])] = {k: o[k] for k in keep}  # objective: its training's
        study.set_user_attr("reeval_runs", runs)
        drop_checkpoint(job.run_dir)

    jobs = seed_jobs(search, phase, chosen, reward, missing_seeds(runs, chosen, seeds))
    if jobs:
        label = f"phase {phase} judging {len(chosen)} trials x {seeds} seeds"
        n_finished = len(study.get_trials(deepcopy=False, states=FINISHED))
        search.run_jobs(study, phase, label, jobs, search.s.preset.steps, [], n_finished, executor, on_result=store)
    futures = {}
    for n, t in chosen.items():
        cfg, hp = search.setup(phase, t.params, reward)
        cfg = replace(cfg, eval_episodes=episodes)
        env_params = {k: np.asarray(v) for k, v in hp.env._asdict().items()}
        for key in [run_key(n, r) for r in range(seeds)]:
            if runs[key].get("failed") or runs[key].get("episodes") == episodes:
                continue  # diverged, or re-evaluated already
            futures[key] = executor.submit(run_reeval, ReevalJob(cfg, env_params, runs[key]["policy"], n))
    for key, fut in futures.items():
        runs[key].update({**fut.result(), "episodes": episodes})
    study.set_user_attr("reeval_runs", runs)
    search.tick(study, every_s=0.0)
    summaries = {str(n): judged(runs, n, seeds) for n in chosen}
    study.set_user_attr("reeval", summaries)

    rank = lambda n: (summaries[str(n)]["failed_seeds"] == 0, search.score(phase, summaries[str(n)]), -n)
    winner = max(chosen, key=rank)
    t = chosen[winner]
    result = {"phase": phase, "number": winner, "params": t.params, "policy": t.user_attrs["policy"],
              "objective": t.user_attrs["objective"], "shaped_return": t.user_attrs["shaped_return"],
              "reeval": summaries[str(winner)], "seeded_reeval": summaries.get("0"),
              "reeval_episodes": episodes, "reeval_seeds": seeds}
    study.set_user_attr("winner", result)
    copy_policy(t.user_attrs["policy"], search.out / "best" / f"phase{phase}_policy")
    return result


def seed_jobs(search: Search, phase: int, chosen: dict, reward: dict | None,
              pairs: list[tuple[int, int]]) -> list[PopulationJob]:
    """Populations that train the (number, replica) pairs to the full budget: grouped by static shape, split
    evenly into at most preset.population agents each, in a directory named after their members."""
    steps = search.s.preset.rung_steps[-1]
    setups = {n: search.setup(phase, chosen[n].params, reward, steps) for n in sorted({n for n, _ in pairs})}
    groups: dict = {}
    for n, r in pairs:
        groups.setdefault(setups[n][0], []).append((n, r))
    jobs = []
    for members in groups.values():
        for part in split_evenly(members, search.s.preset.population):
            run_dir = search.out / "trials" / f"phase{phase}" / f"judging_{members_tag(part)}"
            jobs.append(search.job(phase, [(n, setups[n]) for n, _ in part], run_dir, tuple(r for _, r in part)))
    return jobs


def steps_judging(study: optuna.Study, steps: int) -> int:
    """Env steps a phase spent retraining its top trials with fresh seeds (name_winner), `steps` each."""
    fresh = [k for k in study.user_attrs.get("reeval_runs", {}) if not k.endswith("/0")]
    return len(fresh) * steps
