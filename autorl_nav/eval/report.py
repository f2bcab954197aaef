"""`autorl-nav report DIR`: report.md and a self-contained report.html (images inlined) of an evaluation, with
every figure, the aggregate tables with 95 % intervals, the AutoRL search figures of evaluated runs, and the
run metadata."""

from __future__ import annotations

import base64
import html
import json
import math
import shutil
from pathlib import Path

from autorl_nav.eval.figures import write_figures
from autorl_nav.eval.results import ResultsDir, write_table
from autorl_nav.eval.stats import aggregate

SEARCH_FIGURES = (("search_progress", "AutoRL search: trial objectives by generation"),
                  ("best_learning_curves", "AutoRL search: learning curves of each phase's winner"))
SETTING = {"buildings": lambda a: "", "pedestrians": lambda a: f"{a['pedestrians']} pedestrians",
           "length": lambda a: f"{a['bucket']} m, {a['pedestrians']} pedestrians",
           "noise": lambda a: f"{a['noise_source']} {a['noise_level']:g}, {a['pedestrians']} pedestrians"}


def _pct(agg: dict, key: str) -> str:
    """'p [lo, hi]' of a rate in percent."""
    return f"{100 * agg[key]:.0f} [{100 * agg[key + '_lo']:.0f}, {100 * agg[key + '_hi']:.0f}]"


def _num(x: float, digits: int = 2) -> str:
    return "" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def _table(aggregates: list[dict], sweep: str) -> tuple[list[str], list[list[str]]]:
    """(header, rows) of one sweep's aggregates."""
    header = ["policy", "task", "building", "setting", "episodes", "success % [95 % CI]", "wall coll. %",
              "ped. coll. %", "timeout %", "SPL", "path [m]", "min wall gap [m]", "mean abs ω [rad/s]", "reversals"]
    rows = [[a["policy"], a["task"].upper(), a["building"], SETTING[sweep](a), str(a["episodes"]), _pct(a, "success"),
             f"{100 * a['wall_collision']:.0f}", f"{100 * a['ped_collision']:.0f}", f"{100 * a['timeout']:.0f}",
             _num(a["spl"]), _num(a["path_length_m"], 1), _num(a["min_wall_clearance_m"]),
             _num(a["mean_abs_omega"]), _num(a["reversals"], 1)]
            for a in aggregates if a["sweep"] == sweep]
    return header, rows


def _search_blocks(results: ResultsDir, runs: dict[str, str]) -> list[tuple]:
    """Blocks of each evaluated AutoRL run: its search figures (copied into DIR/figures) and winners."""
    blocks = []
    for label, run in runs.items():
        run = Path(run)
        blocks.append(("h2", f"AutoRL search behind {label}"))
        summary = run / "summary.json"
        if summary.exists():
            s = json.loads(summary.read_text())
            blocks.append(("p", f"Run `{run}`: task {s.get('task')}, map {s.get('map')}, preset {s.get('preset')}, "
                                f"{s.get('env_steps_trained', 0):,} env steps trained in {s.get('wall_s', 0) / 60:.1f} min."))
            for phase in ("phase1", "phase2"):
                w = s.get(phase) or {}
                if w:
                    blocks.append(("p", f"{phase}: winner trial {w.get('number')}, objective "
                                        f"{_num(w.get('objective'), 3)}, shaped return {_num(w.get('shaped_return'), 2)}."))
        for stem, caption in SEARCH_FIGURES:
            src = run / f"{stem}.png"
            if src.exists():
                dst = results.root / "figures" / f"search_{label}_{stem}.png"
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(src, dst)
                blocks.append(("img", dst, caption))
    return blocks


