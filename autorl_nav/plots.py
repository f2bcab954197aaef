"""Figures from result files and arrays (matplotlib on the Agg backend, PNG and SVG) for training, search,
evaluation and the demo; imports NumPy and matplotlib only, nothing of the package."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (public: pyplot on the Agg backend, for figures drawn elsewhere)
from matplotlib.ticker import MaxNLocator  # noqa: E402
import numpy as np  # noqa: E402

COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def plot_trajectories(occupied: np.ndarray, resolution: float, origin: tuple[float, float], episodes: dict[str, list[dict]],
                      out: Path, title: str = "") -> list[Path]:
    """Trajectories over the map; episodes: policy -> [{"poses": (T, 3), "goal": (2,), "path": (K, 2) | None,
    "success": bool}]. Writes out.png and out.svg; returns their paths."""
    h, w = occupied.shape
    extent = (origin[0], origin[0] + w * resolution, origin[1], origin[1] + h * resolution)
    fig, ax = plt.subplots(figsize=(10, 10 * h / w + 0.8))
    ax.imshow(np.where(occupied, 0.15, 1.0), cmap="gray", vmin=0, vmax=1, origin="lower", extent=extent,
              interpolation="nearest")
    for (name, eps), color in zip(episodes.items(), COLORS):
        n_ok = sum(bool(e["success"]) for e in eps)
        for i, e in enumerate(eps):
            p = np.asarray(e["poses"])
            ax.plot(p[:, 0], p[:, 1], color=color, lw=1.4, alpha=0.85, label=f"{name} ({n_ok}/{len(eps)} reached)" if i == 0 else None)
            ax.plot(*p[0, :2], "o", color=color, ms=4)
            ax.plot(*p[-1, :2], "x" if not e["success"] else "s", color=color, ms=6)
            if e.get("path") is not None:
                ax.plot(*np.asarray(e["path"]).T, ":", color="tab:purple", lw=1)
            ax.plot(*np.asarray(e["goal"]), "*", color="black", ms=9)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or "trajectories (o start, * goal, s reached, x failed)")
    ax.legend(loc="upper right", fontsize=9)
    ax.set_aspect("equal")
    fig.tight_layout()
    return save_figure(fig, out)


def map_coordinates(xy, shift) -> np.ndarray:
    """(..., 2 or 3) map-local points or poses [m] in map coordinates, float64: shift (2,) [m], the map's origin
    (x, y), added to x and y (a heading is kept)."""
    out = np.array(xy, np.float64)
    out[..., :2] += shift
    return out


def episodes_in_map_coordinates(episodes: dict[str, list[dict]], shift) -> dict[str, list[dict]]:
    """plot_trajectories' episodes with their map-local poses, goal and path (None kept) in map coordinates: shift
    (2,) [m], the map's origin (x, y), added to each."""
    def moved(e: dict) -> dict:
        return {**e, **{k: map_coordinates(e[k], shift) for k in ("poses", "goal", "path") if e.get(k) is not None}}

    return {name: [moved(e) for e in eps] for name, eps in episodes.items()}


def plot_learning_curves(eval_csv: Path, out: Path, metrics: tuple[str, ...] = ("objective", "shaped_return")) -> list[Path]:
    """Per-agent learning curves (thin) and their mean (thick) against env steps, one panel per metric,
    from a training run's eval.csv. Writes out.png and out.svg."""
    import csv

    rows = list(csv.DictReader(Path(eval_csv).open()))
    agents = sorted({int(r["agent"]) for r in rows})
    fig, axes = plt.subplots(1, len(metrics), figsize=(5.5 * len(metrics), 4))
    for ax, metric in zip(np.atleast_1d(axes), metrics):
        curves = []
        for a in agents:
            pts = sorted((int(r["env_steps"]), float(r[metric])) for r in rows if int(r["agent"]) == a)
            x, y = np.array(pts).T
            ax.plot(x, y, lw=0.8, alpha=0.5, color="tab:blue")
            curves.append(y)
        n = min(len(c) for c in curves)
        ax.plot(x[:n], np.mean([c[:n] for c in curves], 0), lw=2.2, color="tab:blue", label=f"mean of {len(agents)}")
        ax.set_xlabel("env steps per agent")
        ax.set_ylabel(metric.replace("_", " "))
        ax.grid(alpha=0.3)
        ax.legend()
    fig.suptitle("held-out evaluation")
    fig.tight_layout()
    return save_figure(fig, out)


