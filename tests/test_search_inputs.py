"""`autorl-nav search` refuses, before any training and before it writes anything, what would lose its trials or
fail later: a storage that keeps nothing, an --out it cannot write, a missing optional dependency (Ray, psycopg,
PyTorch); it warns of a --resume with nothing to resume, and masks every storage password. Each test stops the
search before it trains (a check that fails, or a Search.run replaced), so nothing here compiles a training."""

import signal
import sys

import pytest

from autorl_nav.cli import main
from autorl_nav.search import storage
from autorl_nav.search.storage import StorageError, masked, open_storage

URL_PASSWORDS = ["secret", "p@ss", "a@b@c", "p:w", "pa/ss", "p@s:s/w?x", "@", "ends@"]


def _nothing_in(folder) -> bool:
    """True if folder is missing or empty."""
    return not folder.exists() or not any(folder.iterdir())


# --- a storage that keeps nothing -----------------------------------------------------------------------------
@pytest.mark.parametrize("url, keeps", [
    ("sqlite://", False), ("sqlite:///:memory:", False), ("sqlite+pysqlite://", False),
    ("sqlite:///file:s?mode=memory&uri=true", False), ("sqlite:///file::memory:?cache=shared", False),
    ("sqlite:///study.db", True), ("sqlite:////tmp/x/study.db", True), ("postgresql://u:p@h/db", True),
])
def test_a_storage_in_memory_is_told_from_one_that_keeps_its_trials(url, keeps):
    assert storage.keeps_trials(url) is keeps


