"""Resuming an evaluation only with the same policy and map content, the --out directories it refuses, and the
checks of stored rows when the report rebuilds (one evaluation of 2 episodes, computed once per module)."""

import json
import shutil
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from autorl_nav.eval.evaluate import Evaluation, evaluation
from autorl_nav.eval.fingerprints import map_sha256, policy_sha256
from autorl_nav.eval.report import write_report
from autorl_nav.eval.results import ResultsDir, ResultsError, read_table
from autorl_nav.policies.registry import make_policy
from autorl_nav.policies.saved import BUNDLED, BUNDLED_FILES
from autorl_nav.sim.maps import save_map
from autorl_nav.sim.procedural import empty_room

CLI = [sys.executable, "-m", "autorl_nav.cli"]
EPISODES = 2


def _copy_policy(name: str, stem) -> None:
    """Copy a bundled policy's .npz and .json to stem.npz and stem.json."""
    for suffix in (".npz", ".json"):
        shutil.copyfile(BUNDLED / f"{BUNDLED_FILES[name]}{suffix}", f"{stem}{suffix}")


def _ask(base, episodes: int = EPISODES) -> Evaluation:
    """The evaluation of base/pol on base/room.yaml into base/eval."""
    return evaluation([str(base / "pol")], [str(base / "room.yaml")], ["buildings"], episodes, base / "eval")


@pytest.fixture(scope="module")
def template(tmp_path_factory):
    """A folder with room.yaml (an empty 12 x 12 m room), pol.npz/json (a copy of bc) and eval/, their evaluation."""
    base = tmp_path_factory.mktemp("template")
    save_map(empty_room(12.0, 12.0), base / "room.yaml")
    _copy_policy("bc", base / "pol")
    _ask(base).run(progress=False)
    return base


@pytest.fixture
def base(template, tmp_path):
    """A private copy of the template (the same files, so the same content hashes, under another path)."""
    shutil.copytree(template, tmp_path / "t")
    return tmp_path / "t"


def _block(base) -> tuple:
    """(csv, record, trajectories) paths of the evaluation's only block."""
    results = ResultsDir(base / "eval")
    cell = results.manifest()["request"]["cells"][0]
    return results.block_path("pol", cell), results.record_path("pol", cell), results.trajectory_path("pol", cell)


def _fake_run_block(base, ran: list):
    """A stand-in for Evaluation.run_block that records the label and returns the block's stored rows with blank
    trajectories (no compile)."""
    rows = read_table(_block(base)[0])

    def run_block(self, entrant, cell):
        ran.append(entrant.label)
        traj = SimpleNamespace(poses=np.zeros((EPISODES, 2, 3)), length=np.ones(EPISODES, np.int32))
        return rows, traj, SimpleNamespace(paths=[np.zeros((2, 2))] * EPISODES)
    return run_block


def _snapshot(folder) -> dict:
    """{relative path: bytes} of every file under folder."""
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_the_same_content_resumes_and_a_replaced_policy_or_map_is_refused(base, monkeypatch):
    ran = []
    monkeypatch.setattr(Evaluation, "run_block", lambda self, e, c: ran.append(e.label))
    _ask(base).run(progress=False)  # copied files, another path: the same content, nothing recomputed
    assert ran == []
    before = _snapshot(base / "eval")

    _copy_policy("ddpg-hand", base / "pol")  # another network behind the same label
    with pytest.raises(ResultsError, match=r"the policy 'pol' \(.*pol\) is not the one evaluated here.*new --out"):
        _ask(base).run(progress=False)
    _copy_policy("bc", base / "pol")
    save_map(empty_room(10.0, 12.0), base / "room.yaml")  # another map behind the same building name
    with pytest.raises(ResultsError, match="the map of building 'room' .* is not the one evaluated here"):
        _ask(base).run(progress=False)
    assert _snapshot(base / "eval") == before and ran == []  # nothing rewritten, nothing computed


