"""Packaging and the CLI's help: the LICENSE ships in the wheel, every option has help with its default, --version."""

import argparse
import re
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

import autorl_nav
from autorl_nav.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    """Every subcommand's parser by name, and the top-level parser as "autorl-nav"."""
    top = build_parser()
    sub = next(a for a in top._actions if isinstance(a, argparse._SubParsersAction))
    return {"autorl-nav": top, **sub.choices}


def _pyproject() -> dict:
    """The parsed pyproject.toml."""
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_license_file_is_the_apache_license_pyproject_names():
    text = (ROOT / "LICENSE").read_text()
    project = _pyproject()["project"]
    assert project["license"] == "Apache-2.0"
    assert project["license-files"] == ["LICENSE"]
    assert "Apache License" in text and "Version 2.0, January 2004" in text
    assert "END OF TERMS AND CONDITIONS" in text


def test_wheel_ships_the_license(tmp_path):
    src = tmp_path / "src"  # a copy: pip builds in the source tree, and must not leave build/ in the repository
    shutil.copytree(ROOT / "autorl_nav", src / "autorl_nav", ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, src / name)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", str(src),
                    "-w", str(tmp_path / "dist")], check=True, capture_output=True, timeout=120)
    (wheel,) = (tmp_path / "dist").glob("autorl_nav-*.whl")
    with zipfile.ZipFile(wheel) as zf:
        names = zf.namelist()
        licenses = [n for n in names if n.endswith(".dist-info/licenses/LICENSE")]
        assert licenses, names
        assert zf.read(licenses[0]) == (ROOT / "LICENSE").read_bytes()
        metadata = zf.read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
    assert "License-File: LICENSE" in metadata and "License-Expression: Apache-2.0" in metadata


@pytest.mark.parametrize("cmd", sorted(_subparsers()))
def test_every_option_has_a_help_line(cmd):
    parser = _subparsers()[cmd]
    missing = [a.option_strings or a.dest for a in parser._actions if not (a.help or "").strip()]
    assert not missing, f"{cmd}: options without help: {missing}"


@pytest.mark.parametrize("cmd", sorted(_subparsers()))
def test_help_shows_every_default(cmd):
    parser = _subparsers()[cmd]
    for a in parser._actions:
        shown = " ".join(parser._get_formatter()._format_action(a).split())  # the option's help block, unwrapped
        if a.default in (None, False, [], argparse.SUPPRESS):
            assert not re.search(r"default: (None|False|\[\])", shown), f"{cmd} {a.option_strings}: {shown}"
        else:
            assert f"default: {a.default}" in shown, f"{cmd} {a.option_strings or a.dest}: {a.default!r} not shown"


def test_buffer_size_help_gives_what_the_default_costs():
    from autorl_nav.env.config import make_config
    from autorl_nav.train.config import make_train_config
    from autorl_nav.train.replay import replay_bytes

    train = _subparsers()["train"]
    text = " ".join(train.format_help().split())
    opt = {a.dest: a for a in train._actions}
    assert opt["n_envs"].default is None  # each learner's own: DDPG's (TrainConfig's) for the replay memory
    cfg = make_train_config("p2p", buffer_size=opt["buffer_size"].default)
    env = make_config("p2p")
    per_agent = replay_bytes(cfg.n_envs, cfg.buffer_size // cfg.n_envs, env.frame_dim, env.history)
    per_transition = round(per_agent / cfg.buffer_size)
    total_mb = per_agent * opt["seeds"].default / 1e6
    assert f"{per_transition} bytes" in text
    mb = [int(m) for m in re.findall(r"about (\d+) MB", text)]
    assert mb and any(abs(m - total_mb) <= 0.05 * total_mb for m in mb), (mb, total_mb)


def test_version_prints_the_package_version(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"autorl-nav {autorl_nav.__version__}"
    assert autorl_nav.__version__ == _pyproject()["project"]["version"]


def test_python_m_autorl_nav_runs_the_cli():
    help_ = subprocess.run([sys.executable, "-m", "autorl_nav", "--help"], capture_output=True, text=True,
                           timeout=120, cwd=ROOT)
    assert help_.returncode == 0, help_.stderr
    assert help_.stdout.startswith("usage: autorl-nav") and "train" in help_.stdout
    bad = subprocess.run([sys.executable, "-m", "autorl_nav", "train", "--seeds", "0"], capture_output=True,
                         text=True, timeout=120, cwd=ROOT)
    assert bad.returncode == 2 and "--seeds must be >= 1" in bad.stderr
