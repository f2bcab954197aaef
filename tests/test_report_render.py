"""The evaluation report from a results directory written row by row (no rollouts): the trajectory figure's
outcomes of a multi-building report, one structure rendered to Markdown and HTML, compact results tables, and
the run metadata."""

import dataclasses
import json
import math
import re

import numpy as np
import pytest

from autorl_nav import __version__
from autorl_nav.eval import figures
from autorl_nav.eval.cells import DEFAULT_BUCKET, Cell
from autorl_nav.eval.report import write_report
from autorl_nav.eval.results import ResultsDir
from autorl_nav.sim.maps import save_map
from autorl_nav.sim.procedural import empty_room


def _row(policy: str, building: str, episode: int, outcome: str) -> dict:
    """One results row of the 'buildings' sweep of P2P."""
    ok = outcome == "success"
    return {"policy": policy, "task": "p2p", "building": building, "sweep": "buildings", "pedestrians": 0,
            "bucket": str(DEFAULT_BUCKET["p2p"]), "noise_source": "", "noise_level": math.nan, "episode": episode,
            "reference_m": 6.0, "limit_steps": 200, "outcome": outcome, "objective": float(ok),
            "path_length_m": 6.5, "time_s": 20.0, "spl": 0.9 if ok else 0.0, "min_wall_clearance_m": 1.0,
            "min_ped_clearance_m": math.nan, "mean_abs_omega": 0.2 if ok else 0.1, "reversals": 0}


def small_evaluation(root, outcomes: dict[str, dict[str, list[str]]], specs: dict[str, str] | None = None,
                     git_revision: str | None = "0123abcd", origin=(0.0, 0.0, 0.0)) -> ResultsDir:
    """A results directory of P2P 'buildings' cells: outcomes {building: {policy: [outcome per episode]}}, each
    building an empty 12 x 12 m room at origin (x, y, yaw), up to three straight sample trajectories per block,
    stored as the simulator gives them (map-local)."""
    room = dataclasses.replace(empty_room(12.0, 12.0), origin=origin)
    paths = {b: str(save_map(room, root / "maps" / f"{b}.yaml")) for b in outcomes}
    cells = {b: Cell(p, "p2p", "buildings", 0, DEFAULT_BUCKET["p2p"]) for b, p in paths.items()}
    policies = list(dict.fromkeys(p for per in outcomes.values() for p in per))
    episodes = len(next(iter(next(iter(outcomes.values())).values())))
    results = ResultsDir(root / "eval")
    k = min(3, episodes)
    results.open({"episodes": episodes, "seed": 1, "trajectories": k,
                  "policies": {p: (specs or {}).get(p, p) for p in policies}, "configs": {}, "runs": {},
                  "buildings": paths, "cells": [c.id for c in cells.values()]}, {})
    manifest = json.loads(results.manifest_path.read_text())
    manifest["git_revision"] = git_revision
    results.manifest_path.write_text(json.dumps(manifest))
    for b, per in outcomes.items():
        for policy, outs in per.items():
            rows = [_row(policy, b, i, o) for i, o in enumerate(outs)]
            poses = np.stack([np.linspace([2.0, 2.0 + i, 0.0], [8.0, 2.0 + i, 0.0], 11) for i in range(k)])
            results.write_block(policy, cells[b].id, rows, poses, np.full(k, 10),
                                [np.array([[2.0, 2.0 + i], [8.0, 2.0 + i]]) for i in range(k)])
    return results