def test_a_deleted_stale_block_is_recomputed_with_the_new_file(base, monkeypatch):
    ran = []
    monkeypatch.setattr(Evaluation, "run_block", _fake_run_block(base, ran))
    _copy_policy("ddpg-hand", base / "pol")
    shutil.rmtree(base / "eval" / "blocks" / "pol")  # as the refusal's message says
    _ask(base).run(progress=False)
    assert ran == ["pol"]
    hashes = json.loads((base / "eval" / "manifest.json").read_text())["request"]["hashes"]
    assert hashes["policies"]["pol"] == policy_sha256(str(base / "pol"), make_policy("ddpg-hand")[0])


def test_content_hashes_follow_the_bytes_of_policy_files_and_maps(tmp_path):
    _copy_policy("bc", tmp_path / "a")
    _copy_policy("bc", tmp_path / "b")
    cfg = make_policy("bc")[0]
    assert policy_sha256(str(tmp_path / "a"), cfg) == policy_sha256(str(tmp_path / "b.npz"), cfg) == \
        policy_sha256("bc", cfg)
    doc = json.loads((tmp_path / "b.json").read_text())
    doc["meta"]["note"] = "edited"
    (tmp_path / "b.json").write_text(json.dumps(doc))
    assert policy_sha256(str(tmp_path / "b"), cfg) != policy_sha256(str(tmp_path / "a"), cfg)
    apf_cfg = make_policy("apf")[0]
    assert policy_sha256("apf", apf_cfg) != policy_sha256("dwa", apf_cfg) != policy_sha256("prm-rl", apf_cfg)
    save_map(empty_room(12.0, 12.0), tmp_path / "m" / "room.yaml")
    first = map_sha256(str(tmp_path / "m" / "room.yaml"))
    yaml_text = (tmp_path / "m" / "room.yaml").read_text()
    (tmp_path / "m" / "room.yaml").write_text(yaml_text.replace("resolution: 0.05", "resolution: 0.1"))
    assert "resolution: 0.1" in (tmp_path / "m" / "room.yaml").read_text()
    second = map_sha256(str(tmp_path / "m" / "room.yaml"))
    image = next(p for p in (tmp_path / "m").iterdir() if p.suffix != ".yaml")
    image.write_bytes(image.read_bytes() + b"\0")
    assert len({first, second, map_sha256(str(tmp_path / "m" / "room.yaml"))}) == 3
    assert map_sha256("willow_garage") == map_sha256("willow_garage")


def test_out_must_not_be_a_file_a_training_run_or_a_folder_of_other_files(base):
    room, pol = str(base / "room.yaml"), str(base / "pol")
    (base / "file.txt").write_text("keep me")
    run = base / "run"
    run.mkdir()
    for name in ("config.json", "train.csv"):
        (run / name).write_text("{}")
    search = base / "search"
    search.mkdir()
    (search / "study.db").write_bytes(b"")
    cases = [(base / "file.txt", "is a file, not a directory"), (base / "file.txt" / "sub", "is a file"),
             (run, "a training run directory .config.json, train.csv.*--out .*run/evaluation"),
             (search, "an AutoRL search directory .study.db."), (base, "holds other files .eval, file.txt")]
    before = _snapshot(base)
    for out, why in cases:
        with pytest.raises(ResultsError, match=why):
            evaluation([pol], [room], ["buildings"], EPISODES, out)
    assert _snapshot(base) == before
    evaluation([pol], [room], ["buildings"], EPISODES, search / "evaluation")  # a search's evaluation/ folder
    done = subprocess.run(CLI + ["evaluate", "--policies", pol, "--map", room, "--episodes", "1", "--out",
                                 str(base / "file.txt")], capture_output=True, text=True)
    assert done.returncode == 2 and "is a file, not a directory" in done.stderr and "Traceback" not in done.stderr
    assert _snapshot(base) == before


def _edit_line(path, line: int, old: str, new: str) -> None:
    """Replace old by new in one line (1: the header) of a text file."""
    lines = path.read_text().splitlines(keepends=True)
    assert old in lines[line - 1]
    lines[line - 1] = lines[line - 1].replace(old, new, 1)
    path.write_text("".join(lines))