def report_blocks(results: ResultsDir) -> list[tuple]:
    """The report as blocks: ('h1' | 'h2' | 'p', text), ('img', path, caption), ('table', header, rows)."""
    m = results.manifest()
    rows = results.rows()
    if not rows:
        raise ValueError(f"{results.root}: no finished evaluation block to report on")
    aggregates = aggregate(rows)
    write_table(results.root / "aggregates.csv", aggregates, list(aggregates[0]))
    figures = write_figures(results, rows)
    req = m["request"]
    blocks = [("h1", "autorl-nav evaluation report"),
              ("p", f"{len(rows):,} episodes: {len(req['policies'])} policies, {len(req['cells'])} cells, "
                    f"{req['episodes']} episodes per cell (seed {req['seed']}). Success is reaching the goal "
                    f"(P2P, within the evaluation radius) or every waypoint (PF) without a collision, within a "
                    f"time limit scaled to the path. Intervals are 95 % (Wilson for rates, Student t for means).")]
    for f in figures:
        blocks.append(("img", results.root / "figures" / f"{f.name}.png", f.title))
    for sweep in ("buildings", "pedestrians", "length", "noise"):
        header, table = _table(aggregates, sweep)
        if table:
            blocks += [("h2", f"Sweep: {sweep}"), ("table", header, table)]
    if m.get("skipped"):
        blocks.append(("h2", "Cells not run"))
        blocks += [("p", f"`{cell}`: {why}") for cell, why in m["skipped"].items()]
    blocks += _search_blocks(results, req.get("runs", {}))
    meta = [["policies", ", ".join(f"{k} (`{v}`)" for k, v in req["policies"].items())],
            ["buildings", ", ".join(f"{k} (`{v}`)" for k, v in req.get("buildings", {}).items())],
            ["versions", ", ".join(f"{k} {v}" for k, v in m["versions"].items())],
            ["git revision", str(m.get("git_revision"))],
            ["results", "results.csv (one row per episode), aggregates.csv, manifest.json"]]
    blocks += [("h2", "Run metadata"), ("table", ["", ""], meta)]
    return blocks


def _markdown(blocks: list[tuple], root: Path) -> str:
    out = []
    for b in blocks:
        if b[0] in ("h1", "h2"):
            out.append(("# " if b[0] == "h1" else "## ") + b[1])
        elif b[0] == "p":
            out.append(b[1])
        elif b[0] == "img":
            out.append(f"![{b[2]}]({b[1].relative_to(root).as_posix()})\n\n*{b[2]}*")
        else:
            _, header, rows = b
            out.append("\n".join(["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
                                 + ["| " + " | ".join(r) + " |" for r in rows]))
    return "\n\n".join(out) + "\n"


def _html(blocks: list[tuple]) -> str:
    out = ["<!doctype html><html><head><meta charset='utf-8'><title>autorl-nav evaluation report</title><style>"
           "body{font-family:sans-serif;max-width:1100px;margin:auto;padding:1em}table{border-collapse:collapse;"
           "font-size:0.85em}td,th{border:1px solid #ccc;padding:2px 6px}img{max-width:100%}</style></head><body>"]
    for b in blocks:
        if b[0] in ("h1", "h2"):
            out.append(f"<{b[0]}>{html.escape(b[1])}</{b[0]}>")
        elif b[0] == "p":
            out.append(f"<p>{html.escape(b[1])}</p>")
        elif b[0] == "img":
            data = base64.b64encode(Path(b[1]).read_bytes()).decode()
            out.append(f"<figure><img src='data:image/png;base64,{data}' alt='{html.escape(b[2])}'>"
                       f"<figcaption>{html.escape(b[2])}</figcaption></figure>")
        else:
            _, header, rows = b
            head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
            body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows)
            out.append(f"<table><tr>{head}</tr>{body}</table>")
    return "\n".join(out + ["</body></html>"]) + "\n"


def write_report(root: str | Path) -> Path:
    """Write DIR/report.md and DIR/report.html (with figures and aggregates.csv); returns report.md's path."""
    results = ResultsDir(root)
    blocks = report_blocks(results)
    (results.root / "report.md").write_text(_markdown(blocks, results.root))
    (results.root / "report.html").write_text(_html(blocks))
    return results.root / "report.md"
