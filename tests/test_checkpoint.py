"""Checkpoints: bit-exact round trips of mixed pytrees and PRNG keys, atomic saves, and named errors."""

from __future__ import annotations

import json
import os
import re
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from autorl_nav.train.checkpoint import CheckpointError, load_checkpoint, read_meta, read_sidecar, save_checkpoint


class Carry(NamedTuple):
    """A scan-carry-like NamedTuple leaf container."""

    step: jax.Array
    done: jax.Array


def make_tree(seed: int = 0) -> dict:
    """A nested pytree of float32/int32/bool arrays, a list of dicts, a NamedTuple and typed PRNG keys."""
    key = jax.random.key(seed)
    k1, k2 = jax.random.split(key)
    return {
        "layers": [{"w": jax.random.normal(k1, (5, 3)), "b": jnp.arange(3, dtype=jnp.float32) + seed},
                   {"w": jax.random.normal(k2, (3, 2)), "b": jnp.full((2,), np.nan, jnp.float32)}],
        "carry": Carry(step=jnp.asarray(7 + seed, jnp.int32), done=jnp.array([True, False, seed == 0])),
        "count": np.arange(4, dtype=np.int32),
        "key": key,
        "keys": jax.random.split(key, 4),
    }


def assert_bit_equal(a, b) -> None:
    """Same structure, dtypes, shapes and bits (key leaves compared through their key data)."""
    assert jax.tree_util.tree_structure(a) == jax.tree_util.tree_structure(b)
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        assert x.dtype == y.dtype and x.shape == y.shape
        if jnp.issubdtype(x.dtype, jax.dtypes.prng_key):
            x, y = jax.random.key_data(x), jax.random.key_data(y)
        bits = lambda v: np.atleast_1d(np.asarray(v)).view(np.uint8)
        np.testing.assert_array_equal(bits(x), bits(y))


def test_round_trip_is_bit_exact(tmp_path):
    tree, meta = make_tree(), {"step": 1000, "task": "p2p", "returns": [1.5, -2.0]}
    npz = save_checkpoint(tmp_path / "ckpt", tree, meta)
    assert npz == tmp_path / "ckpt.npz" and (tmp_path / "ckpt.json").exists()
    for path in (tmp_path / "ckpt", npz, tmp_path / "ckpt.json", str(npz)):
        loaded, got_meta = load_checkpoint(path, make_tree(seed=1))
        assert_bit_equal(loaded, tree)
        assert got_meta == meta
    assert isinstance(loaded["carry"], Carry) and isinstance(loaded["layers"][0]["w"], jax.Array)
    # the restored keys are usable and give the same streams
    np.testing.assert_array_equal(jax.random.normal(loaded["keys"][2], (3,)), jax.random.normal(tree["keys"][2], (3,)))
    with np.load(npz, allow_pickle=False) as f:  # plain numeric arrays only
        assert f["['key']"].dtype == np.uint32


def test_template_of_shape_structs(tmp_path):
    tree = make_tree()
    save_checkpoint(tmp_path / "ckpt", tree, {})
    loaded, _ = load_checkpoint(tmp_path / "ckpt", jax.eval_shape(lambda: make_tree()))
    assert_bit_equal(loaded, tree)


def test_sidecar_records_provenance(tmp_path):
    save_checkpoint(tmp_path / "ckpt", make_tree(), {"note": "x"})
    assert read_meta(tmp_path / "ckpt.npz") == {"note": "x"}
    doc = read_sidecar(tmp_path / "ckpt")
    assert doc["meta"] == {"note": "x"} and len(doc["sha256"]) == 64
    assert set(doc["versions"]) == {"autorl_nav", "jax", "numpy", "python"}
    assert doc["git_revision"] is None or re.fullmatch(r"[0-9a-f]{40}", doc["git_revision"])
    assert doc["manifest"]["['layers'][0]['w']"] == {"shape": [5, 3], "dtype": "float32"}
    assert doc["manifest"]["['keys']"]["impl"] == "threefry2x32"


def test_failed_save_keeps_the_old_checkpoint(tmp_path, monkeypatch):
    old = make_tree(seed=0)
    save_checkpoint(tmp_path / "ckpt", old, {"step": 1})
    real_replace = os.replace

    def failing_replace(src, dst):
        if str(dst).endswith(".json"):
            raise OSError("disk full")
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(OSError, match="disk full"):
        save_checkpoint(tmp_path / "ckpt", make_tree(seed=1), {"step": 2})
    monkeypatch.undo()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ckpt.json", "ckpt.npz"]
    loaded, meta = load_checkpoint(tmp_path / "ckpt", old)
    assert_bit_equal(loaded, old) and meta == {"step": 1}


