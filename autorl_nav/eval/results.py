"""An evaluation's results directory: manifest, one CSV block per (policy, cell), the merged table.

    DIR/manifest.json                   what was asked (policies, cells, episodes, seed, the content hashes of
                                        the policies and maps), versions, git revision
    DIR/blocks/<policy>/<cell>.csv      the episodes of one policy in one cell, written whole (temp file + rename)
    DIR/blocks/<policy>/<cell>.json     written last: the block's policy and map hashes and its files' sha256
    DIR/trajectories/<policy>/<cell>.npz  the first episodes' poses, for the trajectory figures
    DIR/results.csv, DIR/aggregates.csv the merged per-episode table and its aggregates with 95 % intervals

An interrupted evaluation keeps every finished block; rerunning the same command skips them. A stored block
is reused only for the same policy file and map (same content hashes); a block of another one is refused.
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path

import numpy as np

from autorl_nav import __version__
from autorl_nav.eval.result_rows import COLUMNS, ResultsError, check_block_rows, parse_rows, table_text
from autorl_nav.files import TRAINING_RUN_FILES, file_sha256, provenance, replace_file

FORMAT, FORMAT_VERSION = "autorl-nav-evaluation", 2
UNHASHED_VERSION = 1  # blocks without content hashes: still reported, never resumed
SEARCH_DIR_FILES = ("study.db", "trials.csv", "best_policy.json")  # an AutoRL search's own directory
HASHED = (("policies", "policy", "policy"), ("buildings", "building", "map of building"))  # manifest, record, words
HASH_OF = {"policy": "policy_sha256", "building": "map_sha256"}  # a block record's hash of its policy and map


def write_whole(path: Path, data: str | bytes) -> None:
    """Write text (UTF-8) or bytes to path whole (files.replace_file), making its folder if needed."""
    path.parent.mkdir(parents=True, exist_ok=True)
    replace_file(path, data.encode() if isinstance(data, str) else data)


def write_table(path: Path, rows: list[dict], columns: tuple[str, ...] | list[str]) -> None:
    """CSV of rows (dicts) with the given columns, written whole."""
    text = table_text(rows, columns)
    write_whole(path, text)


def read_table(path: Path) -> list[dict]:
    """Rows of a results CSV with their types restored; a clear error naming the file and row if damaged."""
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise ResultsError(f"{path}: not a readable results table ({e})") from None
    return parse_rows(Path(path), text)


def check_out(root: str | os.PathLike) -> None:
    """Refuse an evaluation output that is a file, a training run or search directory, or a folder of other files;
    a new or empty directory, or an earlier evaluation's, is fine."""
    root = Path(root)
    existing = next((p for p in (root, *root.parents) if p.exists()), None)
    if existing is not None and not existing.is_dir():
        raise ResultsError(f"{root}: {existing} is a file, not a directory; --out must name a new directory or an "
                           f"earlier evaluation's")
    if existing is not None and not os.access(existing, os.W_OK | os.X_OK):
        raise ResultsError(f"{root}: {existing} is not writable; --out must name a directory this user can write")
    if not root.is_dir():
        return
    for names, what in ((TRAINING_RUN_FILES, "a training run directory"),
                        (SEARCH_DIR_FILES, "an AutoRL search directory")):
        found = [n for n in names if (root / n).exists()]
        if found:
            raise ResultsError(f"{root}: {what} ({', '.join(found)}); its evaluation would mix into it: use a "
                               f"directory of its own, e.g. --out {root / 'evaluation'}")
    if not (root / "manifest.json").exists():
        others = sorted(p.name for p in root.iterdir() if not p.name.startswith("."))
        if others:
            more = ", ..." if len(others) > 4 else ""
            raise ResultsError(f"{root}: holds other files ({', '.join(others[:4])}{more}) and no evaluation (no "
                               f"manifest.json): use a new or empty --out directory")


