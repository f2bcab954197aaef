"""What P2P policies collide with in buildings they never trained in: one JSON line per policy and building, and a
figure of the first collisions.

Each collision of the evaluation's building cell (autorl-nav evaluate's episodes, 0 pedestrians) is classified by the
obstacle piece it hit (the 8-connected occupied cells nearest to the robot's last pose: a speck under 0.01 m^2, a
small piece under 0.1 m^2, or a wall), by whether the robot was reversing, whether the piece lay behind the lidar's
field of view, and in how many of the last 5 steps one of the lidar's beams hit it first:

    python bench/collisions.py --policies p2p ddpg-hand --episodes 100 --tag _pretrained

Lines go to bench/out/collisions.jsonl, the figure to bench/out/collisions<tag>.png (first 6 collisions per
building of the first policy, 4 x 4 m around the robot).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy import ndimage

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autorl_nav.eval.cells import DEFAULT_BUCKET, Cell  # noqa: E402
from autorl_nav.eval.episodes import REVERSAL_SPEED  # noqa: E402
from autorl_nav.eval.evaluate import Evaluation, resolve  # noqa: E402
from autorl_nav.sim.beams import beam_angles  # noqa: E402
from autorl_nav.sim.maps import OccupancyMap, load_map  # noqa: E402

BUILDINGS = ("willow_garage", "radish_intel", "utexas_gdc_1", "radish_aces")
SPECK_M2, SMALL_M2 = 0.01, 0.1  # piece classes [m^2]
LOOKBACK = 5  # steps before the collision in which the piece's visibility is counted
OUT = Path(__file__).resolve().parent / "out"


class Pieces:
    """A map's obstacle pieces: labels (H, W), sizes [cells], and the nearest obstacle cell of every cell; points in
    map-local coordinates (the grid's lower-left corner at (0, 0), as the simulator's poses are)."""

    def __init__(self, m: OccupancyMap):
        self.m = m
        self.labels, _ = ndimage.label(m.occupied, structure=np.ones((3, 3)))
        self.sizes = np.bincount(self.labels.ravel())
        _, self.nearest = ndimage.distance_transform_edt(~m.occupied, return_indices=True)

    def cell(self, xy) -> tuple[int, int]:
        """(iy, ix) of a point [m], clipped into the map."""
        h, w = self.m.shape
        return (min(max(int(xy[1] / self.m.resolution), 0), h - 1), min(max(int(xy[0] / self.m.resolution), 0), w - 1))

    def nearest_piece(self, xy) -> tuple[int, np.ndarray]:
        """(label, centre [m]) of the obstacle cell nearest to point xy."""
        iy, ix = self.cell(xy)
        ny, nx = self.nearest[0][iy, ix], self.nearest[1][iy, ix]
        return int(self.labels[ny, nx]), (np.array([nx, ny]) + 0.5) * self.m.resolution

    def first_hits(self, pose, n_beams: int, fov: float, max_range: float) -> set[int]:
        """Labels of the pieces the lidar's beams hit first from pose (x, y, theta), by a fine ray march."""
        x, y, th = pose
        angles = th + beam_angles(n_beams, fov)
        r = np.arange(0.0, max_range, self.m.resolution / 4)
        jx = ((x + np.cos(angles)[:, None] * r) / self.m.resolution).astype(int)
        jy = ((y + np.sin(angles)[:, None] * r) / self.m.resolution).astype(int)
        inside = (jx >= 0) & (jy >= 0) & (jx < self.m.shape[1]) & (jy < self.m.shape[0])
        hit = np.zeros_like(inside)
        hit[inside] = self.m.occupied[jy[inside], jx[inside]]
        return {int(self.labels[jy[b, f], jx[b, f]]) for b, f in enumerate(hit.argmax(1)) if hit[b].any()}


