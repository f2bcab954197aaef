"""ONNX export of a saved actor, checked against the NumPy actor with onnxruntime."""

import json
import subprocess
import sys

import numpy as np
import onnx
import onnxruntime as ort
import pytest

from autorl_nav.deploy.onnx_export import export_onnx
from autorl_nav.policies.registry import saved_file
from autorl_nav.policies.saved import load_policy


@pytest.mark.parametrize("name", ["ddpg-hand", "ddpg-hand-pf", "bc", "p2p", "pf"])
def test_the_onnx_actor_equals_the_numpy_actor(name, tmp_path):
    path = export_onnx(saved_file(name), tmp_path / f"{name}.onnx")
    actor = load_policy(saved_file(name))
    rng = np.random.default_rng(0)
    obs = rng.uniform(0.0, 10.0, (256, actor.obs_dim)).astype(np.float32)
    obs[:, 64::66] = rng.uniform(-3.0, 3.0, (256, len(obs[0, 64::66])))  # some bearings negative
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    (action,) = session.run(["action"], {"obs": obs})
    assert action.shape == (256, 2) and np.abs(action - actor.act(obs)).max() < 1e-5
    props = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
    assert json.loads(props["autorl_nav.config"]) == actor.config


def test_the_export_command(tmp_path):
    cmd = [sys.executable, "-m", "autorl_nav.cli", "export"]
    done = subprocess.run(cmd + ["ddpg-hand", "--onnx", str(tmp_path / "a.onnx")], capture_output=True, text=True)
    assert done.returncode == 0 and (tmp_path / "a.onnx").stat().st_size > 1000, done.stderr[-1000:]
    for bad, words in (("apf", "apf: a classical policy, not a saved network"), (str(tmp_path / "nope"), "no saved policy file")):
        done = subprocess.run(cmd + [bad, "--onnx", str(tmp_path / "b.onnx")], capture_output=True, text=True)
        assert done.returncode == 2 and words in done.stderr and not (tmp_path / "b.onnx").exists()
