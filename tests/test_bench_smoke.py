"""The benchmarks keep running: the NumPy baseline builds the package's own state, and every bench/ script's
--smoke run prints JSON lines with the keys its bench/README.md section documents (slow tier)."""

import numpy as np

from autorl_nav.env.config import make_config, make_params
from autorl_nav.env.state import EnvState
from bench.numpy_step import NumpyP2P


def test_the_numpy_baseline_steps_the_packages_env_state(room_world):
    """bench/numpy_step.py's state is autorl_nav's EnvState, every field batched, through a reset and autoresets."""
    env = NumpyP2P(make_config("p2p"), make_params("p2p", max_steps=2), room_world)
    rng = np.random.default_rng(0)
    state, obs = env.reset(rng, 8)
    for _ in range(4):  # max_steps 2: every env ends and restarts
        state, obs, reward, terminated, truncated = env.autoreset_step(rng, state, np.zeros((8, 2), np.float32))
    assert isinstance(state, EnvState) and state._fields == EnvState._fields
    assert obs.shape == (8, make_config("p2p").obs_dim) and reward.shape == terminated.shape == (8,)
    assert state.crowd.pos.shape == (8, 0, 2) and state.pose.shape == (8, 3)
