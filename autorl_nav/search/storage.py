"""Optuna storage of a search: an embedded SQLite file in the run directory by default, or any SQLAlchemy URL
(PostgreSQL, MySQL). Studies remember what they were created for, so a resume cannot mix two searches. Everything
a storage URL needs (its folder written, its driver installed, a place that keeps the trials) is checked before
anything is created."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from urllib.parse import unquote

import optuna
from sqlalchemy.engine import make_url

STORAGE_FILE = "study.db"
SCHEMES = ("sqlite", "postgresql", "mysql")


class StorageError(ValueError):
    """A storage URL or a search's folder cannot be used, or a study in the storage belongs to another search."""


def default_url(out_dir: str | Path) -> str:
    """sqlite:///<out_dir>/study.db (absolute path)."""
    return f"sqlite:///{(Path(out_dir) / STORAGE_FILE).resolve()}"


def _userinfo(url: str) -> tuple[str, str, str] | None:
    """(scheme://, user[:password], @host...) of a server's URL, split at its last '@' (a password may hold '@',
    ':', '/', '?'; an '@' in the database name or query must be written %40); None where url has no user."""
    if "://" not in url or url.startswith("sqlite"):  # a SQLite path may hold '@'
        return None
    head, rest = url.split("://", 1)
    at = rest.rfind("@")
    return None if at < 0 else (head + "://", rest[:at], rest[at:])


def masked(url: str) -> str:
    """The URL with its whole password replaced by ***."""
    parts = _userinfo(url)
    if parts is None or ":" not in parts[1]:
        return url
    return f"{parts[0]}{parts[1].split(':', 1)[0]}:***{parts[2]}"


def _password(url: str) -> str | None:
    """The URL's password as written (None without one)."""
    parts = _userinfo(url)
    return parts[1].split(":", 1)[1] if parts and ":" in parts[1] else None


def _at_encoded(url: str) -> str:
    """url with each '@' of its user and password written %40, as SQLAlchemy reads them (a raw one made it take
    the rest of the password for the host); lossless, since a raw '@' means nothing else there."""
    parts = _userinfo(url)
    return url if parts is None else parts[0] + parts[1].replace("@", "%40") + parts[2]


def keeps_trials(url: str) -> bool:
    """False for a storage that forgets its trials when the search ends: SQLite in memory (sqlite://,
    sqlite:///:memory:, a file: URI with mode=memory)."""
    parsed = make_url(_at_encoded(url))
    if parsed.get_backend_name() != "sqlite":
        return True
    name = parsed.database or ""
    return not (name in ("", ":memory:") or name.startswith("file::memory:") or parsed.query.get("mode") == "memory")