def test_crash_between_renames_reads_the_old_pair(tmp_path):
    """A hard crash after the npz rename leaves the old npz as .prev; readers and the next save use it."""
    old, new = make_tree(seed=0), make_tree(seed=1)
    save_checkpoint(tmp_path / "ckpt", old, {"step": 1})
    save_checkpoint(tmp_path / "other", new, {"step": 2})
    os.link(tmp_path / "ckpt.npz", tmp_path / ".ckpt.npz.prev")  # the state just after "npz renamed first"
    os.replace(tmp_path / "other.npz", tmp_path / "ckpt.npz")
    loaded, meta = load_checkpoint(tmp_path / "ckpt", old)
    assert_bit_equal(loaded, old) and meta == {"step": 1}
    save_checkpoint(tmp_path / "ckpt", new, {"step": 3})
    assert not (tmp_path / ".ckpt.npz.prev").exists()
    assert load_checkpoint(tmp_path / "ckpt", old)[1] == {"step": 3}


def test_meta_must_be_json(tmp_path):
    with pytest.raises(TypeError, match="JSON-serialisable"):
        save_checkpoint(tmp_path / "ckpt", make_tree(), {"array": np.zeros(2)})
    assert list(tmp_path.iterdir()) == []


@pytest.fixture
def saved(tmp_path):
    """A saved checkpoint: (npz path, json path)."""
    npz = save_checkpoint(tmp_path / "ckpt", make_tree(), {"step": 1})
    return npz, npz.with_suffix(".json")


def raises(path, *words):
    """pytest.raises(CheckpointError) whose message names the file and contains the words."""
    pattern = re.escape(path.name) + ".*" + ".*".join(re.escape(w) for w in words)
    return pytest.raises(CheckpointError, match=pattern)


def test_corrupt_bytes(saved):
    npz, _ = saved
    data = bytearray(npz.read_bytes())
    data[len(data) // 2] ^= 0xFF
    npz.write_bytes(bytes(data))
    with raises(npz, "sha256"):
        load_checkpoint(npz, make_tree())


def test_truncated_file(saved):
    npz, _ = saved
    npz.write_bytes(npz.read_bytes()[:100])
    with raises(npz, "truncated"):
        load_checkpoint(npz, make_tree())


def test_unreadable_npz_with_matching_hash(saved):
    npz, js = saved
    npz.write_bytes(b"not a zip file")
    doc = json.loads(js.read_text())
    doc["sha256"] = __import__("hashlib").sha256(b"not a zip file").hexdigest()
    js.write_text(json.dumps(doc))
    with raises(npz, "cannot be read"):
        load_checkpoint(npz, make_tree())


def test_missing_files(saved):
    npz, js = saved
    js.unlink()
    with raises(js, "not found"):
        load_checkpoint(npz, make_tree())
    with raises(js, "not found"):
        read_meta(npz)
    with raises(npz.with_name("nothing.json"), "not found"):
        load_checkpoint(npz.with_name("nothing"), make_tree())


def test_missing_npz(saved):
    npz, _ = saved
    npz.unlink()
    with raises(npz, "not found"):
        load_checkpoint(npz, make_tree())


def test_bad_json(saved):
    npz, js = saved
    js.write_text("{not json")
    with raises(js, "not valid JSON"):
        load_checkpoint(npz, make_tree())
    js.write_text(json.dumps({"format": "autorl-nav-checkpoint", "meta": {}}))
    with raises(js, "missing field", "manifest"):
        read_meta(npz)


def test_shape_and_dtype_mismatch_name_the_leaf(saved):
    npz, _ = saved
    wide = make_tree()
    wide["layers"][1]["w"] = jnp.zeros((3, 4))
    with raises(npz, "['layers'][1]['w']", "float32[3, 4]", "float32[3, 2]"):
        load_checkpoint(npz, wide)
    recast = make_tree()
    recast["count"] = recast["count"].astype(np.float32)
    with raises(npz, "['count']", "float32", "int32"):
        load_checkpoint(npz, recast)


def test_extra_and_missing_keys(saved):
    npz, _ = saved
    more = {**make_tree(), "opt": jnp.zeros(2)}
    with raises(npz, "missing", "['opt']"):
        load_checkpoint(npz, more)
    fewer = make_tree()
    del fewer["count"]
    with raises(npz, "extra", "['count']"):
        load_checkpoint(npz, fewer)
