"""The paper's evaluation figures from a results table (PNG and SVG in DIR/figures).

Success rates are pooled over the episodes a panel covers (over buildings too, when a sweep ran several) and
drawn with 95 % Wilson intervals.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import NamedTuple

import numpy as np

from autorl_nav.eval.cells import NOISE_LEVELS
from autorl_nav.eval.result_rows import row_cell_id
from autorl_nav.eval.results import UNHASHED_VERSION, ResultsDir
from autorl_nav.eval.stats import wilson
from autorl_nav.plots import COLORS, episodes_in_map_coordinates, plot_trajectories, plt, save_figure
from autorl_nav.sim.maps import load_map

TASK_NAME = {"p2p": "P2P", "pf": "PF"}


class Figure(NamedTuple):
    """A written figure: its files' stem (DIR/figures/<name>.png and .svg) and what it shows."""

    name: str
    title: str


def _rate(rows: list[dict]) -> tuple[float, float, float]:
    """(success rate, low, high) of rows."""
    k = sum(r["outcome"] == "success" for r in rows)
    lo, hi = wilson(k, len(rows))
    return k / len(rows), lo, hi


def _of(rows: list[dict], sweep: str, task: str) -> list[dict]:
    """The rows of one sweep and task."""
    return [r for r in rows if r["sweep"] == sweep and r["task"] == task]


def _policies(rows: list[dict]) -> list[str]:
    return list(dict.fromkeys(r["policy"] for r in rows))


def _lines(ax, rows: list[dict], x_of, xs: list, x_labels: list[str] | None = None) -> None:
    """Success against x for each policy of rows: a line with its interval band."""
    for policy, color in zip(_policies(rows), COLORS * 3):
        pts = [(i, _rate(sel)) for i, x in enumerate(xs)
               if (sel := [r for r in rows if r["policy"] == policy and x_of(r) == x])]
        if not pts:
            continue
        i, rates = zip(*pts)
        p, lo, hi = np.array(rates).T
        pos = np.asarray(xs, float)[list(i)] if x_labels is None else np.array(i, float)
        ax.plot(pos, p, "o-", color=color, label=policy)
        ax.fill_between(pos, lo, hi, color=color, alpha=0.15)
    if x_labels is not None:
        ax.set_xticks(range(len(xs)), x_labels)
    ax.set_ylim(-0.02, 1.02)
    ax.set_ylabel("success")
    ax.grid(alpha=0.3)


def _finish(fig, title: str, name: str, out: Path, ax=None) -> Figure:
    """Title the figure (or its one axis), save out/name.png and .svg, and describe it."""
    (ax.set_title if ax is not None else fig.suptitle)(title)
    fig.tight_layout()
    save_figure(fig, out / name)
    return Figure(name, title)


def _pooled(rows: list[dict]) -> str:
    n = len({r["building"] for r in rows})
    return "" if n <= 1 else f" ({n} buildings pooled)"


def success_by_building(sel: list[dict], task: str, out: Path) -> Figure:
    """Fig. 5: success per building and method, grouped bars with intervals."""
    buildings, policies = list(dict.fromkeys(r["building"] for r in sel)), _policies(sel)
    width = 0.8 / len(policies)
    fig, ax = plt.subplots(figsize=(max(5.0, 1.6 * len(buildings) * max(1, len(policies) / 3)), 4.6))
    for j, (policy, color) in enumerate(zip(policies, COLORS * 3)):
        for i, b in enumerate(buildings):
            cell = [r for r in sel if r["policy"] == policy and r["building"] == b]
            if not cell:
                continue
            p, lo, hi = _rate(cell)
            ax.bar(i + (j - (len(policies) - 1) / 2) * width, p, width, color=color, yerr=[[p - lo], [hi - p]],
                   capsize=3, label=policy if i == 0 else None)
    ax.set_xticks(range(len(buildings)), buildings)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8, ncol=min(4, len(policies)), loc="upper center", bbox_to_anchor=(0.5, -0.1))
    title = f"{TASK_NAME[task]} success per building ({sel[0]['pedestrians']} pedestrians)"
    return _finish(fig, title, f"success_by_building_{task}", out, ax)


def success_vs_pedestrians(sel: list[dict], task: str, out: Path) -> Figure:
    """Fig. 7a: success against the number of pedestrians."""
    counts = sorted({r["pedestrians"] for r in sel})
    fig, ax = plt.subplots(figsize=(5.5, 4))
    _lines(ax, sel, lambda r: r["pedestrians"], counts)
    ax.set_xlabel("pedestrians")
    ax.legend(fontsize=8)
    title = f"{TASK_NAME[task]} success among moving obstacles{_pooled(sel)}"
    return _finish(fig, title, f"success_vs_pedestrians_{task}", out, ax)