def _md_table(text: str, first_header: str) -> list[list[str]]:
    """The cells of the Markdown table whose header starts with first_header (separator row dropped)."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(f"| {first_header} |"))
    table = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        table.append([c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]])
    return [table[0]] + table[2:]


def test_the_trajectory_figure_takes_outcomes_from_its_own_building(tmp_path, monkeypatch):
    drawn = {}
    monkeypatch.setattr(figures, "plot_trajectories", lambda occ, res, origin, episodes, out, title: drawn.update(
        episodes=episodes, title=title))
    results = small_evaluation(tmp_path, {"willow": {"apf": ["timeout", "timeout", "success"]},
                                          "office": {"apf": ["success", "success", "success"]}})
    figures.write_figures(results, results.rows())
    assert "willow" in drawn["title"]
    assert [e["success"] for e in drawn["episodes"]["apf"]] == [False, False, True]


def test_the_trajectory_figure_draws_map_local_poses_in_map_coordinates(tmp_path, monkeypatch):
    drawn = {}
    monkeypatch.setattr(figures, "plot_trajectories", lambda occ, res, origin, episodes, out, title: drawn.update(
        origin=origin, episodes=episodes))
    results = small_evaluation(tmp_path, {"utm": {"apf": ["success"]}}, origin=(500000.0, 4000000.0, 0.0))
    figures.write_figures(results, results.rows())
    assert tuple(drawn["origin"]) == (500000.0, 4000000.0)  # the map drawn where its YAML puts it
    e = drawn["episodes"]["apf"][0]
    np.testing.assert_allclose(e["poses"][0, :2], [500002.0, 4000002.0])  # stored (2, 2) from the map's corner
    np.testing.assert_allclose(e["goal"], [500008.0, 4000002.0])


def test_the_trajectory_legend_counts_its_buildings_outcomes(tmp_path):
    results = small_evaluation(tmp_path, {"willow": {"apf": ["timeout", "timeout", "success"]},
                                          "office": {"apf": ["success", "success", "success"]}})
    write_report(results.root)
    svg = (results.root / "figures" / "trajectories_p2p.svg").read_text()
    assert "apf (1/3 reached)" in svg and "apf (3/3 reached)" not in svg  # matplotlib keeps text as comments


def test_the_html_is_the_markdowns_structure_with_code_and_escaping(tmp_path):
    results = small_evaluation(tmp_path, {"room": {"apf": ["success", "timeout"], "dwa": ["timeout", "timeout"]}},
                               specs={"apf": "runs/a|b<c>.npz"})
    text = write_report(results.root).read_text()
    page = (results.root / "report.html").read_text()
    body = re.sub(r"<style>.*?</style>", "", page, flags=re.S)
    assert "`" not in body and "<code>runs/a|b&lt;c&gt;.npz</code>" in body
    assert "<th></th>" not in page and not re.search(r"^\|(\s*\|)+\s*$", text, re.M)  # no empty header row
    assert re.findall(r"^#+ (.*)$", text, re.M) == re.findall(r"<h[12]>(.*?)</h[12]>", page)
    assert len(re.findall(r"<table>", page)) == len(re.findall(r"^\|[- |]*---\|\s*$", text, re.M))
    meta = _md_table(text, "field")
    assert all(len(r) == 2 for r in meta)  # a '|' in a path does not split its cell
    assert [r for r in meta if r[0] == "policies"] == [["policies", r"apf (`runs/a\|b<c>.npz`), dwa (`dwa`)"]]


def test_the_results_table_states_constant_columns_once_and_drops_empty_ones(tmp_path):
    results = small_evaluation(tmp_path, {"room": {"apf": ["success", "timeout"], "dwa": ["timeout", "timeout"]}})
    text = write_report(results.root).read_text()
    table = _md_table(text, "policy")
    header = table[0]
    assert "setting" not in header  # empty in the buildings sweep
    for constant in ("task", "building", "episodes", "wall coll. %", "path [m]"):
        assert constant not in header
    assert header[:2] == ["policy", "success % [95 % CI]"] and "mean abs ω [rad/s]" in header
    assert [r[0] for r in table[1:]] == ["apf", "dwa"]
    note = next(line for line in text.splitlines() if line.startswith("All rows:"))
    for part in ("task: P2P", "building: room", "episodes: 2", "wall coll. %: 0", "path [m]: 6.5"):
        assert part in note
    page = (results.root / "report.html").read_text()
    assert "All rows: task: P2P" in page and "<th>setting</th>" not in page


def test_two_buildings_keep_the_building_column(tmp_path):
    results = small_evaluation(tmp_path, {"willow_garage": {"apf": ["success", "timeout"]},
                                          "office": {"apf": ["success", "success"]}})
    table = _md_table(write_report(results.root).read_text(), "policy")
    assert "building" in table[0]
    assert [r[table[0].index("building")] for r in table[1:]] == ["willow_garage", "office"]


@pytest.mark.parametrize("revision", [None, "0123abcd"])
def test_the_metadata_shows_the_version_and_never_a_revision_of_none(tmp_path, revision):
    results = small_evaluation(tmp_path, {"room": {"apf": ["success", "timeout"]}}, git_revision=revision)
    text = write_report(results.root).read_text()
    page = (results.root / "report.html").read_text()
    meta = dict(_md_table(text, "field")[1:])
    assert meta["autorl-nav version"] == __version__
    assert "None" not in text and "None" not in page
    if revision is None:
        assert meta["git revision"] == "unknown (installed without git)"
    else:
        assert meta["git revision"] == "`0123abcd`" and "<code>0123abcd</code>" in page