@pytest.mark.parametrize("url", ["sqlite://", "sqlite:///:memory:"])
def test_a_storage_in_memory_is_refused_without_ephemeral_storage(tmp_path, capsys, url):
    out = tmp_path / "s"
    assert main(["search", "--storage", url, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "in memory" in err and "--ephemeral-storage" in err, err
    assert not out.exists()


def _stopped_search(monkeypatch, tmp_path, *args):
    """main(['search', *args]) with the map's world and Search.run replaced: run raises SIGTERM's handler as a
    kill would; the exit status it raised (SystemExit), with the pytest process's own SIGTERM handler restored."""
    import autorl_nav.env.world_cache
    from autorl_nav.search.autorl import Search

    monkeypatch.setattr(autorl_nav.env.world_cache, "get_world", lambda name: None)
    monkeypatch.setattr(Search, "run", lambda self, executor: signal.getsignal(signal.SIGTERM)(signal.SIGTERM, None))
    before = signal.getsignal(signal.SIGTERM)
    try:
        with pytest.raises(SystemExit) as stop:
            main(["search", "--out", str(tmp_path / "s"), *args])
    finally:
        signal.signal(signal.SIGTERM, before)
    return stop.value.code


def test_an_ephemeral_storage_runs_but_never_promises_a_resume(monkeypatch, tmp_path, capsys):
    assert _stopped_search(monkeypatch, tmp_path, "--storage", "sqlite://", "--ephemeral-storage") == 143
    err = capsys.readouterr().err
    assert "SIGTERM" in err and "--resume" not in err, err
    assert not (tmp_path / "s" / "study.db").exists()
    # the same stop with the default storage does promise it (the file keeps the trials)
    assert _stopped_search(monkeypatch, tmp_path) == 143
    assert "--resume continues it" in capsys.readouterr().err


# --- --resume with nothing stored ------------------------------------------------------------------------------
def test_resume_of_an_empty_folder_warns_that_a_new_search_starts(monkeypatch, tmp_path, capsys):
    (tmp_path / "s").mkdir()
    assert _stopped_search(monkeypatch, tmp_path, "--resume") == 143
    err = capsys.readouterr().err
    assert "autorl-nav: warning: --resume: no search stored for " in err and "; starting a new one" in err, err
    assert str(tmp_path / "s" / "study.db") in err  # names where it looked


def test_a_stored_search_is_found_by_resume(monkeypatch, tmp_path, capsys):
    """Once phase 1's study exists in the storage (here made by hand), --resume finds it and warns of nothing."""
    import optuna

    (tmp_path / "s").mkdir()
    optuna.create_study(study_name="autorl-phase1", storage=f"sqlite:///{tmp_path / 's' / 'study.db'}")
    assert _stopped_search(monkeypatch, tmp_path, "--resume") == 143
    assert "warning: --resume" not in capsys.readouterr().err


# --- an --out that cannot be written ---------------------------------------------------------------------------
def _unwritable_outs(tmp_path):
    """--out folders that even root cannot write: below a regular file, in read-only sysfs, in /proc."""
    (tmp_path / "a_file").write_text("x")
    return [tmp_path / "a_file" / "s", tmp_path / "a_file", "/sys/autorl_nav_test_out", "/proc/autorl_nav_test/s"]


def test_an_unwritable_out_is_refused_before_the_storage_is_made(tmp_path, capsys):
    for out in _unwritable_outs(tmp_path):
        db = tmp_path / "db"
        db.mkdir(exist_ok=True)
        code = main(["search", "--out", str(out), "--storage", f"sqlite:///{db / 'study.db'}"])
        err = capsys.readouterr().err
        assert code == 2 and "--out" in err and str(out) in err, (out, err)
        assert _nothing_in(db), out
        assert "Traceback" not in err


def test_an_unwritable_sqlite_folder_is_refused(tmp_path, capsys):
    out = tmp_path / "s"
    assert main(["search", "--out", str(out), "--storage", "sqlite:////sys/study.db"]) == 2
    err = capsys.readouterr().err
    assert "/sys" in err and "cannot" in err, err
    assert not out.exists()


# --- missing optional dependencies ------------------------------------------------------------------------------
@pytest.mark.parametrize("module, option, message", [
    ("ray", ["--executor", "ray"], "--executor ray needs Ray"), ("torch", ["--backend", "torch"], "PyTorch")],
    ids=["ray", "torch"])
def test_an_option_without_its_dependency_is_refused_before_the_study_is_made(monkeypatch, tmp_path, capsys, module,
                                                                              option, message):
    monkeypatch.setitem(sys.modules, module, None)  # `import module` raises ImportError, as if it were not installed
    out = tmp_path / "s"
    assert main(["search", *option, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err, err
    assert not out.exists()


def test_a_postgresql_url_without_psycopg_is_refused_before_anything_is_written(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "psycopg", None)
    out = tmp_path / "s"
    assert main(["search", "--out", str(out), "--storage", "postgresql://u:p@ss@127.0.0.1:9/db"]) == 2
    err = capsys.readouterr().err
    assert "psycopg" in err and "autorl-nav[postgres]" in err, err
    assert "p@ss" not in err and "ss@" not in err
    assert not out.exists()


# --- passwords masked ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("password", URL_PASSWORDS)
def test_masked_hides_the_whole_password_and_keeps_the_host(password):
    for scheme, host in (("postgresql", "db.example:5432/autorl"), ("postgresql+psycopg", "db.example/a?sslmode=x")):
        assert masked(f"{scheme}://user:{password}@{host}") == f"{scheme}://user:***@{host}"


@pytest.mark.parametrize("url", ["sqlite:////tmp/a@b/study.db", "postgresql://user@db/x", "postgresql://db/x",
                                 "sqlite://", "not a url"])
def test_masked_leaves_urls_without_a_password_as_they_are(url):
    assert masked(url) == url


@pytest.mark.parametrize("password", ["xq7@zv9", "ab7@cd8:ef9/gh0"])
def test_an_unreachable_postgresql_url_never_shows_part_of_its_password(password):
    """SQLAlchemy reads the host of user:p@ss@host as 'ss@host' (a raw '@' in a password): the driver's message
    then showed 'ss'. The URL reaches the driver with '@' percent-encoded, so it names the real host."""
    pytest.importorskip("psycopg")
    with pytest.raises(StorageError, match="cannot be reached") as err:
        open_storage(f"postgresql://u:{password}@127.0.0.1:9/db")
    text = str(err.value)
    assert "127.0.0.1" in text
    for piece in [password, *password.replace(":", "@").replace("/", "@").split("@")]:
        assert piece not in text.replace("u:***@", ""), (piece, text)


@pytest.mark.parametrize("password", URL_PASSWORDS + ["p%40ss"])
def test_the_driver_gets_the_password_as_written(password):
    """A raw '@' reaches SQLAlchemy as %40 (it read the host from the password's first '@' on); a password already
    percent-encoded stays as it is."""
    from urllib.parse import unquote

    from sqlalchemy.engine import make_url

    url = storage._at_encoded(f"postgresql://user:{password}@db.example:5432/autorl")
    parsed = make_url(url)
    assert (parsed.password, parsed.host, parsed.port) == (unquote(password.replace("@", "%40")), "db.example", 5432)
