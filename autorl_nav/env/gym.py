"""Gymnasium adapters: one env (for SB3 and every other client) and a vector env stepping a batch in one call."""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from autorl_nav.env.config import make_config, make_params, observation_layout
from autorl_nav.env.env import NavEnv, StepInfo
from autorl_nav.env.render import Canvas, render_frame
from autorl_nav.env.world_cache import get_world
from autorl_nav.sim.grid import WorldConfig
from autorl_nav.sim.lidar import beam_angles
from autorl_nav.sim.maps import OccupancyMap


def _spaces(env: NavEnv, world) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    """(observation, action) spaces of one robot; target distances are bounded by the map's diagonal."""
    _, h, w = world.sector_dist.shape
    lo, hi = env.observation_bounds(float(np.hypot(h, w) * world.resolution))
    cfg = env.cfg
    act = gym.spaces.Box(*cfg.action_bounds)
    return gym.spaces.Box(lo, hi, dtype=np.float32), act


def _info_dict(info: StepInfo) -> dict[str, Any]:
    """StepInfo as NumPy values: reward/<term>, collision (wall_collision, ped_collision), goal_reached, objective,
    is_success, clearance (wall_clearance, ped_clearance)."""
    out = {f"reward/{k}": np.asarray(v) for k, v in info.terms.items()}
    out.update(collision=np.asarray(info.collision), wall_collision=np.asarray(info.wall_collision),
               ped_collision=np.asarray(info.ped_collision), goal_reached=np.asarray(info.goal_reached),
               objective=np.asarray(info.objective), is_success=np.asarray(info.success),
               clearance=np.asarray(info.clearance), wall_clearance=np.asarray(info.wall_clearance),
               ped_clearance=np.asarray(info.ped_clearance))
    return out


def _setup(task: str, map_: str | os.PathLike | OccupancyMap, preset: str, config: dict | None, params: dict | None,
           world_config: WorldConfig | None):
    """(NavEnv, EnvParams, World) from the adapter's keyword arguments."""
    cfg = make_config(task, preset, **(config or {}))
    world = get_world(map_, world_config or WorldConfig(robot_radius=cfg.robot_radius))
    return NavEnv(cfg), make_params(task, preset, **(params or {})), world


class NavGymEnv(gym.Env):
    """One robot: `autorl_nav/P2P-v0` and `autorl_nav/PF-v0`. Observations float32 (obs_dim,), actions (v, omega).

    The observation, Box(198,) for P2P and Box(272,) for PF with the default config, is `history` frames (3 P2P,
    4 PF), oldest first; each frame is n_beams (64) lidar ranges [m] from the robot's right (-fov/2) to its left
    (+fov/2), then (distance [m], bearing [rad]) of the goal (P2P) or of the next n_partial (2) waypoints (PF).
    A bearing > 0 means the target is to the left (turn with omega > 0). `self.observation_layout` names the parts:
    `obs[layout.lidar(-1)]` is the newest scan, `obs[layout.distances(-1)]` the newest target distances
    (autorl_nav.env.ObservationLayout; table in docs/observations.md).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(self, task: str = "p2p", map: str | os.PathLike | OccupancyMap = "train_gdc3_wing",
                 preset: str = "default", config: dict | None = None, params: dict | None = None,
                 world_config: WorldConfig | None = None, render_mode: str | None = None):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.core, self.params, self.world = _setup(task, map, preset, config, params, world_config)
        self.observation_space, self.action_space = _spaces(self.core, self.world)
        self.observation_layout = observation_layout(self.core.cfg)  # named slices of an observation
        self.render_mode = render_mode
        self._reset = jax.jit(self.core.reset)
        self._step = jax.jit(self.core.step)
        self._key = jax.random.key(0)
        self._state = None
        self._canvas = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode; `seed` reseeds the episode stream."""
        super().reset(seed=seed)
        if seed is not None:
            self._key = jax.random.key(seed)
        self._key, k = jax.random.split(self._key)
        self._state, obs = self._reset(k, self.params, self.world)
        return np.asarray(obs), {}

    def step(self, action):
        """Apply (v, omega); returns (obs, reward, terminated, truncated, info)."""
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        self._key, k = jax.random.split(self._key)
        self._state, obs, reward, term, trunc, info = self._step(k, self._state, jnp.asarray(action, jnp.float32),
                                                                  self.params, self.world)
        return np.asarray(obs), float(reward), bool(term), bool(trunc), _info_dict(info)

    def render(self):
        """(H, W, 3) uint8 frame of the current state (render_mode='rgb_array')."""
        if self.render_mode != "rgb_array" or self._state is None:
            return None
        if self._canvas is None:
            self._canvas = Canvas(self.world)
        return draw_state(self.core, self._canvas, self._state, self.world)


