"""Figures from result data (matplotlib, PNG and SVG); imports nothing from training."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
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
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    paths = [out.with_suffix(".png"), out.with_suffix(".svg")]
    for p in paths:
        fig.savefig(p, dpi=110)
    plt.close(fig)
    return paths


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
    out = Path(out)
    paths = [out.with_suffix(".png"), out.with_suffix(".svg")]
    for p in paths:
        fig.savefig(p, dpi=110)
    plt.close(fig)
    return paths