def classify(pieces: Pieces, traj, cfg) -> list[dict]:
    """One dict per collision episode of a trajectory batch."""
    res2 = pieces.m.resolution ** 2
    poses, actions, lengths = np.asarray(traj.poses), np.asarray(traj.actions), np.asarray(traj.length)
    out = []
    for i in np.flatnonzero(np.asarray(traj.collision).any(-1)):
        t = int(lengths[i]) - 1  # the colliding step, from poses[i, t]
        pose = poses[i, t]
        label, centre = pieces.nearest_piece(pose[:2])
        area = pieces.sizes[label] * res2
        bearing = (math.atan2(centre[1] - pose[1], centre[0] - pose[0]) - pose[2] + math.pi) % (2 * math.pi) - math.pi
        seen = sum(label in pieces.first_hits(poses[i, s], cfg.n_beams, cfg.fov, cfg.max_range)
                   for s in range(max(0, t - LOOKBACK + 1), t + 1))
        out.append({"episode": int(i), "step": t,
                    "piece": "speck" if area < SPECK_M2 else "small" if area < SMALL_M2 else "wall",
                    "reversing": bool(actions[i, t, 0] < -REVERSAL_SPEED), "behind": abs(bearing) > cfg.fov / 2,
                    "seen_steps": int(seen), "v": float(actions[i, t, 0]), "pose": pose.tolist()})
    return out


def summary(hits: list[dict], episodes: int) -> dict:
    """Counts of a building's collisions by class."""
    count = lambda f: sum(1 for h in hits if f(h))
    return {"episodes": episodes, "collisions": len(hits), "speck": count(lambda h: h["piece"] == "speck"),
            "small": count(lambda h: h["piece"] == "small"), "wall": count(lambda h: h["piece"] == "wall"),
            "reversing": count(lambda h: h["reversing"]), "behind_the_lidar": count(lambda h: h["behind"]),
            f"seen_in_all_last_{LOOKBACK}": count(lambda h: h["seen_steps"] == LOOKBACK),
            "median_v": round(float(np.median([h["v"] for h in hits])), 2) if hits else None}


def figure(panels: list[tuple[str, Pieces, np.ndarray, int]], path: Path) -> None:
    """A 4 x 4 m view around each collision: the map, the trajectory and the robot's disc."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = sorted({b for b, *_ in panels}, key=[b for b, *_ in panels].index)
    cols = max(sum(1 for p in panels if p[0] == b) for b in rows)
    fig, axes = plt.subplots(len(rows), cols, figsize=(2.6 * cols, 2.7 * len(rows)), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for r, b in enumerate(rows):
        for ax, (_, pieces, poses, t) in zip(axes[r], [p for p in panels if p[0] == b]):
            m = pieces.m
            ax.imshow(m.occupied, origin="lower", cmap="Greys", interpolation="nearest",
                      extent=(0.0, m.width_m, 0.0, m.height_m))
            ax.plot(poses[: t + 2, 0], poses[: t + 2, 1], color="tab:blue", lw=1)
            ax.add_patch(plt.Circle(poses[t, :2], 0.15, fill=False, color="tab:red"))
            ax.set_xlim(poses[t, 0] - 2, poses[t, 0] + 2)
            ax.set_ylim(poses[t, 1] - 2, poses[t, 1] + 2)
            ax.set_title(b, fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policies", nargs="+", default=["p2p"], help="P2P registry names or saved policy files")
    ap.add_argument("--buildings", nargs="+", default=list(BUILDINGS))
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--tag", default="", help="suffix of the figure's name")
    ap.add_argument("--smoke", action="store_true", help="4 episodes in radish_intel, nothing written to bench/out")
    args = ap.parse_args()
    if args.smoke:
        args.buildings, args.episodes = ["radish_intel"], 4
    entrants = [resolve(p) for p in args.policies]
    if bad := [e.spec for e in entrants if e.cfg.task != "p2p"]:
        raise SystemExit(f"not P2P policies: {bad}")
    evaluation = Evaluation(entrants, [], args.episodes, tempfile.mkdtemp())  # run_block alone writes nothing
    panels, lines = [], []
    for b in args.buildings:
        pieces = Pieces(load_map(b))
        cell = Cell(b, "p2p", "buildings", 0, DEFAULT_BUCKET["p2p"])
        for k, e in enumerate(entrants):
            rows, traj, _ = evaluation.run_block(e, cell)
            hits = classify(pieces, traj, e.cfg)
            success = float(np.mean([r["outcome"] == "success" for r in rows]))
            lines.append({"policy": e.spec, "building": b, "success": success, **summary(hits, args.episodes),
                          "date": time.strftime("%Y-%m-%d")})
            print(json.dumps(lines[-1]))
            if k == 0:
                poses = np.asarray(traj.poses)
                panels += [(b, pieces, poses[h["episode"]], h["step"]) for h in hits[:6]]
    if args.smoke:
        return 0
    with (OUT / "collisions.jsonl").open("a") as f:
        f.writelines(json.dumps(line) + "\n" for line in lines)
    figure(panels, OUT / f"collisions{args.tag}.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
