"""A third-party client: Stable-Baselines3 TD3 trains through the Gymnasium adapter."""

import gymnasium as gym
import numpy as np
import pytest

import autorl_nav  # noqa: F401
from autorl_nav.sim.procedural import empty_room

sb3 = pytest.importorskip("stable_baselines3")


def test_td3_trains_a_few_thousand_steps_on_p2p(tmp_path, monkeypatch):
    import torch

    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))  # SB3's unconfigured logger makes its SB3-<date> folder here

    torch.set_num_threads(1)
    env = gym.make("autorl_nav/P2P-v0", map=empty_room(10, 10))
    model = sb3.TD3("MlpPolicy", env, learning_starts=500, batch_size=64, train_freq=1, seed=0,
                    policy_kwargs={"net_arch": [64, 64]}, verbose=0)
    before = [p.detach().clone() for p in model.actor.parameters()]
    model.learn(total_timesteps=2000)
    assert model.num_timesteps == 2000
    after = list(model.actor.parameters())
    assert any(not np.allclose(a.detach().numpy(), b.numpy()) for a, b in zip(after, before))
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(action.astype(np.float32))