def test_the_report_refuses_a_block_with_an_unknown_outcome(base):
    csv_path, _, _ = _block(base)
    outcome = read_table(csv_path)[1]["outcome"]
    _edit_line(csv_path, 3, f",{outcome},", ",banana,")
    with pytest.raises(ResultsError, match=rf"{csv_path}, row 2 \(line 3\): unknown outcome 'banana'"):
        write_report(base / "eval")
    done = subprocess.run(CLI + ["report", str(base / "eval")], capture_output=True, text=True)
    assert done.returncode == 2 and "unknown outcome 'banana'" in done.stderr and "Traceback" not in done.stderr
    assert not (base / "eval" / "report.md").exists() or "banana" not in (base / "eval" / "report.md").read_text()


def test_the_report_refuses_edited_or_damaged_block_files(base):
    csv_path, record, trajectories = _block(base)
    outcome = read_table(csv_path)[0]["outcome"]
    other = "success" if outcome != "success" else "timeout"
    _edit_line(csv_path, 2, f",{outcome},", f",{other},")  # a known outcome, but not what was measured
    with pytest.raises(ResultsError, match=f"{csv_path}: changed since it was written"):
        write_report(base / "eval")
    _edit_line(csv_path, 2, f",{other},", f",{outcome},")
    write_report(base / "eval")  # as written: fine again
    trajectories.write_bytes(trajectories.read_bytes()[:-10])
    with pytest.raises(ResultsError, match=f"{trajectories}: changed since it was written"):
        write_report(base / "eval")
    good = record.read_text()
    record.write_text("{")
    with pytest.raises(ResultsError, match=f"{record}: not a readable block record"):
        write_report(base / "eval")
    record.write_text(good)
    csv_path.write_text(csv_path.read_text().splitlines()[0] + "\n")  # header only: what was measured is gone
    with pytest.raises(ResultsError, match=f"{csv_path}: 0 episodes, the evaluation asked for {EPISODES}"):
        ResultsDir(base / "eval").rows()


def test_the_report_checks_results_csv_against_the_blocks(base):
    table = base / "eval" / "results.csv"
    good = table.read_text()
    outcome = read_table(table)[0]["outcome"]
    _edit_line(table, 2, f",{outcome},", ",banana,")
    with pytest.raises(ResultsError, match=rf"{table}, row 1 \(line 2\): unknown outcome 'banana'"):
        write_report(base / "eval")
    _edit_line(table, 2, ",banana,", ",timeout," if outcome != "timeout" else ",success,")
    with pytest.raises(ResultsError, match=rf"{table}, row 1 \(line 2\): not a row of any stored block"):
        write_report(base / "eval")
    table.write_text(good.splitlines(keepends=True)[0])  # stale (an interrupted resume): rebuilt, not refused
    write_report(base / "eval")
    assert table.read_text() == good


def test_a_directory_without_hashes_is_reported_but_not_resumed(base):
    manifest = base / "eval" / "manifest.json"
    m = json.loads(manifest.read_text())
    m["format_version"] = 1
    del m["request"]["hashes"]
    manifest.write_text(json.dumps(m))
    for record in (base / "eval" / "blocks").glob("*/*.json"):
        record.unlink()
    assert len(ResultsDir(base / "eval").rows()) == EPISODES
    write_report(base / "eval")
    with pytest.raises(ResultsError, match="stored no content hashes.*evaluate into a new --out"):
        _ask(base).run(progress=False)
    csv_path, _, _ = _block(base)
    _edit_line(csv_path, 2, f",{read_table(csv_path)[0]['outcome']},", ",banana,")
    with pytest.raises(ResultsError, match="unknown outcome 'banana'"):
        write_report(base / "eval")


def test_a_damaged_block_is_recomputed_on_resume(base, monkeypatch):
    ran = []
    monkeypatch.setattr(Evaluation, "run_block", _fake_run_block(base, ran))
    csv_path, _, _ = _block(base)
    good = csv_path.read_text()
    _edit_line(csv_path, 2, f",{read_table(csv_path)[0]['outcome']},", ",banana,")
    _ask(base).run(progress=False)
    assert ran == ["pol"] and csv_path.read_text() == good
    write_report(base / "eval")
