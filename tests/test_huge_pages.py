"""Transparent huge pages for large CPU buffers: the kernel backs them with 2 MiB pages, values untouched."""

import platform
import re
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from autorl_nav.train.huge_pages import ENV_VAR, HUGE, MIN_BYTES, advise_huge_pages

THP = Path("/sys/kernel/mm/transparent_hugepage/enabled")


def _kernel() -> tuple[int, int]:
    """(major, minor) of the running Linux kernel."""
    major, minor = re.match(r"(\d+)\.(\d+)", platform.release()).groups()
    return int(major), int(minor)


needs_thp = pytest.mark.skipif(not sys.platform.startswith("linux") or not THP.exists()
                               or "[never]" in THP.read_text() or _kernel() < (6, 1),
                               reason="no transparent huge pages or no MADV_COLLAPSE (Linux 6.1) here")


def huge_kib_at(addr: int) -> int:
    """AnonHugePages [KiB] of this process's mapping that holds addr (/proc/self/smaps)."""
    inside = False
    for line in Path("/proc/self/smaps").read_text().splitlines():
        head = line.split()[0]
        if "-" in head and not head.endswith(":"):
            lo, hi = (int(x, 16) for x in head.split("-"))
            inside = lo <= addr < hi
        elif inside and head == "AnonHugePages:":
            return int(line.split()[1])
    raise AssertionError(f"no mapping holds {addr:#x}")


def big(seed: int, rows: int = 8) -> jax.Array:
    """A float32 (rows, 2^20) array of random numbers: rows × 4 MiB, written by XLA."""
    return jax.random.normal(jax.random.key(seed), (rows, 1 << 20))


@needs_thp
def test_a_large_buffer_gets_huge_pages_and_keeps_its_values(monkeypatch):
    monkeypatch.delenv(ENV_VAR, raising=False)
    x = big(0)
    before = np.asarray(x).copy()
    advised = advise_huge_pages({"x": x, "small": jnp.ones(10)})
    assert advised >= x.nbytes - 2 * HUGE
    addr = x.unsafe_buffer_pointer()
    assert huge_kib_at(addr + x.nbytes // 2) * 1024 >= advised - HUGE  # nearly all of it, bar a page's compaction
    np.testing.assert_array_equal(np.asarray(x), before)
    assert advise_huge_pages(x) == advised  # a second call is harmless


@needs_thp
def test_every_shard_of_a_split_array_is_advised(monkeypatch):
    monkeypatch.delenv(ENV_VAR, raising=False)
    devices = jax.devices()[:2]
    split = jax.device_put(big(1, rows=16), NamedSharding(Mesh(np.array(devices), ("agents",)), PartitionSpec("agents")))
    advised = advise_huge_pages(split)
    assert len(split.addressable_shards) == 2
    assert advised >= split.nbytes - 4 * HUGE


def test_small_buffers_and_keys_are_left_alone(monkeypatch):
    monkeypatch.delenv(ENV_VAR, raising=False)
    tree = {"small": jnp.zeros(MIN_BYTES // 4 - 1), "keys": jax.random.split(jax.random.key(0), 4), "n": 3}
    assert advise_huge_pages(tree) == 0


@needs_thp
def test_the_variable_turns_it_off(monkeypatch):
    monkeypatch.setenv(ENV_VAR, "0")
    assert advise_huge_pages(big(2)) == 0


def test_a_bad_setting_is_refused_naming_the_variable(monkeypatch):
    monkeypatch.setenv(ENV_VAR, "yes")
    with pytest.raises(ValueError, match=ENV_VAR):
        advise_huge_pages(big(3, rows=1))


def test_training_with_a_bad_setting_fails_before_writing_its_run_directory(monkeypatch, tmp_path, room_world):
    from autorl_nav.train import loop
    from autorl_nav.train.config import make_hparams, make_train_config, stack_hparams

    monkeypatch.setenv(ENV_VAR, "on")
    cfg = make_train_config("p2p", total_steps=100)
    with pytest.raises(ValueError, match=ENV_VAR):
        loop.train(cfg, stack_hparams([make_hparams("p2p")]), jax.random.split(jax.random.key(0), 1),
                   out_dir=tmp_path / "run", world=room_world, progress=False)
    assert not (tmp_path / "run").exists()
