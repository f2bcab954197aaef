"""A plain NumPy version of the P2P NavEnv.autoreset_step, batched over envs: the baseline of sim_throughput.py.

It follows autorl_nav/env/env.py, tasks/point_to_point.py, sim/robot.py and sim/lidar.py step for step, in
float32, with a leading batch axis (B,) on every array and NumPy's Generator for the noise. Only the envs
that reset draw a fresh scenario (the JAX version draws one for every env and selects).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from autorl_nav.env.config import EnvConfig, EnvParams, reward_terms
from autorl_nav.env.state import EnvState, P2PState
from autorl_nav.env.tasks.point_to_point import GOAL_CANDIDATES
from autorl_nav.sim.grid import World
from autorl_nav.sim.lidar import beam_angles
from autorl_nav.sim.pedestrians import Crowd

F32 = np.float32
_EPS_CELLS = F32(1e-4)  # step just past a cell boundary [cells], as in sim/lidar.py


class NpWorld(NamedTuple):
    """The World arrays the step reads, as NumPy."""

    table: np.ndarray  # (K * H * W,) uint8 flat sector skip fields [cells]; 255 = obstacle
    shape: tuple[int, int, int]  # (K, H, W)
    nearest: np.ndarray  # (H, W, 2) int16 (iy, ix) of the nearest obstacle cell
    free_cells: np.ndarray  # (N,) int32 flat start-region cell indices
    region: np.ndarray  # (H * W,) bool flat start-region mask
    resolution: np.float32  # [m / cell]
    origin: np.ndarray  # (2,) float32 [m]


def np_world(world: World) -> NpWorld:
    """The same (one-building) world's arrays, via np.asarray (no copy of the JAX buffers on CPU)."""
    sectors = np.asarray(world.sector_dist)
    free = np.asarray(world.free_cells)[: int(world.n_free[0])]
    region = np.zeros(sectors.shape[1] * sectors.shape[2], bool)
    region[free] = True
    return NpWorld(sectors.reshape(-1), sectors.shape, np.asarray(world.nearest), free, region,
                   F32(world.resolution), np.asarray(world.origin, F32))


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi) [rad]."""
    return np.mod(a + np.pi, 2 * np.pi) - np.pi


def unicycle_step(pose: np.ndarray, v: np.ndarray, omega: np.ndarray, dt: float) -> np.ndarray:
    """(B, 3) poses [m, m, rad] after driving at v (B,) [m/s], omega (B,) [rad/s] for dt [s] (exact arc)."""
    dth = omega * F32(dt)
    chord = v * F32(dt) * np.sinc(dth / F32(2 * np.pi))
    mid = pose[:, 2] + dth / 2
    return np.stack([pose[:, 0] + chord * np.cos(mid), pose[:, 1] + chord * np.sin(mid),
                     wrap_angle(pose[:, 2] + dth)], -1)


def obstacle_distance(w: NpWorld, xy: np.ndarray) -> np.ndarray:
    """(B,) distance from points xy (B, 2) [m] to the nearest of the obstacle squares nearest to the 3 x 3 cells around them [m]."""
    _, h, wd = w.shape
    g = (xy - w.origin) / w.resolution
    off = np.array([(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1)])
    ix = np.clip(np.floor(g[:, :1]).astype(np.int32) + off[:, 1], 0, wd - 1)  # (B, 9)
    iy = np.clip(np.floor(g[:, 1:]).astype(np.int32) + off[:, 0], 0, h - 1)
    cell = w.nearest[iy, ix].astype(F32)  # (B, 9, 2)
    ddy = np.maximum(np.maximum(cell[..., 0] - g[:, 1:], g[:, 1:] - cell[..., 0] - 1), 0)
    ddx = np.maximum(np.maximum(cell[..., 1] - g[:, :1], g[:, :1] - cell[..., 1] - 1), 0)
    return np.hypot(ddx, ddy).min(-1) * w.resolution


def cast_rays(w: NpWorld, xy: np.ndarray, angles: np.ndarray, max_range: float, iters: int) -> np.ndarray:
    """(B, N) ranges [m] from points xy (B, 2) [m] along absolute angles (B, N) [rad]: sector-skip traversal."""
    sectors, h, wd = w.shape
    g = (xy - w.origin) / w.resolution
    gx, gy = g[:, :1], g[:, 1:]
    dx, dy = np.cos(angles), np.sin(angles)
    sdx = np.where(np.abs(dx) < 1e-9, F32(1e-9), dx)
    sdy = np.where(np.abs(dy) < 1e-9, F32(1e-9), dy)
    wrapped = np.mod(angles + np.pi, 2 * np.pi)
    base = np.clip((wrapped * (sectors / (2 * np.pi))).astype(np.int32), 0, sectors - 1) * (h * wd)
    t_max = F32(max_range) / w.resolution
    step_x, step_y = (dx > 0).astype(F32), (dy > 0).astype(F32)
    t = np.zeros_like(angles)
    for _ in range(iters):
        px, py = gx + t * dx, gy + t * dy
        cx, cy = np.floor(px), np.floor(py)
        ix = np.clip(cx.astype(np.int32), 0, wd - 1)
        iy = np.clip(cy.astype(np.int32), 0, h - 1)
        skip = w.table[base + iy * wd + ix]
        to_edge = np.minimum((cx + step_x - px) / sdx, (cy + step_y - py) / sdy) + _EPS_CELLS
        advance = np.maximum(skip.astype(F32), to_edge)
        t = np.where(skip == 255, t, np.minimum(t + advance, t_max))
    return np.minimum(t * w.resolution, F32(max_range))


def sample_free_points(rng: np.random.Generator, w: NpWorld, shape: tuple[int, ...]) -> np.ndarray:
    """(*shape, 2) uniform random points [m] inside cells of the start region."""
    wd = w.shape[2]
    idx = w.free_cells[rng.integers(0, w.free_cells.shape[0], shape)]
    cells = np.stack([idx % wd, idx // wd], -1).astype(F32)
    return w.origin + (cells + rng.random((*shape, 2), dtype=F32)) * w.resolution


def in_region(w: NpWorld, xy: np.ndarray) -> np.ndarray:
    """(...,) bool: points (..., 2) [m] lie in start-region cells."""
    _, h, wd = w.shape
    g = np.floor((xy - w.origin) / w.resolution).astype(np.int64)
    inside = (g[..., 0] >= 0) & (g[..., 0] < wd) & (g[..., 1] >= 0) & (g[..., 1] < h)
    return inside & w.region[np.clip(g[..., 1], 0, h - 1) * wd + np.clip(g[..., 0], 0, wd - 1)]


class NumpyP2P:
    """The P2P env for B robots at once; the state is autorl_nav's EnvState with a leading (B,) axis."""

    def __init__(self, cfg: EnvConfig, params: EnvParams, world: World):
        assert cfg.task == "p2p", "only the point-to-point task is implemented"
        assert cfg.n_pedestrians == 0, "pedestrians are not implemented"
        self.cfg = cfg
        self.p = EnvParams(*(np.asarray(v) for v in params))
        self.w = np_world(world)
        self.angles = beam_angles(cfg.n_beams, cfg.fov)  # (N,) [rad]
        self.terms = reward_terms("p2p")

    def _start(self, rng: np.random.Generator, b: int) -> EnvState:
        """(b,) fresh episodes: start pose and goal as in point_to_point.sample_scenario, empty history."""
        p = self.p
        start, anywhere = sample_free_points(rng, self.w, (2, b))
        dist = rng.uniform(p.goal_min_dist, p.goal_max_dist, (b, GOAL_CANDIDATES)).astype(F32)
        angle = rng.uniform(-np.pi, np.pi, (b, GOAL_CANDIDATES)).astype(F32)
        cands = start[:, None] + dist[..., None] * np.stack([np.cos(angle), np.sin(angle)], -1)
        ok = in_region(self.w, cands)
        goal = np.where(ok.any(1)[:, None], cands[np.arange(b), ok.argmax(1)], anywhere)
        heading = rng.uniform(-np.pi, np.pi, b).astype(F32)
        remaining = np.linalg.norm(goal - start, axis=-1)
        return EnvState(
            pose=np.concatenate([start, heading[:, None]], -1), velocity=np.zeros((b, 2), F32),
            task=P2PState(goal=goal, remaining=remaining, reached_eval=remaining <= p.eval_goal_radius),
            crowd=empty_crowd(b), frames=np.zeros((b, self.cfg.history, self.cfg.frame_dim), F32),
            t=np.zeros(b, np.int32), collided=np.zeros(b, bool), done=np.zeros(b, bool))

    def reset(self, rng: np.random.Generator, b: int) -> tuple[EnvState, np.ndarray]:
        """(state, obs (B, obs_dim)) of b new random episodes."""
        state = self._start(rng, b)
        state = self._push_frame(state, self.frame(rng, state), np.ones(b, bool))
        return state, self.observation(state)

    def autoreset_step(self, rng: np.random.Generator, state: EnvState, action: np.ndarray):
        """(state, obs, reward, terminated, truncated) after actions (B, 2); envs done at the last step restart."""
        moved, reward, terminated, truncated = self._move(rng, state, action)
        reset = state.done
        idx = np.flatnonzero(reset)
        if idx.size:
            fresh = self._start(rng, idx.size)
            moved = _scatter(moved, idx, fresh)
        nxt = self._push_frame(moved, self.frame(rng, moved), reset)
        return (nxt, self.observation(nxt), np.where(reset, F32(0), reward), terminated & ~reset,
                truncated & ~reset)

    def _move(self, rng: np.random.Generator, state: EnvState, action: np.ndarray):
        """Drive one control period, check collisions, score P2P: (state, reward, terminated, truncated)."""
        cfg, p, w = self.cfg, self.p, self.w
        act = np.stack([np.clip(action[:, 0], cfg.v_min, cfg.v_max), np.clip(action[:, 1], -cfg.w_max, cfg.w_max)],
                       -1).astype(F32)
        executed = act + rng.standard_normal(act.shape, dtype=F32) * np.stack([p.sigma_v, p.sigma_omega])
        pose = unicycle_step(state.pose, executed[:, 0], executed[:, 1], cfg.dt)
        mid = unicycle_step(state.pose, executed[:, 0], executed[:, 1], cfg.dt / 2)
        r = F32(cfg.robot_radius)
        hit = (obstacle_distance(w, pose[:, :2]) < r) | (obstacle_distance(w, mid[:, :2]) < r)
        pose = np.where(hit[:, None], state.pose, pose)
        velocity = np.where(hit[:, None], F32(0), executed)
        gap = np.maximum(obstacle_distance(w, pose[:, :2]) - r, F32(0))
        ts = state.task
        dist = np.linalg.norm(ts.goal - pose[:, :2], axis=-1)
        reached = dist <= p.goal_radius
        terms = {"step": np.ones_like(dist), "goal_dist": -dist, "collision": hit.astype(F32),
                 "turning": -np.abs(act[:, 1]), "clearance": gap, "goal": reached.astype(F32),
                 "progress": ts.remaining - dist}
        reward = np.stack([terms[k] for k in self.terms], -1) @ p.reward
        task = P2PState(goal=ts.goal, remaining=dist,
                        reached_eval=ts.reached_eval | ((dist <= p.eval_goal_radius) & ~hit))
        t = state.t + 1
        terminated = reached | (hit & p.collision_ends_episode)
        truncated = (t >= p.max_steps) & ~terminated
        state = state._replace(pose=pose, velocity=velocity, task=task, t=t, collided=state.collided | hit,
                               done=terminated | truncated)
        return state, reward, terminated, truncated

    def lidar(self, pose: np.ndarray) -> np.ndarray:
        """(B, N) noise-free ranges [m] from true poses (B, 3)."""
        cfg = self.cfg
        return cast_rays(self.w, pose[:, :2], pose[:, 2:3] + self.angles, cfg.max_range, cfg.lidar_iters)

    def frame(self, rng: np.random.Generator, state: EnvState) -> np.ndarray:
        """(B, frame_dim) noisy lidar ranges [m], then the goal (distance [m], bearing [rad]) from a noisy pose."""
        p, pose = self.p, state.pose
        ranges = self.lidar(pose)
        ranges = np.clip(ranges + p.sigma_lidar * rng.standard_normal(ranges.shape, dtype=F32), 0, self.cfg.max_range)
        rel = state.task.goal - (pose[:, :2] + p.sigma_localize * rng.standard_normal((len(pose), 2), dtype=F32))
        bearing = wrap_angle(np.arctan2(rel[:, 1], rel[:, 0]) - pose[:, 2])
        return np.concatenate([ranges, np.hypot(rel[:, 0], rel[:, 1])[:, None], bearing[:, None]], -1)

    def _push_frame(self, state: EnvState, frame: np.ndarray, reset: np.ndarray) -> EnvState:
        """Append a frame to each history (or fill the history with it where reset (B,) is set)."""
        shifted = np.concatenate([state.frames[:, 1:], frame[:, None]], 1)
        filled = np.repeat(frame[:, None], self.cfg.history, 1)
        return state._replace(frames=np.where(reset[:, None, None], filled, shifted))

    def observation(self, state: EnvState) -> np.ndarray:
        """(B, obs_dim) flat stacked frames, oldest first."""
        return state.frames.reshape(len(state.frames), -1)


def empty_crowd(b: int) -> Crowd:
    """(b,) crowds of no pedestrian slots (M = 0): EnvConfig.n_pedestrians' default."""
    pair, one = np.zeros((b, 0, 2), F32), np.zeros((b, 0), F32)
    slot = np.zeros((b, 0), np.int32)
    return Crowd(pos=pair, vel=pair, speed0=one, radius=one, src=slot, dst=slot, wp=slot,
                 active=np.zeros((b, 0), bool))


def _scatter(state, idx: np.ndarray, fresh):
    """state (an EnvState, or any of its NamedTuple fields) with the envs at idx replaced by fresh (len(idx),)
    ones."""
    if isinstance(state, tuple):
        return type(state)(*(_scatter(a, idx, b) for a, b in zip(state, fresh)))
    out = state.copy()
    out[idx] = fresh
    return out
