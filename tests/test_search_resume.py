"""The AutoRL search killed and resumed, with and without successive halving, and trials that crash or diverge.
Every search is the tiny one of tests/search_job.py, run in a fresh process (see tests/test_search.py); the
reference searches are shared with that module (tests/conftest.py)."""

import csv
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import optuna
import pytest

from tests import search_job
from tests.search_runs import ROOT, search, trials


@pytest.mark.slow  # about 4 min each, 5 with the halving reference's build
@pytest.mark.parametrize("halving", [True, False])  # the halving reference is built first, beside the plain one
def test_a_search_killed_mid_generation_resumes_without_losing_or_repeating_a_trial(request, tmp_path, halving):
    out, _ = request.getfixturevalue("halving_reference" if halving else "reference")
    cmd = [sys.executable, "-m", "tests.search_job", str(tmp_path)] + (["-", "--halving"] if halving else [])
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    # kill while generation 1 trains; with halving, while generation 0's survivors train at the full budget
    marker = tmp_path / "trials" / "phase1" / ("gen000_rung1_pop0" if halving else "gen001_pop0") / "train.csv"
    deadline = time.time() + 300
    while not marker.exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.2)
    assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    url = f"sqlite:///{tmp_path / 'study.db'}"
    before = {t.number: t for t in optuna.load_study(study_name="autorl-phase1", storage=url).get_trials()}
    assert "RUNNING" in [t.state.name for t in before.values()]
    # resume as a user would: the same command again, in a new process
    done = subprocess.run(cmd + ([] if halving else ["-"]) + ["--resume"], cwd=ROOT, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    after = trials(tmp_path)
    assert sorted(after) == sorted(trials(out))  # every trial once, none lost, none repeated
    for n, t in before.items():
        if t.state.name != "RUNNING":
            assert after[(1, n)] == (t.state.name, t.params, t.value, t.intermediate_values)
    assert after == trials(out)  # and training resumed from checkpoints gives the uninterrupted results
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["phase2"]["number"] in (0, 1)
    assert summary["wall_s"] > summary["wall_s_this_run"]  # the killed run's generation 0 is counted too


@pytest.mark.slow  # about 2.5 min
def test_crashed_and_diverged_trials_are_failed_and_the_search_goes_on(tmp_path):
    # --flaky: the phase-1 population holding trial 4 raises RuntimeError("worker lost"); phase 2's trial 1 comes
    # back failed, "diverged (NaN or inf in losses or parameters)"
    summary = search(tmp_path, "--flaky")
    got = trials(tmp_path)
    assert got[(1, 4)][0] == "FAIL" and got[(2, 1)][0] == "FAIL"
    assert all(state == "COMPLETE" for key, (state, *_) in got.items() if key not in ((1, 4), (2, 1)))
    rows = {(r["phase"], r["number"]): r for r in csv.DictReader((tmp_path / "trials.csv").open())}
    assert "worker lost" in rows[("1", "4")]["error"] and "diverged" in rows[("2", "1")]["error"]
    assert summary["phase2"]["number"] == 0


@pytest.mark.slow  # about 3 min: builds the halving reference
def test_successive_halving_prunes_at_the_lower_rung_and_counts_the_steps(reference, halving_reference):
    full, _ = reference
    out, summary = halving_reference
    plain, halved = trials(full), trials(out)
    gen0 = [halved[(1, n)] for n in range(4)]
    assert [state for state, *_ in gen0].count("PRUNED") == 2 and [state for state, *_ in gen0].count("COMPLETE") == 2
    for n in range(4):  # the same first generation is asked; survivors train exactly as without halving
        assert halved[(1, n)][1] == plain[(1, n)][1]
        if halved[(1, n)][0] == "COMPLETE":
            assert halved[(1, n)][2] == plain[(1, n)][2]
    rows = {(r["phase"], r["number"]): r for r in csv.DictReader((out / "trials.csv").open())}
    rung0 = search_job.TINY_HALVING.rung_steps[0]
    for (phase, n), (state, _, _, reported) in halved.items():
        if state == "PRUNED":
            assert reported == {rung0: pytest.approx(float(rows[(str(phase), str(n))]["objective" if phase == 1
                                                                                     else "shaped_return"]))}
    # steps: phase 1 = 4 trials at 600 + 2 at 1,200, then 1 trial at 600 + 1,200; phase 2 = 2 at 600 + 1 at 1,200
    assert search_job.TINY_HALVING.rung_steps == (600, 1200)
    assert summary["env_steps_trained"] == (4 * 600 + 2 * 1200) + (600 + 1200) + (2 * 600 + 1200)
    assert summary["env_steps_without_halving"] == 7 * 1200


@pytest.mark.slow  # the halving reference
def test_the_winners_are_judged_over_their_own_and_a_retrained_training_seed(halving_reference):
    """TINY_HALVING judges over 2 training seeds: each judged trial is trained once more with a fresh key, to the
    full budget, and its mean over both seeds' re-evaluations names the winner."""
    from autorl_nav.policies.saved import load_policy

    out, summary = halving_reference
    url = f"sqlite:///{out / 'study.db'}"
    fresh = 0
    for phase in (1, 2):
        study = optuna.load_study(study_name=f"autorl-phase{phase}", storage=url)
        runs, judged = study.user_attrs["reeval_runs"], study.user_attrs["reeval"]
        winner = summary[f"phase{phase}"]
        assert winner["reeval_seeds"] == 2 and winner["reeval"] == judged[str(winner["number"])]
        for n, j in judged.items():
            own, retrained = runs[f"{n}/0"], runs[f"{n}/1"]
            assert j["seed_objectives"] == [own["objective"], retrained["objective"]]
            assert j["objective"] == pytest.approx((own["objective"] + retrained["objective"]) / 2)
            assert own["policy"] == study.trials[int(n)].user_attrs["policy"] != retrained["policy"]
            a, b = load_policy(own["policy"]).layers, load_policy(retrained["policy"]).layers
            assert len(a) == len(b) and not all(np.array_equal(wa, wb) for (wa, _), (wb, _) in zip(a, b))
            assert "judging_" in retrained["policy"] and own["episodes"] == retrained["episodes"]
        best = max(judged, key=lambda n: (judged[n]["objective"] if phase == 1 else judged[n]["shaped_return"]))
        assert judged[best] == winner["reeval"]
        fresh += len(judged)
    assert summary["env_steps_judging"] == fresh * search_job.TINY_HALVING.steps
    rows = list(csv.DictReader((out / "trials.csv").open()))  # the table marks each phase's winner, once
    assert sorted((r["phase"], r["number"]) for r in rows if r["winner"] == "True") == [
        ("1", str(summary["phase1"]["number"])), ("2", str(summary["phase2"]["number"]))]
    curves = json.loads((out / "best_curves.json").read_text())  # the figure shows the named winners
    assert [curves[p]["number"] for p in ("1", "2")] == [summary["phase1"]["number"], summary["phase2"]["number"]]
    assert not list((out / "trials").rglob("checkpoint.*"))


def _pool_workers(parent: int) -> list[int]:
    """PIDs of the multiprocessing workers (spawned) whose parent is `parent`."""
    pids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
            cmdline = (stat.parent / "cmdline").read_bytes()
        except (OSError, IndexError, ValueError):  # the process ended meanwhile
            continue
        if ppid == parent and b"spawn_main" in cmdline:
            pids.append(int(stat.parent.name))
    return pids


def _alive(pid: int) -> bool:
    """The process exists and is not a zombie."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


def test_sigterm_stops_a_search_and_its_worker_processes(tmp_path):
    """SIGTERM to `autorl-nav search --workers 2` while a worker trains: the search exits with 143 and says how to
    resume, and no worker trains on (before, the workers outlived it and kept writing to its run directories)."""
    room = search_job.room_yaml(str(tmp_path))
    cmd = [sys.executable, "-m", "autorl_nav.cli", "search", "--map", room, "--trials", "4", "--generation", "4",
           "--steps", "3000", "--workers", "2", "--out", str(tmp_path / "s")]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 300
    while not list((tmp_path / "s" / "trials").glob("phase1/*/train.csv")) and proc.poll() is None \
            and time.time() < deadline:
        time.sleep(0.2)
    workers = _pool_workers(proc.pid)
    assert proc.poll() is None and workers, proc.stderr.read().decode()[-2000:]
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) == 143
    assert "--resume continues it" in proc.stderr.read().decode()
    deadline = time.time() + 10
    while any(map(_alive, workers)) and time.time() < deadline:
        time.sleep(0.2)
    assert not any(map(_alive, workers))
