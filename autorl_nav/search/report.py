"""The search's result files, written from the Optuna storage, each replaced atomically: trials.csv (every trial
of both phases), best_curves.json (learning curves of each phase's best trial), the figures, and the current best
policy."""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
from pathlib import Path

import optuna
from optuna.trial import TrialState

from autorl_nav.files import replace_file

COLUMNS = ("phase", "number", "generation", "state", "value", "objective", "objective_se", "success", "collision",
           "shaped_return", "reeval_objective", "reeval_objective_se", "reeval_shaped_return", "reeval_seeds",
           "winner", "seeded", "wall_s", "policy", "error")


def replace_text(path: Path, text: str) -> None:
    """Write text to path through a temporary file and a rename."""
    replace_file(path, text.encode())


def best_trial(study: optuna.Study):
    """The completed trial with the highest value, or None."""
    done = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    return max(done, key=lambda t: t.value) if done else None


def copy_policy(src: str, dst: Path) -> None:
    """Copy a saved policy pair (.npz + .json) to dst, each file replaced atomically."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    for suffix in (".npz", ".json"):
        tmp = dst.with_name(f".{dst.name}{suffix}.tmp")
        shutil.copyfile(Path(src).with_suffix(suffix), tmp)
        os.replace(tmp, dst.with_suffix(suffix))


def export_best(study: optuna.Study, phase: int, out: Path) -> None:
    """After a generation: the phase's best trial so far as out/best_policy (+ best_policy_trial.json)."""
    best = best_trial(study)
    if best is not None:
        copy_policy(best.user_attrs["policy"], out / "best_policy")
        replace_text(out / "best_policy_trial.json", json.dumps(
            {"phase": phase, "number": best.number, "value": best.value, "params": best.params}, indent=1))


def phase_studies(storage, prefix: str) -> dict[int, optuna.Study]:
    """{phase: study} of the phases that exist in the storage."""
    names = {s.study_name for s in optuna.get_all_study_summaries(storage)}
    return {p: optuna.load_study(study_name=f"{prefix}-phase{p}", storage=storage) for p in (1, 2)
            if f"{prefix}-phase{p}" in names}


def trial_rows(study: optuna.Study, phase: int) -> list[dict]:
    """One flat row per trial: outcome, re-evaluation and parameters (p.<name>)."""
    reeval = study.user_attrs.get("reeval", {})
    winner = (study.user_attrs.get("winner") or {}).get("number")
    rows = []
    for t in study.get_trials(deepcopy=False):
        a, r = t.user_attrs, reeval.get(str(t.number), {})
        row = {"phase": phase, "number": t.number, "generation": a.get("generation"), "state": t.state.name,
               "value": t.value, "seeded": a.get("seeded", ""), "reeval_objective": r.get("objective"),
               "reeval_objective_se": r.get("objective_se"), "reeval_shaped_return": r.get("shaped_return"),
               "reeval_seeds": r.get("seeds"), "winner": t.number == winner,
               "error": (a.get("error") or "").splitlines()[0] if a.get("error") else ""}
        row.update({k: a.get(k) for k in ("objective", "objective_se", "success", "collision", "shaped_return",
                                          "wall_s", "policy")})
        row.update({f"p.{k}": v for k, v in t.params.items()})
        rows.append(row)
    return rows


def write_trials_table(storage, prefix: str, path: Path) -> list[dict]:
    """Write trials.csv and best_curves.json (learning curves of each phase's winner, or of its best trial before
    it has one) next to it; returns the rows."""
    studies = phase_studies(storage, prefix)
    rows = [row for p, st in studies.items() for row in trial_rows(st, p)]
    params = sorted({k for r in rows for k in r if k.startswith("p.")})
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=[*COLUMNS, *params])
    w.writeheader()
    w.writerows(rows)
    replace_text(Path(path), buf.getvalue())
    curves = {}
    for p, st in studies.items():
        winner = st.user_attrs.get("winner")  # once a phase is judged, its winner; before, its best trial so far
        best = st.trials[winner["number"]] if winner else best_trial(st)
        if best is not None:
            curves[str(p)] = {"number": best.number, "winner": bool(winner),
                              "eval_steps": best.user_attrs.get("eval_steps", []),
                              "curve": best.user_attrs.get("curve", {})}
    replace_text(Path(path).with_name("best_curves.json"), json.dumps(curves, indent=1))
    return rows


def write_outputs(storage, prefix: str, out: Path, phase2_objective: str) -> None:
    """trials.csv, best_curves.json and the search figures (PNG + SVG) in out."""
    from autorl_nav.plots import plot_best_curves, plot_search

    write_trials_table(storage, prefix, out / "trials.csv")
    labels = {1: "true objective", 2: "true objective" if phase2_objective == "true" else "shaped return"}
    plot_search(out / "trials.csv", out / "search_progress", labels)
    plot_best_curves(out / "best_curves.json", out / "best_learning_curves")
