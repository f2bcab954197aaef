"""Helpers of the search tests: run the tiny search of tests/search_job.py in a fresh process, read its trials, and
share one search between the pytest-xdist workers (the reference searches run once per test run, not per worker)."""

import fcntl
import json
import subprocess
import sys
from pathlib import Path

import optuna
import pytest

from tests.xla_level import default_level_env

ROOT = Path(__file__).resolve().parents[1]


def trials(out: Path | str, study_name: str = "autorl") -> dict:
    """{(phase, number): (state, params, value, intermediate values)} of a search in out/study.db, or in the
    storage at URL out."""
    rows, url = {}, out if isinstance(out, str) else f"sqlite:///{out / 'study.db'}"
    for phase in (1, 2):
        study = optuna.load_study(study_name=f"{study_name}-phase{phase}", storage=url)
        for t in study.get_trials():
            rows[(phase, t.number)] = (t.state.name, t.params, t.value, t.intermediate_values)
    return rows


def job(out: Path, *args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    """`python -m tests.search_job out *args` to its end (asserted successful; stderr's tail shown otherwise)."""
    cmd = [sys.executable, "-m", "tests.search_job", str(out), *args]
    env = default_level_env() if "--quick" in args else None  # its figures were measured at the default level
    try:
        done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout, env=env)
    except subprocess.TimeoutExpired as err:
        tail = err.stderr.decode(errors="replace") if isinstance(err.stderr, bytes) else (err.stderr or "")
        pytest.fail(f"{' '.join(cmd[1:])} ran past {timeout:g} s; stderr ends:\n{tail[-3000:]}")
    assert done.returncode == 0, f"{' '.join(cmd[1:])} exited {done.returncode}; stderr ends:\n{done.stderr[-3000:]}"
    return done


def search(out: Path, *args: str, storage: str | None = None, timeout: float = 600) -> dict | None:
    """Run the tiny search in out in a fresh process (search_job's flags in args); its summary, None where it
    wrote none (--phase1-only)."""
    job(out, storage or "-", *args, timeout=timeout)
    path = out / "summary.json"
    return json.loads(path.read_text()) if path.exists() else None


def cli(*args: str) -> tuple[int, str]:
    """(exit status, stderr) of `autorl-nav *args` in a fresh process (the search command builds its map's world,
    on the device, before it checks the rest of its input: compiles kept out of this process too)."""
    done = subprocess.run([sys.executable, "-m", "autorl_nav.cli", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    return done.returncode, done.stderr


def shared_search(tmp_path_factory, worker_id: str, name: str, *args: str) -> tuple[Path, dict]:
    """(out dir, summary) of the tiny search with `args`, run by whichever xdist worker asks first: the others wait
    on a file lock in the run's shared temporary folder and read its result."""
    root = tmp_path_factory.getbasetemp()
    root = root if worker_id == "master" else root.parent  # xdist: one folder per worker under the run's
    out = root / f"shared_{name}"
    with open(root / f"shared_{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        if not (out / "summary.json").exists():
            search(out, *args)
    return out, json.loads((out / "summary.json").read_text())