def check_writable(folder: str | Path, what: str) -> None:
    """StorageError naming `what` and folder unless files can be written in folder, or (where it is missing) in
    its nearest existing parent, where it would be made: a probe file is created there and deleted."""
    folder = Path(folder).absolute()
    there = next(p for p in (folder, *folder.parents) if p.exists())  # the root exists
    if not there.is_dir():
        raise StorageError(f"{what} {folder}: {there} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(dir=there, prefix=".autorl_nav_probe_")
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise StorageError(f"{what} {folder}: cannot write in {there} ({err.strerror or type(err).__name__})") from None


def check_storage_url(url: str, ephemeral: bool = False) -> None:
    """StorageError naming the URL (password masked) if a search could not store its trials there: an unknown
    scheme, a SQLite folder that is missing or cannot be written, a database driver that is not installed, or a
    storage in memory (unless `ephemeral`: meant to be lost, never resumed). Connects to nothing, creates nothing."""
    scheme = url.split(":", 1)[0].split("+", 1)[0]
    if scheme not in SCHEMES:
        raise StorageError(f"storage URL {masked(url)!r}: unknown scheme {scheme!r}; use one of "
                           f"{', '.join(s + '://...' for s in SCHEMES)}")
    try:
        parsed = make_url(_at_encoded(url))
    except Exception as err:  # noqa: BLE001 - SQLAlchemy's ArgumentError, ValueError for a bad port
        raise StorageError(f"storage URL {masked(url)!r} cannot be read: {_hidden(str(err), url)}") from None
    if not keeps_trials(url) and not ephemeral:
        raise StorageError(f"storage URL {masked(url)!r} keeps the study in memory: its trials would be lost when "
                           f"the search ends and no --resume could continue it; give a file (sqlite:///PATH/study.db)"
                           f", or pass --ephemeral-storage if that is meant")
    if scheme == "sqlite" and keeps_trials(url):
        path = Path(parsed.database)
        if not path.parent.is_dir():
            raise StorageError(f"storage URL {masked(url)!r}: folder {path.parent} does not exist")
        check_writable(path.parent, f"storage URL {masked(url)!r}: folder")
    try:
        dialect = parsed.get_dialect()
    except Exception:  # noqa: BLE001 - NoSuchModuleError: no such SQLAlchemy driver
        raise StorageError(f"storage URL {masked(url)!r}: unknown database driver {parsed.drivername!r}") from None
    try:
        dialect.import_dbapi()
    except ImportError as err:
        hint = " (pip install 'autorl-nav[postgres]': psycopg 3)" if scheme == "postgresql" else ""
        raise StorageError(f"storage URL {masked(url)!r}: its database driver{' ' + err.name if err.name else ''} "
                           f"is not installed{hint}") from None


def _hidden(text: str, url: str) -> str:
    """text with the URL's password (as written and as read) replaced by ***."""
    secret = _password(url)
    if secret and len(secret) >= 3:  # shorter: hiding it would garble the message and protect nothing
        for form in {secret, secret.replace("@", "%40"), unquote(secret)}:
            text = text.replace(form, "***")
    return text


def open_storage(url: str, ephemeral: bool = False) -> optuna.storages.BaseStorage:
    """An RDB storage for url, checked (check_storage_url) and connected now; StorageError naming the URL if that
    fails."""
    check_storage_url(url, ephemeral)
    scheme = url.split(":", 1)[0].split("+", 1)[0]
    try:
        engine = {"pool_pre_ping": True} if scheme != "sqlite" else {"connect_args": {"timeout": 60}}
        return optuna.storages.RDBStorage(_at_encoded(url), engine_kwargs=engine)
    except ImportError:
        raise StorageError(f"storage URL {masked(url)!r}: its database driver is not installed; for PostgreSQL: "
                           f"pip install 'autorl-nav[postgres]'") from None
    except Exception as err:  # noqa: BLE001 - SQLAlchemy raises many kinds; all mean "cannot be used"
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise StorageError(f"storage URL {masked(url)!r} cannot be reached: {_hidden(first, url)}") from None


def stores_study(storage: optuna.storages.BaseStorage, name: str) -> bool:
    """Whether the storage holds a study called name."""
    return name in {s.study_name for s in optuna.get_all_study_summaries(storage)}


def open_study(storage, name: str, identity: dict, resume: bool, direction: str = "maximize",
               ignored: dict[str, tuple[str, ...]] | None = None) -> optuna.Study:
    """Create study `name`, or with resume load it; StorageError if it exists without resume or was made for
    another search (its stored identity: task, map, preset, spaces, seed). `ignored` {key: sub-keys}: fields an older
    version stored inside identity[key] that no longer tell two searches apart."""
    existing = {s.study_name: s for s in optuna.get_all_study_summaries(storage)}
    if name in existing:
        if not resume:
            raise StorageError(f"study {name!r} already exists in the storage; pass --resume to continue it, or a "
                               f"new --out / --study name")
        stored = existing[name].user_attrs.get("identity")
        for key, subkeys in (ignored or {}).items():
            if isinstance((stored or {}).get(key), dict):
                stored = {**stored, key: {k: v for k, v in stored[key].items() if k not in subkeys}}
        if stored != identity:
            diff = sorted(k for k in set(identity) | set(stored or {}) if (stored or {}).get(k) != identity.get(k))
            raise StorageError(f"study {name!r} was created for another search (differs in {diff}); "
                               f"stored task/map/preset: {[(stored or {}).get(k) for k in ('task', 'map', 'preset')]}")
        return optuna.load_study(study_name=name, storage=storage)
    study = optuna.create_study(study_name=name, storage=storage, direction=direction)
    study.set_user_attr("identity", identity)
    return study
