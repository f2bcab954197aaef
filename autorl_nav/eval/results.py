"""An evaluation's results directory: manifest, one CSV block per (policy, cell), the merged table.

    DIR/manifest.json                   what was asked (policies, cells, episodes, seed), versions, git revision
    DIR/blocks/<policy>/<cell>.csv      the episodes of one policy in one cell, written whole (temp file + rename)
    DIR/trajectories/<policy>/<cell>.npz  the first episodes' poses, for the trajectory figures
    DIR/results.csv, DIR/aggregates.csv the merged per-episode table and its aggregates with 95 % intervals

An interrupted evaluation keeps every finished block; rerunning the same command skips them.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path

import numpy as np

from autorl_nav import __version__
from autorl_nav.policies.saved import provenance

FORMAT, FORMAT_VERSION = "autorl-nav-evaluation", 1
TEXT = ("policy", "task", "building", "sweep", "bucket", "noise_source", "outcome")
INTS = ("pedestrians", "episode", "limit_steps", "reversals")
COLUMNS = ("policy", "task", "building", "sweep", "pedestrians", "bucket", "noise_source", "noise_level", "episode",
           "reference_m", "limit_steps", "outcome", "objective", "path_length_m", "time_s", "spl",
           "min_wall_clearance_m", "min_ped_clearance_m", "mean_abs_omega", "reversals")


class ResultsError(ValueError):
    """A results directory that cannot be used as asked."""


def _replace(path: Path, write) -> None:
    """Write a file whole: write(tmp) then rename over path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    write(tmp)
    os.replace(tmp, path)


def write_table(path: Path, rows: list[dict], columns: tuple[str, ...] | list[str]) -> None:
    """CSV of rows (dicts) with the given columns, written whole."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns), extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    _replace(path, lambda tmp: tmp.write_text(buf.getvalue()))


def _typed(column: str, text: str):
    """A CSV cell back as str, int or float (empty: NaN)."""
    if column in TEXT:
        return text
    if column in INTS:
        return int(text)
    return float(text) if text not in ("", "nan") else math.nan


def read_table(path: Path) -> list[dict]:
    """Rows of a results CSV with their types restored; a clear error for a damaged file."""
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
        return [{k: _typed(k, v) for k, v in r.items()} for r in rows]
    except (OSError, ValueError, TypeError, csv.Error) as e:
        raise ResultsError(f"{path}: not a readable results table ({e})") from None


class ResultsDir:
    """One evaluation's directory (see the module docstring)."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)

    @property
    def manifest_path(self) -> Path:
        return self.root / "manifest.json"

    def block_path(self, policy: str, cell_id: str) -> Path:
        return self.root / "blocks" / policy / f"{cell_id}.csv"

    def trajectory_path(self, policy: str, cell_id: str) -> Path:
        return self.root / "trajectories" / policy / f"{cell_id}.npz"

    def manifest(self) -> dict:
        """The stored manifest; ResultsError if missing, damaged or from another version."""
        try:
            m = json.loads(self.manifest_path.read_text())
        except FileNotFoundError:
            raise ResultsError(f"{self.root}: no evaluation here (no manifest.json); run autorl-nav evaluate "
                               f"--out {self.root} first") from None
        except (OSError, ValueError) as e:
            raise ResultsError(f"{self.manifest_path}: unreadable manifest ({e})") from None
        if m.get("format") != FORMAT or m.get("format_version") != FORMAT_VERSION:
            raise ResultsError(f"{self.manifest_path}: not an autorl-nav evaluation of format {FORMAT_VERSION}")
        if m.get("versions", {}).get("autorl_nav") != __version__:
            raise ResultsError(f"{self.root} holds results of autorl-nav {m.get('versions', {}).get('autorl_nav')}, "
                               f"this is {__version__}: evaluate into a new --out directory")
        return m

    def open(self, request: dict, skipped: dict[str, str]) -> dict:
        """Start or resume: write the manifest of request (policies, cells, episodes, seed, ...) and of the cells
        skipped ({cell id: why}), or check that a stored one asked for the same episodes and seed and add the new
        policies and cells to it; returns the manifest."""
        if self.manifest_path.exists():
            m = self.manifest()
            for key in ("episodes", "seed", "trajectories"):
                if m["request"].get(key) != request.get(key):
                    raise ResultsError(f"{self.root} was evaluated with {key}={m['request'].get(key)}, not "
                                       f"{request.get(key)}: resume with the same value or use a new --out")
            for key in ("policies", "configs", "runs", "buildings"):
                m["request"][key] = {**m["request"].get(key, {}), **request.get(key, {})}
            m["request"]["cells"] = list(dict.fromkeys(m["request"]["cells"] + request["cells"]))
            m["skipped"] = {**m.get("skipped", {}), **skipped}
        else:
            m = {"format": FORMAT, "format_version": FORMAT_VERSION, **provenance(), "request": request,
                 "skipped": skipped}
        _replace(self.manifest_path, lambda tmp: tmp.write_text(json.dumps(m, indent=1)))
        return m

    def has_block(self, policy: str, cell_id: str, episodes: int) -> bool:
        """Whether a finished block of this many episodes is stored (a damaged one is not)."""
        path = self.block_path(policy, cell_id)
        if not path.exists():
            return False
        try:
            return len(read_table(path)) == episodes
        except ResultsError:
            return False

    def write_block(self, policy: str, cell_id: str, rows: list[dict], poses: np.ndarray, lengths: np.ndarray,
                    paths: list[np.ndarray]) -> None:
        """Store one block and its sample trajectories (poses (k, T + 1, 3), lengths (k,), paths k x (V, 2))."""
        path = self.trajectory_path(policy, cell_id)
        arrays = {"poses": poses, "lengths": lengths, **{f"path_{i}": p for i, p in enumerate(paths)}}
        def save(tmp: Path) -> None:
            with open(tmp, "wb") as f:
                np.savez_compressed(f, **arrays)

        _replace(path, save)
        write_table(self.block_path(policy, cell_id), rows, COLUMNS)

    def rows(self) -> list[dict]:
        """Every stored row of the manifest's policies and cells, in manifest order (missing blocks skipped)."""
        m = self.manifest()
        out = []
        for policy in m["request"]["policies"]:
            for cell in m["request"]["cells"]:
                if self.block_path(policy, cell).exists():
                    out += read_table(self.block_path(policy, cell))
        return out
