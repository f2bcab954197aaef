"""The evaluation command: outcome codes of scripted policies, aggregates and intervals, shared episodes,
figures and report, resumption, and bad input."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy import stats as sps

from autorl_nav.env.config import make_config
from autorl_nav.eval.cells import DEFAULT_BUCKET, Bucket, Cell, sweep_cells
from autorl_nav.eval.evaluate import Entrant, Evaluation, evaluation
from autorl_nav.eval.metrics import reversals
from autorl_nav.eval.report import write_report
from autorl_nav.eval.results import ResultsDir, ResultsError, read_table
from autorl_nav.eval.scenario_sets import ScenarioError, episode_set
from autorl_nav.eval.stats import aggregate, mean_ci, wilson
from autorl_nav.policies.scripted import into_nearest_wall, stand_still, straight_to_goal
from autorl_nav.sim.maps import save_map
from autorl_nav.sim.procedural import empty_room, generate_office

EPISODES = 6
NO_DRIFT = lambda room: Cell(room, "p2p", "noise", 0, DEFAULT_BUCKET["p2p"], ("process", 0.0))


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    """An empty 12 x 12 m room as a ROS map YAML."""
    return str(save_map(empty_room(12.0, 12.0), tmp_path_factory.mktemp("maps") / "room.yaml"))


@pytest.fixture(scope="module")
def scripted(room, tmp_path_factory):
    """(ResultsDir, rows) of three scripted P2P policies on the room's 'buildings' cell and on a cell without
    process noise (where standing still cannot drift into a wall)."""
    cfg = make_config("p2p")
    entrants = [Entrant(p.name, p.name, cfg, p, None)
                for p in (straight_to_goal(cfg), into_nearest_wall(cfg), stand_still(cfg))]
    cells = sweep_cells("buildings", "p2p", [room]) + [NO_DRIFT(room)]
    out = tmp_path_factory.mktemp("eval")
    results = Evaluation(entrants, cells, EPISODES, out).run(progress=False)
    return results, read_table(out / "results.csv")


def test_scripted_policies_get_the_outcome_codes_they_must(scripted):
    _, rows = scripted
    by = lambda name: [r for r in rows if r["policy"] == name and r["sweep"] == "noise"]
    assert {r["outcome"] for r in by("straight-to-goal")} == {"success"}  # nothing in the way
    assert {r["outcome"] for r in by("into-nearest-wall")} == {"wall_collision"}
    assert {r["outcome"] for r in by("stand-still")} == {"timeout"}
    for r in by("stand-still"):
        assert r["spl"] == 0.0 and r["time_s"] == pytest.approx(0.2 * r["limit_steps"])
    for r in by("straight-to-goal"):
        assert 0.8 < r["spl"] <= 1.0 and r["reversals"] == 0 and math.isnan(r["min_ped_clearance_m"])
        assert r["limit_steps"] > 500  # longer than a training episode
    assert all(r["min_wall_clearance_m"] < 0.25 for r in by("into-nearest-wall"))


def test_every_method_faces_the_same_episodes(scripted, room):
    _, rows = scripted
    refs = {p: [r["reference_m"] for r in rows if r["policy"] == p] for p in ("straight-to-goal", "stand-still")}
    assert refs["straight-to-goal"] == refs["stand-still"]
    a = episode_set(room, "p2p", DEFAULT_BUCKET["p2p"], 12, 48, seed=5)
    b = episode_set(room, "p2p", DEFAULT_BUCKET["p2p"], 12, 48, seed=5)
    c = episode_set(room, "p2p", DEFAULT_BUCKET["p2p"], 12, 48, seed=6)
    assert np.array_equal(np.asarray(a.scenarios.pose), np.asarray(b.scenarios.pose))
    assert not np.array_equal(np.asarray(a.scenarios.pose), np.asarray(c.scenarios.pose))
    d = np.linalg.norm(np.asarray(a.scenarios.goal) - np.asarray(a.scenarios.pose)[:, :2], axis=1)
    assert ((d >= 5.0) & (d < 10.0)).all() and (a.reference_m >= d - 1e-4).all()


def test_pf_episodes_follow_a_roadmap_path_of_the_requested_length(tmp_path):
    path = str(save_map(generate_office(40.0, 30.0, seed=3), tmp_path / "office.yaml"))
    s = episode_set(path, "pf", Bucket("path", 20.0, 40.0), 8, 48, seed=1)
    assert ((s.reference_m >= 20.0) & (s.reference_m < 40.0)).all()
    n = np.asarray(s.scenarios.path_len)
    verts = np.asarray(s.scenarios.path)
    assert np.allclose(verts[np.arange(8), n - 1], np.asarray(s.scenarios.goal))
    assert np.allclose(verts[:, 0], np.asarray(s.scenarios.pose)[:, :2])
    with pytest.raises(ScenarioError, match="office.yaml.*only .* of 8 PF start-goal pairs"):
        episode_set(path, "pf", Bucket("euclid", 80.0, math.inf), 8, 48)


def test_wilson_and_t_intervals_and_aggregates_on_a_synthetic_table():
    lo, hi = wilson(5, 10)
    assert lo == pytest.approx(0.2366, abs=1e-4) and hi == pytest.approx(0.7634, abs=1e-4)
    assert wilson(0, 20)[0] == 0.0 and 0.1 < wilson(0, 20)[1] < 0.2
    for n in range(1, 300):  # the interval holds its rate exactly, at 0 and 1 too (figures draw p - lo, hi - p)
        for k in (0, n // 3, n):
            lo, hi = wilson(k, n)
            assert lo <= k / n <= hi
    x = np.array([1.0, 2.0, 4.0, 7.0])
    m, a, b = mean_ci(x)
    ref = sps.t.interval(0.95, 3, loc=x.mean(), scale=sps.sem(x))
    assert m == pytest.approx(3.5) and (a, b) == pytest.approx(ref)
    base = dict(task="p2p", building="b", sweep="buildings", pedestrians=0, bucket="euclid5-10", noise_source="",
                noise_level=math.nan, objective=0.0, path_length_m=1.0, time_s=1.0, spl=0.0,
                min_wall_clearance_m=0.1, min_ped_clearance_m=math.nan, mean_abs_omega=0.0, reversals=0)
    rows = [{**base, "policy": "a", "outcome": o} for o in ["success"] * 3 + ["timeout"]]
    rows += [{**base, "policy": "b", "outcome": o} for o in ["wall_collision", "ped_collision"]]
    agg = {a["policy"]: a for a in aggregate(rows)}
    assert agg["a"]["episodes"] == 4 and agg["a"]["success"] == 0.75 and agg["a"]["timeout"] == 0.25
    assert (agg["a"]["success_lo"], agg["a"]["success_hi"]) == pytest.approx(wilson(3, 4))
    assert agg["b"]["wall_collision"] == 0.5 and agg["b"]["success"] == 0.0
    assert math.isnan(agg["b"]["min_ped_clearance_m"])
    assert agg["a"]["spl_lo"] == 0.0  # clipped to the range SPL can take


def test_reversals_count_switches_between_forward_and_reverse():
    v = np.array([[0.5, 0.5, -0.3, 0.0, -0.2, 0.4, 0.01, 0.4, -0.5]])
    alive = np.ones_like(v, bool)
    assert reversals(v, alive).tolist() == [3]  # + + - (0) - + (~0) + -
    alive[0, 5:] = False
    assert reversals(v, alive).tolist() == [1]


def test_figures_and_a_self_contained_report(scripted):
    results, _ = scripted
    report = write_report(results.root)
    text = report.read_text()
    for name in ("success_by_building_p2p", "trajectories_p2p"):
        assert (results.root / "figures" / f"{name}.png").stat().st_size > 5000
        assert (results.root / "figures" / f"{name}.svg").exists()
        assert f"figures/{name}.png" in text
    assert "All rows: task: P2P; building: room" in text and "| straight-to-goal | 100 [" in text
    page = (results.root / "report.html").read_text()
    assert page.count("data:image/png;base64,") >= 2 and "src='figures/" not in page
    assert (results.root / "aggregates.csv").exists()


def test_an_interrupted_evaluation_resumes_without_recomputing(room, tmp_path, monkeypatch):
    cfg = make_config("p2p")
    entrants = [Entrant(p.name, p.name, cfg, p, None) for p in (stand_still(cfg), into_nearest_wall(cfg))]
    cells = sweep_cells("buildings", "p2p", [room])
    Evaluation(entrants, cells, 3, tmp_path).run(progress=False)
    first = (tmp_path / "results.csv").read_text()
    block = ResultsDir(tmp_path).block_path("stand-still", cells[0].id)
    block.write_text(block.read_text()[:-40])  # a block cut short, as by a kill during the write
    ran = []
    original = Evaluation.run_block
    monkeypatch.setattr(Evaluation, "run_block", lambda self, e, c: ran.append(e.label) or original(self, e, c))
    Evaluation(entrants, cells, 3, tmp_path).run(progress=False)
    assert ran == ["stand-still"]  # only the damaged block
    assert (tmp_path / "results.csv").read_text() == first  # same seeds, same rows
    with pytest.raises(ResultsError, match="episodes=3, not 4"):
        Evaluation(entrants, cells, 4, tmp_path).run(progress=False)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    manifest["versions"]["autorl_nav"] = "0.0.1"
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ResultsError, match="autorl-nav 0.0.1"):
        ResultsDir(tmp_path).rows()


def test_bad_input_is_refused_before_any_work(tmp_path, room):
    with pytest.raises(ValueError, match="unknown policy 'nope'"):
        evaluation(["apf", "nope"], [room], ["buildings"], 4, tmp_path / "a")
    with pytest.raises(ValueError, match="no best policy of a finished autorl-nav search"):
        evaluation([f"autorl:{tmp_path / 'nothing'}"], [room], ["buildings"], 4, tmp_path / "a")
    with pytest.raises(ValueError, match="--task pf, but these policies drive another task: apf"):
        evaluation(["apf"], [room], ["buildings"], 4, tmp_path / "b", task="pf")
    with pytest.raises(ValueError, match="two buildings share the label 'room'"):
        evaluation(["apf"], [room, str(tmp_path / "room.yaml")], ["buildings"], 4, tmp_path / "b")
    with pytest.raises(ValueError, match="unknown sweep"):
        sweep_cells("everything", "p2p", [room])
    with pytest.raises(ScenarioError, match="room.yaml: only 0 of 4 PF"):  # no 35 m pair in a 12 m room
        evaluation(["prm-dwa"], [room], ["buildings"], 4, tmp_path / "c").run(progress=False)
    assert not (tmp_path / "c").exists()
    cmd = [sys.executable, "-m", "autorl_nav.cli"]
    done = subprocess.run(cmd + ["evaluate", "--policies", "nope", "--out", str(tmp_path / "d")], capture_output=True,
                          text=True)
    assert done.returncode == 2 and "unknown policy 'nope'" in done.stderr
    done = subprocess.run(cmd + ["report", str(tmp_path / "e")], capture_output=True, text=True)
    assert done.returncode == 2 and "no evaluation here" in done.stderr


def test_the_evaluate_command_writes_a_report_and_resumes(tmp_path, room):
    cmd = [sys.executable, "-m", "autorl_nav.cli", "evaluate", "--policies", "apf", "--map", room, "--episodes", "2",
           "--out", str(tmp_path / "ev")]
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "report.md" in done.stdout and (tmp_path / "ev" / "report.html").exists()
    assert len(read_table(tmp_path / "ev" / "results.csv")) == 2
    again = subprocess.run(cmd, capture_output=True, text=True)
    assert again.returncode == 0 and "resuming: 1 of 1 blocks already in" in again.stderr


def test_the_length_sweep_skips_buckets_a_small_building_cannot_fill(tmp_path, room):
    results = evaluation(["prm-apf"], [room], ["length"], 2, tmp_path).run(progress=False)
    skipped = results.manifest()["skipped"]
    assert sorted(skipped) == sorted(f"pf_room_length_p{n}_path{lo}-{hi}" for n in (0, 20)
                                     for lo, hi in ((20, 40), (40, 60), (60, 80), (80, 100)))
    assert all("too small for this bucket" in why for why in skipped.values())
    rows = results.rows()
    assert {(r["pedestrians"], r["bucket"]) for r in rows} == {(0, "path10-20"), (20, "path10-20")}
    assert "## Cells not run" in write_report(tmp_path).read_text()
