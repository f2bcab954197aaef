"""PRM-RL (Faust et al. 2018): a point-to-point policy driving from waypoint to waypoint of a guidance path.

The path-following task observes the next waypoints of its (PRM) guidance path; this adapter shows the P2P policy
only the next one, as if it were the P2P goal, in the P2P observation layout (its own history length: missing
older frames repeat the oldest one). PRM-APF and PRM-DWA need no adapter: APF and DWA steer to the first observed
target in either task (policies/apf.py, policies/dwa.py).
"""

from __future__ import annotations

import jax.numpy as jnp

from autorl_nav.env.config import EnvConfig
from autorl_nav.policies.base import Policy


def p2p_observation(pf: EnvConfig, p2p: EnvConfig, obs: jnp.ndarray) -> jnp.ndarray:
    """(p2p obs_dim,) the P2P view of a PF observation (pf obs_dim,): lidar and the next waypoint per frame."""
    if (pf.n_beams, pf.fov, pf.max_range) != (p2p.n_beams, p2p.fov, p2p.max_range):
        raise ValueError("PRM-RL: the P2P policy's lidar (n_beams, fov, max_range) must match the PF task's")
    frames = obs.reshape(pf.history, pf.frame_dim)
    frames = jnp.concatenate([frames[:, : pf.n_beams], frames[:, pf.n_beams : pf.n_beams + 2]], axis=1)
    if pf.history >= p2p.history:
        frames = frames[pf.history - p2p.history :]
    else:
        frames = jnp.concatenate([jnp.repeat(frames[:1], p2p.history - pf.history, 0), frames])
    return frames.reshape(-1)


def prm_rl(pf: EnvConfig, p2p: EnvConfig, p2p_policy: Policy) -> Policy:
    """The P2P policy (built for the config p2p) as a path follower in the PF task of config pf."""
    if pf.task != "pf" or p2p.task != "p2p":
        raise ValueError(f"PRM-RL needs a pf task config and a p2p policy config, got {pf.task!r} and {p2p.task!r}")
    act = lambda carry, obs, key: p2p_policy.act(carry, p2p_observation(pf, p2p, obs), key)
    return Policy(name="prm-rl", init=p2p_policy.init, act=act)