def draw_state(core: NavEnv, canvas: Canvas, state, world) -> np.ndarray:
    """(H, W, 3) frame of one (unbatched) state: noise-free lidar, goal (P2P) or waypoints (PF), pedestrians."""
    ranges = np.asarray(core.lidar(state, world))
    angles = beam_angles(core.cfg.n_beams, core.cfg.fov)
    active = np.asarray(state.crowd.active)
    peds = dict(pedestrians=np.asarray(state.crowd.pos)[active],
                ped_radius=float(np.asarray(state.crowd.radius)[active].max()) if active.any() else 0.3)
    if core.cfg.task == "p2p":
        return render_frame(canvas, np.asarray(state.pose), ranges, angles, core.cfg.robot_radius,
                            goal=np.asarray(state.task.goal), **peds)
    n = int(state.task.n_waypoints)
    wps = np.asarray(state.task.waypoints)[:n]
    return render_frame(canvas, np.asarray(state.pose), ranges, angles, core.cfg.robot_radius, goal=wps[-1], path=wps,
                        **peds)


class NavVectorEnv(VectorEnv):
    """num_envs robots stepped by one jitted, vmapped call; Gymnasium next-step autoreset. Observations
    (num_envs, obs_dim), each laid out as NavGymEnv's: `obs[:, self.observation_layout.lidar(-1)]`."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 8, task: str = "p2p", map: str | os.PathLike | OccupancyMap = "train_gdc3_wing",
                 preset: str = "default", config: dict | None = None, params: dict | None = None,
                 world_config: WorldConfig | None = None, render_mode: str | None = None):
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.core, self.params, self.world = _setup(task, map, preset, config, params, world_config)
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = _spaces(self.core, self.world)
        self.observation_layout = observation_layout(self.core.cfg)  # named slices of one robot's observation
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self.render_mode = render_mode
        batch = (0, None, None)
        self._reset = jax.jit(jax.vmap(self.core.reset, in_axes=batch))
        self._step = jax.jit(jax.vmap(self.core.autoreset_step, in_axes=(0, 0, 0, None, None)))
        self._key = jax.random.key(0)
        self._state = None
        self._canvas = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Reset every robot; returns (obs (num_envs, obs_dim), {})."""
        if seed is not None:
            self._key = jax.random.key(seed if isinstance(seed, int) else int(seed[0]))
        self._key, k = jax.random.split(self._key)
        self._state, obs = self._reset(jax.random.split(k, self.num_envs), self.params, self.world)
        return np.asarray(obs), {}

    def step(self, actions):
        """Step every robot; robots whose episode ended at the last step start a new one instead."""
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        self._key, k = jax.random.split(self._key)
        self._state, obs, rew, term, trunc, info = self._step(jax.random.split(k, self.num_envs), self._state,
                                                              jnp.asarray(actions, jnp.float32), self.params, self.world)
        return np.asarray(obs), np.asarray(rew), np.asarray(term), np.asarray(trunc), _info_dict(info)

    def render(self):
        """Frame of the first robot (render_mode='rgb_array')."""
        if self.render_mode != "rgb_array" or self._state is None:
            return None
        if self._canvas is None:
            self._canvas = Canvas(self.world)
        first = jax.tree.map(lambda a: a[0], self._state)
        return draw_state(self.core, self._canvas, first, self.world)

