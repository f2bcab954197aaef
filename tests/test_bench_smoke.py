"""The benchmarks keep running: the NumPy baseline builds the package's own state, and every bench/ and
bench/experiments/ script's --smoke run prints JSON lines with the keys its folder's README.md documents (its
`Keys (`script.py`): ...` lines; the smoke runs are in the slow tier) and writes nothing into bench/out/."""

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from autorl_nav.env.config import make_config, make_params
from autorl_nav.env.state import EnvState
from bench.numpy_step import NumpyP2P
from tests.search_runs import ROOT

BENCH = ROOT / "bench"
FOLDERS = (BENCH, BENCH / "experiments")  # the benchmarks, and the experiments that still answer a live question
# a README entry `Keys (`name.py`): a, b, c` or `Keys (`name.py`, which lines): a, b, c`, continued on the lines below
# it up to a blank line or the next entry: each line the script prints has every key of one of its entries, and each
# of its entries is met by a line it prints
KEYS_LINE = re.compile(r"^Keys \(`(?P<script>\w+\.py)`(?:, [^)]*)?\): (?P<keys>.+)$")


def documented_keys() -> dict[str, list[set[str]]]:
    """{script's path under bench/: [the key set of each of its Keys entries]} from the README.md of each folder."""
    entries = []
    for folder in FOLDERS:
        current = None
        for line in (folder / "README.md").read_text().splitlines():
            if m := KEYS_LINE.match(line):
                current = [(folder / m["script"]).relative_to(BENCH).as_posix(), m["keys"]]
                entries.append(current)
            elif current and line.strip():
                current[1] += " " + line
            else:
                current = None
    out = {}
    for script, keys in entries:
        out.setdefault(script, []).append({k.strip() for k in keys.split(",")})
    return out


def scripts() -> list[str]:
    """Every bench/*.py and bench/experiments/*.py that runs as a script, as its path under bench/ (the others,
    numpy_step.py, sb3_ddpg.py and smoke.py, are modules)."""
    return sorted(p.relative_to(BENCH).as_posix() for folder in FOLDERS for p in folder.glob("*.py")
                  if 'if __name__ == "__main__":' in p.read_text())


def files(folder) -> dict:
    """{path: (size, mtime)} of every file under folder."""
    return {p: (p.stat().st_size, p.stat().st_mtime_ns) for p in folder.rglob("*") if p.is_file()}


def test_the_numpy_baseline_steps_the_packages_env_state(room_world):
    """bench/numpy_step.py's state is autorl_nav's EnvState, every field batched, through a reset and autoresets."""
    env = NumpyP2P(make_config("p2p"), make_params("p2p", max_steps=2), room_world)
    rng = np.random.default_rng(0)
    state, obs = env.reset(rng, 8)
    for _ in range(4):  # max_steps 2: every env ends and restarts
        state, obs, reward, terminated, truncated = env.autoreset_step(rng, state, np.zeros((8, 2), np.float32))
    assert isinstance(state, EnvState) and state._fields == EnvState._fields
    assert obs.shape == (8, make_config("p2p").obs_dim) and reward.shape == terminated.shape == (8,)
    assert state.crowd.pos.shape == (8, 0, 2) and state.pose.shape == (8, 3)


def test_every_benchmark_script_documents_the_keys_of_its_lines():
    keys = documented_keys()
    assert sorted(keys) == scripts(), "each folder's README.md needs a Keys line for each of its scripts, and no other"
    assert all(k and "" not in k for sets in keys.values() for k in sets)


@pytest.mark.slow
@pytest.mark.parametrize("script", scripts())
def test_a_benchmarks_smoke_run_prints_the_keys_its_readme_documents(script):
    before = files(BENCH / "out")
    done = subprocess.run([sys.executable, str(BENCH / script), "--smoke"], cwd=ROOT, capture_output=True, text=True,
                          timeout=900)
    assert done.returncode == 0, f"bench/{script} --smoke exited {done.returncode}; stderr ends:\n{done.stderr[-3000:]}"
    lines = [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
    assert lines, f"bench/{script} --smoke printed no JSON line; stdout:\n{done.stdout[-2000:]}"
    wanted = documented_keys()[script]
    for line in lines:
        missing = min((k - line.keys() for k in wanted), key=len)
        assert not missing, f"bench/{script} printed a line without {sorted(missing)} (its README.md): {line}"
    for k in wanted:
        assert any(k <= line.keys() for line in lines), f"no line of bench/{script} has {sorted(k)}"
    assert files(BENCH / "out") == before, f"bench/{script} --smoke wrote into bench/out/"
