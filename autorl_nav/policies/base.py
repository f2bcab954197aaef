"""One policy signature for learned and classical controllers (pure; vmap at the call site)."""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax

from autorl_nav.env.config import EnvConfig


class Policy(NamedTuple):
    """init(key) -> carry; act(carry, obs (obs_dim,), key) -> (action (2,) (v [m/s], omega [rad/s]), carry)."""

    name: str
    init: Callable[[jax.Array], jax.Array]
    act: Callable[[jax.Array, jax.Array, jax.Array], tuple[jax.Array, jax.Array]]


def latest_frame(cfg: EnvConfig, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(lidar (n_beams,) [m], goal observation (goal_dim,)) of the newest frame of a flat observation."""
    frame = obs[-cfg.frame_dim:]
    return frame[: cfg.n_beams], frame[cfg.n_beams:]