class ResultsDir:
    """One evaluation's directory (see the module docstring)."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)

    @property
    def manifest_path(self) -> Path:
        return self.root / "manifest.json"

    def block_path(self, policy: str, cell_id: str) -> Path:
        return self.root / "blocks" / policy / f"{cell_id}.csv"

    def record_path(self, policy: str, cell_id: str) -> Path:
        return self.root / "blocks" / policy / f"{cell_id}.json"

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
        if not isinstance(m, dict) or m.get("format") != FORMAT or \
                m.get("format_version") not in (UNHASHED_VERSION, FORMAT_VERSION):
            raise ResultsError(f"{self.manifest_path}: not an autorl-nav evaluation of format {FORMAT_VERSION}")
        if m.get("versions", {}).get("autorl_nav") != __version__:
            raise ResultsError(f"{self.root} holds results of autorl-nav {m.get('versions', {}).get('autorl_nav')}, "
                               f"this is {__version__}: evaluate into a new --out directory")
        return m

    def check_resume(self, request: dict) -> None:
        """ResultsError unless request (episodes, seed, trajectories, hashes, ...) may start here or resume the stored
        evaluation: same episodes, seed and trajectories, and no stored block computed from another policy file or
        map than the one the request names by its label."""
        check_out(self.root)
        if not self.manifest_path.exists():
            return
        m = self.manifest()
        if m["format_version"] == UNHASHED_VERSION:
            raise ResultsError(f"{self.root} was evaluated by an autorl-nav that stored no content hashes of its "
                               f"policies and maps, so its blocks cannot be matched to the files asked for now: "
                               f"evaluate into a new --out (autorl-nav report {self.root} still reads it)")
        for key in ("episodes", "seed", "trajectories"):
            if m["request"].get(key) != request.get(key):
                raise ResultsError(f"{self.root} was evaluated with {key}={m['request'].get(key)}, not "
                                   f"{request.get(key)}: resume with the same value or use a new --out")
        self._check_hashes(request.get("hashes", {}), request)

    def open(self, request: dict, skipped: dict[str, str]) -> dict:
        """Start or resume, once check_resume(request) has passed: write the manifest of request (policies, cells,
        episodes, seed, hashes {"policies": {label: sha256}, "buildings": {label: sha256}}, ...) and of the cells
        skipped ({cell id: why}), or add the new policies, cells and hashes to the stored one; returns the manifest."""
        if self.manifest_path.exists():
            m = self.manifest()
            for key in ("policies", "configs", "runs", "buildings"):
                m["request"][key] = {**m["request"].get(key, {}), **request.get(key, {})}
            hashes = m["request"].setdefault("hashes", {})
            for kind, new in request.get("hashes", {}).items():
                hashes[kind] = {**hashes.get(kind, {}), **new}
            m["request"]["cells"] = list(dict.fromkeys(m["request"]["cells"] + request["cells"]))
            m["skipped"] = {**m.get("skipped", {}), **skipped}
        else:
            m = {"format": FORMAT, "format_version": FORMAT_VERSION, **provenance(), "request": request,
                 "skipped": skipped}
        write_whole(self.manifest_path, json.dumps(m, indent=1))
        return m

    def _check_hashes(self, hashes: dict, request: dict) -> None:
        """ResultsError if a stored block's policy or map hash differs from the one asked for now under its label."""
        for kind, field, what in HASHED:
            new = hashes.get(kind, {})
            stale: dict[str, list[str]] = {}
            for path in sorted((self.root / "blocks").glob("*/*.json")):
                rec = self._record(path)
                label = (rec or {}).get(field)
                if label in new and rec.get(HASH_OF[field]) not in (None, new[label]):
                    stale.setdefault(label, []).append(path.stem)
            for label, cells in stale.items():
                source = request.get(kind, {}).get(label, label)
                undo = (f"delete {self.root / 'blocks' / label} to recompute it" if kind == "policies" else
                        f"delete the blocks of its {len(cells)} cells (e.g. {self.root / 'blocks' / '*' / cells[0]}.*) "
                        f"to recompute them")
                raise ResultsError(f"{self.root}: the {what} {label!r} ({source}) is not the one evaluated here: its "
                                   f"content hash changed since {len(cells)} stored block(s) were computed, so they "
                                   f"would be reported as the new file's results. Evaluate into a new --out, or "
                                   f"{undo}")

    @staticmethod
    def _record(path: Path) -> dict | None:
        """A block's record (its .json), or None when missing or unreadable."""
        try:
            rec = json.loads(path.read_text())
        except (OSError, ValueError):
            return None
        return rec if isinstance(rec, dict) else None

    def has_block(self, policy: str, cell_id: str, episodes: int) -> bool:
        """Whether a finished block of this many episodes is stored, its files as written (a damaged one is not)."""
        rec = self._record(self.record_path(policy, cell_id))
        return (rec is not None and rec.get("episodes") == episodes
                and file_sha256(self.block_path(policy, cell_id)) == rec.get("csv_sha256")
                and file_sha256(self.trajectory_path(policy, cell_id)) == rec.get("trajectories_sha256"))

    def write_block(self, policy: str, cell_id: str, rows: list[dict], poses: np.ndarray, lengths: np.ndarray,
                    paths: list[np.ndarray], hashes: dict | None = None) -> None:
        """Store one block and its sample trajectories (poses (k, T + 1, 3), lengths (k,), paths k x (V, 2)), then
        its record: hashes {"policy_sha256", "map_sha256"} of what it was computed from and its files' sha256."""
        path = self.trajectory_path(policy, cell_id)
        arrays = {"poses": poses, "lengths": lengths, **{f"path_{i}": p for i, p in enumerate(paths)}}
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        self.record_path(policy, cell_id).unlink(missing_ok=True)  # unfinished until the new record is in place
        write_whole(path, buf.getvalue())
        write_table(self.block_path(policy, cell_id), rows, COLUMNS)
        rec = {"policy": policy, "cell": cell_id, "building": rows[0]["building"] if rows else None,
               "episodes": len(rows), "policy_sha256": None, "map_sha256": None, **(hashes or {}),
               "csv_sha256": file_sha256(self.block_path(policy, cell_id)), "trajectories_sha256": file_sha256(path)}
        write_whole(self.record_path(policy, cell_id), json.dumps(rec, indent=1))

    def _block_rows(self, m: dict, policy: str, cell_id: str) -> list[dict]:
        """The checked rows of one stored block ([] if it is not finished); ResultsError naming a damaged file."""
        path, rec_path = self.block_path(policy, cell_id), self.record_path(policy, cell_id)
        hashed = m["format_version"] != UNHASHED_VERSION
        if not (rec_path if hashed else path).exists():
            return []  # not run yet, or interrupted before its record was written
        fix = "delete it and rerun the evaluation to recompute the block"
        rec = self._record(rec_path) if hashed else {}
        if rec is None:
            raise ResultsError(f"{rec_path}: not a readable block record (damaged file): {fix}")
        rows = read_table(path)
        check_block_rows(path, rows, policy, cell_id, m["request"]["episodes"])
        if hashed:
            for file, key in ((path, "csv_sha256"), (self.trajectory_path(policy, cell_id), "trajectories_sha256")):
                if file_sha256(file) != rec.get(key):
                    raise ResultsError(f"{file}: changed since it was written (its sha256 does not match "
                                       f"{rec_path.name}): a damaged or edited file; {fix}")
            for kind, field, _ in HASHED:
                want = m["request"].get("hashes", {}).get(kind, {}).get(rec.get(field))
                if None not in (want, rec.get(HASH_OF[field])) and want != rec[HASH_OF[field]]:
                    raise ResultsError(f"{rec_path}: computed from another {field} file than the manifest's "
                                       f"{rec.get(field)!r}: {fix}")
        return rows

    def rows(self) -> list[dict]:
        """Every stored row of the manifest's policies and cells, in manifest order (unfinished blocks skipped),
        each block checked (columns, types, known outcomes, its own policy and cell, its files' sha256)."""
        m = self.manifest()
        return [r for policy in m["request"]["policies"] for cell in m["request"]["cells"]
                for r in self._block_rows(m, policy, cell)]

    def report_rows(self) -> list[dict]:
        """rows(), after checking that results.csv holds only rows of the blocks (it may lack the latest ones);
        results.csv is then rewritten from the blocks. ResultsError naming its first foreign row."""
        rows = self.rows()
        path, text = self.root / "results.csv", table_text(rows, COLUMNS)
        if path.exists():
            try:
                stored = path.read_text()
            except (OSError, UnicodeDecodeError) as e:
                raise ResultsError(f"{path}: not a readable results table ({e})") from None
            parse_rows(path, stored)
            known = set(text.splitlines()[1:])
            for n, line in enumerate(stored.splitlines()[1:], start=1):
                if line not in known:
                    raise ResultsError(f"{path}, row {n} (line {n + 1}): not a row of any stored block (a damaged or "
                                       f"edited file); delete it and rerun autorl-nav report {self.root} to rebuild "
                                       f"it from the blocks")
            if stored == text:
                return rows
        write_whole(path, text)
        return rows
