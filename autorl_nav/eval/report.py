"""`autorl-nav report DIR`: report.md and a self-contained report.html (images inlined) of an evaluation, with
every figure, the aggregate tables with 95 % intervals, the AutoRL search figures of evaluated runs, and the
run metadata; both rendered from one list of blocks (eval/document.py)."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

from autorl_nav.eval.document import Block, Code, Figure, Heading, Paragraph, Table, html_page, markdown, plain
from autorl_nav.eval.document import without_uniform_columns
from autorl_nav.eval.figures import write_figures
from autorl_nav.eval.results import ResultsDir, write_table, write_whole
from autorl_nav.eval.stats import aggregate

TITLE = "autorl-nav evaluation report"
SEARCH_FIGURES = (("search_progress", "AutoRL search: trial objectives by generation"),
                  ("best_learning_curves", "AutoRL search: learning curves of each phase's winner"))
SETTING = {"buildings": lambda a: "", "pedestrians": lambda a: f"{a['pedestrians']} pedestrians",
           "length": lambda a: f"{a['bucket']} m, {a['pedestrians']} pedestrians",
           "noise": lambda a: f"{a['noise_source']} {a['noise_level']:g}, {a['pedestrians']} pedestrians"}
HEADER = ["policy", "task", "building", "setting", "episodes", "success % [95 % CI]", "wall coll. %", "ped. coll. %",
          "timeout %", "SPL", "path [m]", "min wall gap [m]", "mean abs ω [rad/s]", "reversals"]
ALWAYS_SHOWN = ("policy", "success % [95 % CI]")  # a results table's columns kept even when constant


def _pct(agg: dict, key: str) -> str:
    """'p [lo, hi]' of a rate in percent."""
    return f"{100 * agg[key]:.0f} [{100 * agg[key + '_lo']:.0f}, {100 * agg[key + '_hi']:.0f}]"


def _num(x: float | None, digits: int = 2) -> str:
    return "" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def _table(aggregates: list[dict], sweep: str) -> Table:
    """Every column of one sweep's aggregates."""
    rows = [[a["policy"], a["task"].upper(), a["building"], SETTING[sweep](a), str(a["episodes"]), _pct(a, "success"),
             f"{100 * a['wall_collision']:.0f}", f"{100 * a['ped_collision']:.0f}", f"{100 * a['timeout']:.0f}",
             _num(a["spl"]), _num(a["path_length_m"], 1), _num(a["min_wall_clearance_m"]),
             _num(a["mean_abs_omega"]), _num(a["reversals"], 1)]
            for a in aggregates if a["sweep"] == sweep]
    return Table(HEADER, rows)


def sweep_section(aggregates: list[dict], sweep: str) -> list[Block]:
    """A sweep's heading and results table without empty columns; the columns with one value in every row are
    stated once above it ("All rows: ..."). Empty when the sweep has no rows."""
    table = _table(aggregates, sweep)
    if not table.rows:
        return []
    table, constants = without_uniform_columns(table, tuple(HEADER.index(h) for h in ALWAYS_SHOWN))
    note = [Paragraph("All rows: " + "; ".join(f"{plain(h)}: {plain(v)}" for h, v in constants) + ".")]
    return [Heading(f"Sweep: {sweep}")] + (note if constants else []) + [table]


def _joined(parts: list[tuple]) -> tuple:
    """Text parts joined by ', '."""
    out: list = []
    for p in parts:
        out += ([", "] if out else []) + list(p)
    return tuple(out) or ("none",)


