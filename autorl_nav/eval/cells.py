"""The evaluation grid: which episodes a sweep runs (paper, Section IV and Appendix C).

A cell is one building, one task and one setting of the swept variable. Every method of a task runs every cell
of its task on the same episodes (eval/scenario_sets.py draws them from the building, task and distance bucket
only, never from the policy, the pedestrian count or the noise).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

SWEEPS = ("buildings", "pedestrians", "length", "noise")
PEDESTRIAN_COUNTS = (0, 10, 20, 30, 40)  # Fig. 7a
LENGTH_PEDESTRIANS = (0, 20)  # Figs. 7b, 7c and 8 run each bucket with and without a crowd
NOISE_PEDESTRIANS = 20  # Fig. 9: one noise source at a time among 20 pedestrians
NOISE_LEVELS = {  # EnvParams fields varied alone; the other noise stays at its default
    "lidar": (("sigma_lidar",), (0.0, 0.1, 0.3, 0.5, 1.0)),  # [m]
    "localization": (("sigma_localize",), (0.0, 0.1, 0.3, 0.5, 1.0)),  # [m]
    "process": (("sigma_v", "sigma_omega"), (0.0, 0.1, 0.3, 0.5, 1.0)),  # [m/s] and [rad/s] together
}


@dataclass(frozen=True)
class Bucket:
    """Which start-goal pairs a cell draws: Euclidean distance ('euclid') or PRM path length ('path') in [lo, hi) [m]."""

    kind: str
    lo: float
    hi: float

    def __str__(self) -> str:
        hi = "inf" if math.isinf(self.hi) else f"{self.hi:g}"
        return f"{self.kind}{self.lo:g}-{hi}"


DEFAULT_BUCKET = {"p2p": Bucket("euclid", 5.0, 10.0), "pf": Bucket("euclid", 35.0, math.inf)}
LENGTH_BUCKETS = {  # Fig. 8: P2P goal distance; Figs. 7b, 7c: PF guidance path length
    "p2p": tuple(Bucket("euclid", lo, hi) for lo, hi in ((1.0, 5.0), (5.0, 10.0), (10.0, 15.0), (15.0, 20.0))),
    "pf": tuple(Bucket("path", lo, hi) for lo, hi in ((10.0, 20.0), (20.0, 40.0), (40.0, 60.0), (60.0, 80.0),
                                                      (80.0, 100.0))),
}


@dataclass(frozen=True)
class Cell:
    """One building x task x setting; `noise` is (source, level) or None for the default noise."""

    building: str  # bundled map name or ROS map YAML path
    task: str  # "p2p" or "pf"
    sweep: str
    pedestrians: int
    bucket: Bucket
    noise: tuple[str, float] | None = None

    @property
    def id(self) -> str:
        """A file-name-safe identity, unique within an evaluation."""
        noise = "" if self.noise is None else f"_{self.noise[0]}{self.noise[1]:g}"
        return f"{self.task}_{building_label(self.building)}_{self.sweep}_p{self.pedestrians}_{self.bucket}{noise}"

    def noise_overrides(self) -> dict[str, float]:
        """EnvParams overrides of this cell's noise (empty: defaults)."""
        if self.noise is None:
            return {}
        fields, _ = NOISE_LEVELS[self.noise[0]]
        return {f: self.noise[1] for f in fields}


def building_label(building: str) -> str:
    """A short, safe label of a building: the bundled name, or a YAML file's stem."""
    stem = Path(building).stem if building.endswith((".yaml", ".yml")) else building
    return re.sub(r"[^A-Za-z0-9_.-]", "_", stem)


def sweep_cells(sweep: str, task: str, buildings: list[str]) -> list[Cell]:
    """The cells of one sweep ('buildings', 'pedestrians', 'length', 'noise' or 'all') for a task."""
    if sweep == "all":
        return [c for s in SWEEPS for c in sweep_cells(s, task, buildings)]
    if sweep not in SWEEPS:
        raise ValueError(f"unknown sweep {sweep!r}: expected one of {SWEEPS + ('all',)}")
    if task not in DEFAULT_BUCKET:
        raise ValueError(f"unknown task {task!r}: expected 'p2p' or 'pf'")
    base = DEFAULT_BUCKET[task]
    cells = []
    for b in buildings:
        if sweep == "buildings":
            cells.append(Cell(b, task, sweep, 0, base))
        elif sweep == "pedestrians":
            cells += [Cell(b, task, sweep, n, base) for n in PEDESTRIAN_COUNTS]
        elif sweep == "length":
            cells += [Cell(b, task, sweep, n, k) for n in LENGTH_PEDESTRIANS for k in LENGTH_BUCKETS[task]]
        else:
            cells += [Cell(b, task, sweep, NOISE_PEDESTRIANS, base, (src, level))
                      for src, (_, levels) in NOISE_LEVELS.items() for level in levels]
    return cells