def save_figure(fig, out: Path) -> list[Path]:
    """Save a figure as out.png and out.svg and close it."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    paths = [out.with_suffix(".png"), out.with_suffix(".svg")]
    for p in paths:
        fig.savefig(p, dpi=110)
    plt.close(fig)
    return paths


def _num(text: str) -> float:
    """A CSV cell as a float (NaN when empty)."""
    return float(text) if text not in ("", "None") else float("nan")


def plot_search(trials_csv: Path, out: Path, phase_labels: dict[int, str]) -> list[Path]:
    """The paper's Fig. 4: each phase's objective against trial number (completed trials as dots with their
    standard error, pruned ones as grey triangles, failed ones as crosses at the bottom, the best so far as a step
    line; trials judged over several seeds as diamonds at their mean, the winner a star). Writes out.png/.svg."""
    import csv

    rows = list(csv.DictReader(Path(trials_csv).open()))
    phases = sorted({int(r["phase"]) for r in rows})
    fig, axes = plt.subplots(1, max(len(phases), 1), figsize=(6 * max(len(phases), 1), 4), squeeze=False)
    for ax, phase in zip(axes[0], phases):
        mine = sorted((r for r in rows if int(r["phase"]) == phase), key=lambda r: int(r["number"]))
        done = [r for r in mine if r["state"] == "COMPLETE"]
        x = np.array([int(r["number"]) for r in done])
        y = np.array([_num(r["value"]) for r in done])
        se = np.array([_num(r["objective_se"]) if phase_labels[phase].startswith("true") else 0.0 for r in done])
        ax.errorbar(x, y, yerr=se, fmt="o", ms=4, color="tab:blue", alpha=0.8, label="trial")
        if len(y):
            ax.step(x, np.maximum.accumulate(y), where="post", color="tab:orange", lw=2, label="best so far")
        key = "objective" if phase_labels[phase].startswith("true") else "shaped_return"
        rung_value = lambda r: _num(r["value"] if r["state"] == "COMPLETE" else r[key])  # a pruned trial: its rung's
        seeded = [r for r in mine if r["seeded"] and r["state"] in ("COMPLETE", "PRUNED")]
        if seeded:
            ax.plot([int(r["number"]) for r in seeded], [rung_value(r) for r in seeded], "s", color="tab:green",
                    ms=8, label="hand-tuned")
        pruned = [r for r in mine if r["state"] == "PRUNED"]
        if pruned:
            ax.plot([int(r["number"]) for r in pruned], [rung_value(r) for r in pruned], "v", color="tab:gray",
                    ms=5, label="pruned (its rung's value)")
        _plot_judged(ax, mine, phase_labels[phase].startswith("true"))
        failed = [int(r["number"]) for r in mine if r["state"] == "FAIL"]
        if failed:
            ax.plot(failed, [np.nanmin(y) if len(y) else 0] * len(failed), "x", color="tab:red", label="failed")
        ax.set_xlabel("trial")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_ylabel(phase_labels[phase])
        ax.set_title(f"phase {phase}: {'reward' if phase == 1 else 'network'} shaping")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, out)


def _plot_judged(ax, rows: list[dict], true_objective: bool) -> None:
    """The judged trials of one phase at their mean over training seeds (objective with its standard error)."""
    judged = [r for r in rows if r.get("reeval_seeds") not in (None, "", "None")]
    if not judged:
        return
    key = "reeval_objective" if true_objective else "reeval_shaped_return"
    se = lambda r: _num(r["reeval_objective_se"]) if true_objective else 0.0
    seeds = int(float(judged[0]["reeval_seeds"]))
    how = "re-evaluated on fresh episodes" if seeds == 1 else f"judged: mean over {seeds} training seeds"
    for r in judged:
        win = r.get("winner") == "True"
        ax.errorbar([int(r["number"])], [_num(r[key])], yerr=[se(r)], fmt="*" if win else "D", ms=13 if win else 6,
                    color="tab:red", mfc="tab:red" if win else "none", zorder=5, label="winner" if win else None)
    ax.plot([], [], "D", color="tab:red", mfc="none", ms=6, label=how)


def plot_best_curves(curves_json: Path, out: Path, metrics: tuple[str, ...] = ("objective", "shaped_return")) -> list[Path]:
    """Learning curves (held-out evaluations against env steps) of each phase's winner (or best trial so far),
    from best_curves.json. Writes out.png/.svg."""
    import json

    data = json.loads(Path(curves_json).read_text())
    fig, axes = plt.subplots(1, len(metrics), figsize=(5.5 * len(metrics), 4), squeeze=False)
    for ax, metric in zip(axes[0], metrics):
        for (phase, d), color in zip(sorted(data.items()), COLORS):
            ax.plot(d["eval_steps"], d["curve"].get(metric, []), "o-", color=color,
                    label=f"phase {phase} {'winner' if d.get('winner') else 'best so far'} (trial {d['number']})")
        ax.set_xlabel("env steps")
        ax.set_ylabel(metric.replace("_", " "))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("each phase's winner (or best trial so far), held-out evaluation")
    fig.tight_layout()
    return save_figure(fig, out)
