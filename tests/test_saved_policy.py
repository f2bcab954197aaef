"""Saved policies: NumPy actor parity with the JAX actor, no JAX import, and named errors for bad files."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

from autorl_nav.env.config import EnvConfig
from autorl_nav.policies.networks import actor_apply, init_actor, obs_scale, to_env_action
from autorl_nav.policies.saved import NumpyActor, PolicyFileError, load_policy, save_policy

LOW, HIGH = np.array([-0.2, -1.0], np.float32), np.array([1.0, 1.0], np.float32)


def random_actor(key, obs_dim: int = 198, widths=(50, 20, 10)) -> list:
    """Actor layers with O(1) weights everywhere (so the tanh head is exercised away from 0)."""
    layers = init_actor(key, obs_dim, widths)
    keys = jax.random.split(key, len(layers))
    return [{"w": lay["w"] * 0 + jax.random.normal(k, lay["w"].shape) / np.sqrt(lay["w"].shape[0]),
             "b": lay["b"] * 0 + 0.1 * jax.random.normal(jax.random.fold_in(k, 1), lay["b"].shape)}
            for lay, k in zip(layers, keys)]


@pytest.fixture
def saved(tmp_path):
    """(npz path, layers, scale, cfg) of a saved P2P actor of the paper's widths (obs_dim 198)."""
    cfg = EnvConfig()
    assert cfg.obs_dim == 198
    layers, scale = random_actor(jax.random.key(0)), obs_scale(cfg)
    npz = save_policy(tmp_path / "policy", layers, scale, LOW, HIGH, cfg, meta={"step": 400_000})
    return npz, layers, scale, cfg


def test_numpy_actor_matches_jax_actor(saved):
    npz, layers, scale, cfg = saved
    actor = load_policy(npz)
    assert isinstance(actor, NumpyActor) and actor.obs_dim == 198
    obs = np.random.default_rng(0).uniform(0.0, 10.0, (100, 198)).astype(np.float32)
    want = np.asarray(to_env_action(actor_apply(layers, obs, scale), LOW, HIGH))
    got = actor.act(obs)
    assert got.dtype == np.float32 and got.shape == (100, 2)
    np.testing.assert_allclose(got, want, atol=1e-5, rtol=0)
    assert np.all(np.abs(actor.normalized(obs)) <= 1) and np.ptp(got, 0).min() > 0.1
    np.testing.assert_allclose(actor.act(obs[3]), want[3], atol=1e-5, rtol=0)  # unbatched


def test_sidecar(saved):
    npz, _, _, cfg = saved
    actor = load_policy(npz.with_suffix(""))
    assert actor.config["n_beams"] == cfg.n_beams and actor.config["task"] == "p2p"
    assert actor.meta == {"step": 400_000}
    doc = json.loads(npz.with_suffix(".json").read_text())
    assert doc["format"] == "autorl-nav-policy" and doc["layers"] == [[198, 50], [50, 20], [20, 10], [10, 2]]
    assert set(doc["versions"]) == {"autorl_nav", "jax", "numpy", "python"} and "git_revision" in doc
    assert sorted(p.name for p in npz.parent.iterdir()) == ["policy.json", "policy.npz"]


def test_wrong_observation_width(saved):
    with pytest.raises(ValueError, match="198"):
        load_policy(saved[0]).act(np.zeros(197, np.float32))


def test_loading_imports_no_jax(saved):
    code = (f"import sys, autorl_nav.policies.saved as s; a = s.load_policy({str(saved[0])!r}); "
            "a.act([0.0] * a.obs_dim); assert 'jax' not in sys.modules, sorted(m for m in sys.modules if 'jax' in m)")
    root = Path(__file__).resolve().parents[1]
    subprocess.run([sys.executable, "-c", code], check=True, cwd=root)


def raises(path, *words):
    """pytest.raises(PolicyFileError) whose message names the file and contains the words."""
    return pytest.raises(PolicyFileError, match=re.escape(path.name) + ".*" + ".*".join(map(re.escape, words)))


def test_corrupt_and_missing_files(saved):
    npz, *_ = saved
    js = npz.with_suffix(".json")
    data = npz.read_bytes()
    npz.write_bytes(data[:-10])
    with raises(npz, "sha256"):
        load_policy(npz)
    npz.write_bytes(data)
    js.write_text("[1, 2")
    with raises(js, "not valid JSON"):
        load_policy(npz)
    js.unlink()
    with raises(js, "not found"):
        load_policy(npz)


def test_mismatched_layers(tmp_path):
    """A hand-edited pair whose hash matches but whose layers do not chain is rejected, naming the file."""
    layers = random_actor(jax.random.key(1), obs_dim=10, widths=(4, 3, 2))
    npz = save_policy(tmp_path / "p", layers, np.ones(10), LOW, HIGH, {"task": "p2p"})
    with np.load(npz) as f:
        arrays = {k: f[k] for k in f.files}
    arrays["layer_1_w"] = np.zeros((5, 3), np.float32)
    np.savez(npz, **arrays)
    js = npz.with_suffix(".json")
    doc = json.loads(js.read_text())
    doc["sha256"] = __import__("hashlib").sha256(npz.read_bytes()).hexdigest()
    js.write_text(json.dumps(doc))
    with raises(npz, "layer 1"):
        load_policy(npz)
    doc["format"] = "something-else"
    js.write_text(json.dumps(doc))
    with raises(js, "format"):
        load_policy(npz)


def test_save_rejects_a_broken_chain(tmp_path):
    layers = random_actor(jax.random.key(2), obs_dim=10, widths=(4, 3, 2))
    with pytest.raises(ValueError, match="obs_dim"):
        save_policy(tmp_path / "p", layers, np.ones(11), LOW, HIGH, {})
    assert list(tmp_path.iterdir()) == []
