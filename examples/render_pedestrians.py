"""Render a P2P episode among 40 pedestrians through the Gymnasium env: python examples/render_pedestrians.py OUT.png

A straight-to-goal controller drives for 25 steps (5 s) in willow_garage; the last frame is saved.
"""

import sys

import gymnasium as gym
import numpy as np
from PIL import Image

import autorl_nav  # noqa: F401  (registers the envs)


def main(out: str) -> None:
    """Step the env and save its last rendered frame to out."""
    env = gym.make("autorl_nav/P2P-v0", map="willow_garage", config={"n_pedestrians": 40}, params={"ped_count": 40},
                   render_mode="rgb_array")
    obs, _ = env.reset(seed=4)
    core = env.unwrapped
    for _ in range(25):
        state = core._state
        to = np.asarray(state.task.goal) - np.asarray(state.pose[:2])
        turn = np.arctan2(to[1], to[0]) - float(state.pose[2])
        obs, _, terminated, truncated, _ = env.step(np.array([0.6, np.clip(np.angle(np.exp(1j * turn)), -1, 1)]))
        if terminated or truncated:
            break
    Image.fromarray(env.render()).save(out)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "pedestrians_frame.png")
