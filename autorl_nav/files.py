"""Files users exchange, written whole and read back checked; NumPy only, imports no JAX (saved policies, deploy).

replace_file writes one file through a hidden temp file and a rename. A pair is path.npz (arrays) + path.json
(doc, sha256 of the npz, provenance), shared by saved policies (policies/saved.py) and checkpoints
(train/checkpoint.py). Pair writes are atomic: temp files, npz renamed first, json last; the previous npz is kept as
a hidden `.NAME.npz.prev` until the new json is in place, so the json on disk always has a matching npz (readers
fall back to the .prev copy after a crash between the two renames).
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import subprocess
import tempfile
from importlib import metadata
from pathlib import Path

import numpy as np

# What only a training run directory holds (train/run_dir.py writes it; eval/ refuses an --out that holds any of it)
TRAINING_RUN_FILES = ("config.json", "checkpoint.json", "checkpoint.npz", "train.csv", "eval.csv")


def pair_paths(path: str | Path) -> tuple[Path, Path, Path]:
    """(npz, json, prev-npz) paths of a pair given with or without a .npz/.json suffix."""
    p = Path(path)
    stem = p.with_suffix("") if p.suffix in (".npz", ".json") else p
    name = stem.name
    return stem.with_name(f"{name}.npz"), stem.with_name(f"{name}.json"), stem.with_name(f".{name}.npz.prev")


def provenance() -> dict:
    """Package versions (autorl_nav, jax, numpy, python) and the git revision of the package's own checkout (None
    when it is installed outside one, whatever repository the working directory is in)."""
    from autorl_nav import __version__

    try:
        jax_version = metadata.version("jax")
    except metadata.PackageNotFoundError:
        jax_version = None
    package = Path(__file__).resolve().parent  # .../autorl_nav
    try:
        out = subprocess.run(["git", "-C", str(package.parent), "rev-parse", "--show-toplevel", "HEAD"],
                             capture_output=True, text=True, timeout=10, check=True)
        top, revision = out.stdout.split()
        revision = revision if Path(top).resolve() / "autorl_nav" == package else None  # a repository around it
    except (OSError, subprocess.SubprocessError, ValueError):
        revision = None
    versions = {"autorl_nav": __version__, "jax": jax_version, "numpy": np.__version__,
                "python": platform.python_version()}
    return {"versions": versions, "git_revision": revision}


def _write_temp(folder: Path, name: str, write) -> Path:
    """A hidden temp file in folder filled by write(file), flushed to disk, mode 0644 (mkstemp makes 0600)."""
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            os.chmod(tmp, 0o644)
            write(f)
            f.flush()
            os.fsync(f.fileno())
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return Path(tmp)


def replace_file(path: str | Path, data: bytes) -> None:
    """Write data to path whole: a hidden temp file beside it, flushed to disk, then a rename."""
    path = Path(path)
    tmp = _write_temp(path.parent, path.name, lambda f: f.write(data))
    try:
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def file_sha256(path: Path) -> str | None:
    """Hex sha256 of a file's bytes (streamed), or None if it cannot be read."""
    try:
        with open(path, "rb") as f:
            return hashlib.file_digest(f, "sha256").hexdigest()
    except OSError:
        return None


def _recover(npz: Path, js: Path, prev: Path) -> None:
    """Undo a save interrupted between its two renames: put back the .prev npz if it is the one the json names."""
    if not prev.exists():
        return
    try:
        sha = json.loads(js.read_text()).get("sha256")
    except (OSError, ValueError, AttributeError):
        sha = None
    if sha is not None and file_sha256(prev) == sha:
        os.replace(prev, npz)
    else:
        prev.unlink(missing_ok=True)


def _json_text(path: Path, doc: dict) -> str:
    """doc as indented JSON, or a TypeError naming the file if it holds something JSON cannot store."""
    try:
        return json.dumps(doc, indent=2)
    except (TypeError, ValueError) as e:
        raise TypeError(f"{path}: config and meta must be JSON-serialisable dicts ({e})") from None


def write_pair(path: str | Path, arrays: dict[str, np.ndarray], doc: dict) -> Path:
    """Atomically write path.npz (arrays) and path.json (doc + sha256 of the npz + provenance); returns the npz path."""
    npz, js, prev = pair_paths(path)
    _json_text(js, doc)  # fail before writing anything
    npz.parent.mkdir(parents=True, exist_ok=True)
    _recover(npz, js, prev)
    tmps = [_write_temp(npz.parent, npz.name, lambda f: np.savez(f, **arrays))]
    try:
        text = _json_text(js, {**doc, "sha256": file_sha256(tmps[0]), **provenance()})
        tmps.append(_write_temp(npz.parent, js.name, lambda f: f.write(text.encode())))
        if npz.exists() and js.exists():  # keep the npz the current json names until the new json is in place
            try:
                os.link(npz, prev)
            except OSError:
                os.replace(npz, prev)
        os.replace(tmps[0], npz)
        os.replace(tmps[1], js)
    except BaseException:
        for tmp in tmps:
            tmp.unlink(missing_ok=True)
        if prev.exists():
            os.replace(prev, npz)
        raise
    prev.unlink(missing_ok=True)
    return npz


def read_doc(path: str | Path, error: type[ValueError], fields: tuple[str, ...]) -> dict:
    """The json sidecar of a pair, checked to be an object with these fields; raises error naming the file."""
    js = pair_paths(path)[1]
    try:
        doc = json.loads(js.read_text())
    except FileNotFoundError:
        raise error(f"{js}: file not found") from None
    except (OSError, ValueError) as e:
        raise error(f"{js}: not valid JSON ({e})") from None
    missing = [k for k in fields if not isinstance(doc, dict) or k not in doc]
    if missing:
        raise error(f"{js}: missing field(s) {missing}")
    return doc


def read_pair(path: str | Path, error: type[ValueError], fields: tuple[str, ...]) -> tuple[dict, dict[str, np.ndarray]]:
    """(json doc, npz arrays) of a pair, checking the doc's fields and the npz sha256; raises error naming the file."""
    npz, js, prev = pair_paths(path)
    doc = read_doc(path, error, fields)
    source = npz
    if file_sha256(npz) != doc["sha256"]:
        if prev.exists() and file_sha256(prev) == doc["sha256"]:  # a save was interrupted between its renames
            source = prev
        elif not npz.exists():
            raise error(f"{npz}: file not found")
        else:
            raise error(f"{npz}: sha256 does not match {js.name} (corrupt or truncated file)")
    try:
        with np.load(source, allow_pickle=False) as f:
            return doc, {k: f[k] for k in f.files}
    except Exception as e:  # zipfile/format errors of a file whose hash matched a hand-edited json
        raise error(f"{npz}: cannot be read as .npz ({e})") from None
