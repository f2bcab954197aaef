"""Optuna storage of a search: an embedded SQLite file in the run directory by default, or any SQLAlchemy URL
(PostgreSQL, MySQL). Studies remember what they were created for, so a resume cannot mix two searches."""

from __future__ import annotations

import re
from pathlib import Path

import optuna

STORAGE_FILE = "study.db"
SCHEMES = ("sqlite", "postgresql", "mysql")


class StorageError(ValueError):
    """A storage URL cannot be used, or a study in it belongs to another search."""


def default_url(out_dir: str | Path) -> str:
    """sqlite:///<out_dir>/study.db (absolute path)."""
    return f"sqlite:///{(Path(out_dir) / STORAGE_FILE).resolve()}"


def masked(url: str) -> str:
    """The URL with any password replaced by ***."""
    return re.sub(r"(://[^:/@]+:)[^@]*@", r"\1***@", url)


def open_storage(url: str) -> optuna.storages.BaseStorage:
    """An RDB storage for url, connected and checked now; StorageError naming the URL if that fails."""
    scheme = url.split(":", 1)[0].split("+", 1)[0]
    if scheme not in SCHEMES:
        raise StorageError(f"storage URL {masked(url)!r}: unknown scheme {scheme!r}; use one of "
                           f"{', '.join(s + '://...' for s in SCHEMES)}")
    if scheme == "sqlite":
        path = Path(url.split(":///", 1)[-1])
        if not path.parent.is_dir():
            raise StorageError(f"storage URL {masked(url)!r}: folder {path.parent} does not exist")
    try:
        engine = {"pool_pre_ping": True} if scheme != "sqlite" else {"connect_args": {"timeout": 60}}
        return optuna.storages.RDBStorage(url, engine_kwargs=engine)
    except ImportError:
        raise StorageError(f"storage URL {masked(url)!r}: its database driver is not installed; for PostgreSQL: "
                           f"pip install 'autorl-nav[postgres]'") from None
    except Exception as err:  # noqa: BLE001 - SQLAlchemy raises many kinds; all mean "cannot be used"
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise StorageError(f"storage URL {masked(url)!r} cannot be reached: {first}") from None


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