def _search_blocks(results: ResultsDir, runs: dict[str, str]) -> list[Block]:
    """Blocks of each evaluated AutoRL run: its search figures (copied into DIR/figures) and winners."""
    blocks: list[Block] = []
    for label, run in runs.items():
        run = Path(run)
        blocks.append(Heading(f"AutoRL search behind {label}"))
        summary = run / "summary.json"
        if summary.exists():
            s = json.loads(summary.read_text())
            blocks.append(Paragraph(("Run ", Code(str(run)), f": task {s.get('task', 'unknown')}, map ",
                                     Code(str(s.get("map", "unknown"))), f", preset {s.get('preset', 'unknown')}, "
                                     f"{s.get('env_steps_trained', 0):,} env steps trained in "
                                     f"{s.get('wall_s', 0) / 60:.1f} min.")))
            for phase in ("phase1", "phase2"):
                w = s.get(phase) or {}
                if w:
                    blocks.append(Paragraph(f"{phase}: winner trial {w.get('number')}, objective "
                                            f"{_num(w.get('objective'), 3) or 'unknown'}, shaped return "
                                            f"{_num(w.get('shaped_return'), 2) or 'unknown'}."))
        for stem, caption in SEARCH_FIGURES:
            src = run / f"{stem}.png"
            if src.exists():
                dst = results.root / "figures" / f"search_{label}_{stem}.png"
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(src, dst)
                blocks.append(Figure(dst, caption))
    return blocks


def metadata(m: dict) -> Table:
    """The run metadata of a manifest: what was evaluated, with which versions; unknown values say so."""
    req, versions = m["request"], dict(m.get("versions", {}))
    revision = m.get("git_revision")
    own = versions.pop("autorl_nav", None)
    rows = [["autorl-nav version", own or "unknown"],
            ["git revision", Code(revision) if revision else "unknown (installed without git)"],
            ["policies", _joined([(f"{k} (", Code(v), ")") for k, v in req["policies"].items()])],
            ["buildings", _joined([(f"{k} (", Code(v), ")") for k, v in req.get("buildings", {}).items()])],
            ["other versions", ", ".join(f"{k} {v or 'unknown'}" for k, v in versions.items()) or "unknown"],
            ["results", (Code("results.csv"), " (one row per episode), ", Code("aggregates.csv"), ", ",
                         Code("manifest.json"))]]
    return Table(["field", "value"], rows)


def report_blocks(results: ResultsDir) -> list[Block]:
    """The report as blocks; writes DIR/aggregates.csv and the figures it shows."""
    m = results.manifest()
    rows = results.report_rows()  # every block and results.csv checked; results.csv rebuilt from the blocks
    if not rows:
        raise ValueError(f"{results.root}: no finished evaluation block to report on")
    aggregates = aggregate(rows)
    write_table(results.root / "aggregates.csv", aggregates, list(aggregates[0]))
    figures = write_figures(results, rows)
    req = m["request"]
    blocks: list[Block] = [
        Heading(TITLE, 1),
        Paragraph(f"{len(rows):,} episodes: {len(req['policies'])} policies, {len(req['cells'])} cells, "
                  f"{req['episodes']} episodes per cell (seed {req['seed']}). Success is reaching the goal "
                  f"(P2P, within the evaluation radius) or every waypoint (PF) without a collision, within a "
                  f"time limit scaled to the path. Intervals are 95 % (Wilson for rates, Student t for means).")]
    blocks += [Figure(results.root / "figures" / f"{f.name}.png", f.title) for f in figures]
    for sweep in ("buildings", "pedestrians", "length", "noise"):
        blocks += sweep_section(aggregates, sweep)
    if m.get("skipped"):
        blocks.append(Heading("Cells not run"))
        blocks += [Paragraph((Code(cell), f": {why}")) for cell, why in m["skipped"].items()]
    blocks += _search_blocks(results, req.get("runs", {}))
    blocks += [Heading("Run metadata"), metadata(m)]
    return blocks


def write_report(root: str | Path) -> Path:
    """Write DIR/report.md and DIR/report.html (with figures and aggregates.csv), each whole; returns
    report.md's path."""
    results = ResultsDir(root)
    blocks = report_blocks(results)
    md, page = markdown(blocks, results.root), html_page(blocks, TITLE)
    write_whole(results.root / "report.md", md)
    write_whole(results.root / "report.html", page)
    return results.root / "report.md"
