"""provenance(): the git revision recorded beside results is the package checkout's, never that of a repository
the user happens to run from, nor of one that merely contains an installed copy."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import autorl_nav
from autorl_nav.files import provenance

PACKAGE = Path(autorl_nav.__file__).resolve().parent


def _git_repo(folder: Path) -> str:
    """A one-commit git repository in folder; returns its HEAD."""
    run = lambda *a: subprocess.run(["git", "-C", str(folder), *a], check=True, capture_output=True, text=True)  # noqa: E731
    run("init", "-q")
    (folder / "x.txt").write_text("x")
    run("add", "x.txt")
    run("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "x")
    return run("rev-parse", "HEAD").stdout.strip()


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_the_revision_is_not_the_working_directorys_repository(tmp_path, monkeypatch):
    other = _git_repo(tmp_path)
    monkeypatch.chdir(tmp_path)
    assert provenance()["git_revision"] != other


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_a_copy_inside_another_repository_has_no_revision(tmp_path):
    _git_repo(tmp_path)
    shutil.copytree(PACKAGE, tmp_path / "site" / "autorl_nav", ignore=shutil.ignore_patterns("__pycache__", "maps"))
    code = "from autorl_nav.files import provenance; print(provenance()['git_revision'])"
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env={"PYTHONPATH": str(tmp_path / "site"), "PATH": os.environ["PATH"]},
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "None"
