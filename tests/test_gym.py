"""Gymnasium adapters: registration, env_checker, vector env, rendering."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import autorl_nav  # noqa: F401  (registers the envs)
from autorl_nav.sim.procedural import empty_room


@pytest.mark.parametrize("env_id", ["autorl_nav/P2P-v0", "autorl_nav/PF-v0"])
def test_registered_envs_pass_the_env_checker(env_id):
    env = gym.make(env_id, map=empty_room(12, 12), render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    obs, r, te, tr, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs) and isinstance(r, float)
    assert {"reward/step", "reward/collision", "collision", "is_success", "objective"} <= set(info)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert (frame.reshape(-1, 3) == [30, 110, 220]).all(-1).any()  # the robot is drawn


def test_same_seed_same_episode():
    env = gym.make("autorl_nav/P2P-v0", map=empty_room(12, 12))
    a, _ = env.reset(seed=11)
    b, _ = env.reset(seed=11)
    c, _ = env.reset(seed=12)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_vector_env_steps_a_batch_with_next_step_autoreset():
    venv = gym.make_vec("autorl_nav/P2P-v0", num_envs=6, vectorization_mode="vector_entry_point",
                        map=empty_room(12, 12), params={"max_steps": 4})
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (6, venv.single_observation_space.shape[0])
    dones = []
    for _ in range(10):
        obs, rew, term, trunc, info = venv.step(venv.action_space.sample())
        assert obs.shape[0] == 6 and rew.shape == (6,) and info["reward/step"].shape == (6,)
        dones.append(term | trunc)
    dones = np.array(dones)
    assert dones[3].all() and not dones[4].any()  # every robot times out at step 4, restarts at step 5
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP


def test_bad_map_gives_a_clear_error(tmp_path):
    from autorl_nav.sim.maps import MapError
    with pytest.raises(MapError, match="missing.yaml"):
        gym.make("autorl_nav/P2P-v0", map=str(tmp_path / "missing.yaml"))