def success_vs_length(sel: list[dict], task: str, out: Path) -> Figure:
    """Figs. 7b, 7c (PF path length) and 8 (P2P goal distance): one panel per pedestrian count."""
    buckets = sorted({r["bucket"] for r in sel}, key=lambda b: float(re.match(r"[a-z]+([\d.]+)-", b).group(1)))
    labels = [re.sub(r"^[a-z]+", "", b) + " m" for b in buckets]
    counts = sorted({r["pedestrians"] for r in sel})
    what = "goal distance" if task == "p2p" else "guidance path length"
    fig, axes = plt.subplots(1, len(counts), figsize=(5.5 * len(counts), 4), squeeze=False)
    for ax, n in zip(axes[0], counts):
        _lines(ax, [r for r in sel if r["pedestrians"] == n], lambda r: r["bucket"], buckets, labels)
        ax.set_xlabel(what)
        ax.set_title(f"{n} pedestrians")
        ax.legend(fontsize=8)
    return _finish(fig, f"{TASK_NAME[task]} success against {what}{_pooled(sel)}", f"success_vs_length_{task}", out)


def success_vs_noise(sel: list[dict], task: str, out: Path) -> Figure:
    """Fig. 9: success against each noise source, one panel per source."""
    sources = [s for s in NOISE_LEVELS if any(r["noise_source"] == s for r in sel)]
    fig, axes = plt.subplots(1, len(sources), figsize=(5 * len(sources), 4), squeeze=False)
    for ax, src in zip(axes[0], sources):
        part = [r for r in sel if r["noise_source"] == src]
        _lines(ax, part, lambda r: r["noise_level"], sorted({r["noise_level"] for r in part}))
        fields = "/".join(NOISE_LEVELS[src][0])
        ax.set_xlabel(f"{src} noise ({fields})")
        ax.legend(fontsize=8)
    title = f"{TASK_NAME[task]} success under each noise source ({sel[0]['pedestrians']} pedestrians){_pooled(sel)}"
    return _finish(fig, title, f"success_vs_noise_{task}", out)


def sample_trajectories(results: ResultsDir, sel: list[dict], task: str, out: Path) -> Figure:
    """Figs. 6 and 10: the first two policies' stored episodes in the first building, on its map, with the
    guidance path."""
    m = results.manifest()
    label, cell = sel[0]["building"], row_cell_id(sel[0])
    mine = [r for r in sel if row_cell_id(r) == cell]  # episode numbers repeat in every building and cell
    occ = load_map(m["request"]["buildings"][label])
    # stored in the simulator's map-local frame (format 1: already in map coordinates); drawn in map coordinates
    shift = np.zeros(2) if m["format_version"] == UNHASHED_VERSION else np.asarray(occ.origin[:2])
    episodes = {}
    for policy in _policies(mine)[:2]:
        stored = np.load(results.trajectory_path(policy, cell))
        outcome = {r["episode"]: r["outcome"] for r in mine if r["policy"] == policy}
        episodes[policy] = [{"poses": stored["poses"][i, : stored["lengths"][i] + 1], "path": stored[f"path_{i}"],
                             "goal": stored[f"path_{i}"][-1], "success": outcome[i] == "success"}
                            for i in range(len(stored["lengths"]))]
    guide = "guidance path" if task == "pf" else "roadmap shortest path"
    title = f"{TASK_NAME[task]} sample episodes in {label} (dotted: {guide})"
    plot_trajectories(occ.occupied, occ.resolution, occ.origin[:2], episodes_in_map_coordinates(episodes, shift),
                      out / f"trajectories_{task}", title)
    return Figure(f"trajectories_{task}", title)


SWEEP_FIGURES = (("buildings", success_by_building), ("pedestrians", success_vs_pedestrians),
                 ("length", success_vs_length), ("noise", success_vs_noise))


def write_figures(results: ResultsDir, rows: list[dict]) -> list[Figure]:
    """Every figure the rows support (each drawn from the rows of its sweep and task), in DIR/figures; returns
    those written."""
    out = results.root / "figures"
    figures = []
    for task in dict.fromkeys(r["task"] for r in rows):
        for sweep, draw in SWEEP_FIGURES:
            if sel := _of(rows, sweep, task):
                figures.append(draw(sel, task, out))
        if sel := _of(rows, "buildings", task):
            figures.append(sample_trajectories(results, sel, task, out))
    return figures
