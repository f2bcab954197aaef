"""NavEnv: the JAX core of both tasks, for one robot and one episode (vmap at the call site)."""

from __future__ import annotations

from types import ModuleType
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from autorl_nav.env.config import EnvConfig, EnvParams, reward_terms
from autorl_nav.env.state import EnvState, Scenario
from autorl_nav.env.tasks import path_following, point_to_point
from autorl_nav.sim.grid import World, building_at, n_buildings
from autorl_nav.sim.lidar import beam_angles, cast_rays, circle_ranges, obstacle_distance
from autorl_nav.sim.pedestrians import Crowd, SocialForceParams, clear_start, crowd_reset, crowd_step, sq_norm
from autorl_nav.sim.robot import clip_action, unicycle_step

_TASKS: dict[str, ModuleType] = {"p2p": point_to_point, "pf": path_following}


class StepInfo(NamedTuple):
    """Per-step diagnostics; `terms` holds every reward term unweighted (logged as reward/<term>)."""

    terms: dict  # name -> () float32
    collision: jax.Array  # () bool: this step's move hit a wall or a pedestrian
    wall_collision: jax.Array  # () bool: ... a wall
    ped_collision: jax.Array  # () bool: ... a pedestrian
    goal_reached: jax.Array  # () bool: the training goal condition (d_P2P / last waypoint)
    objective: jax.Array  # () float32 true objective so far (P2P: success indicator, PF: waypoint fraction)
    success: jax.Array  # () bool: evaluation success so far, without collision
    clearance: jax.Array  # () gap between the robot's disc and the nearest wall or pedestrian [m]
    wall_clearance: jax.Array  # () gap between the robot's disc and the nearest wall [m]
    ped_clearance: jax.Array  # () gap between the robot's disc and the nearest active pedestrian [m] (inf if none)


class NavEnv:
    """Final class: holds the static config only; every method is pure and jit/vmap-friendly."""

    def __init__(self, cfg: EnvConfig):
        self.cfg = cfg
        self.task = _TASKS[cfg.task]
        self.terms = reward_terms(cfg.task)
        self._angles = jnp.asarray(beam_angles(cfg.n_beams, cfg.fov))

    # --- episodes -------------------------------------------------------------------------------------
    def sample_scenario(self, key: jax.Array, params: EnvParams, world: World) -> Scenario:
        """A random start and target in the world (P2P goal or PF pooled path)."""
        return self.task.sample_scenario(key, self.cfg, params, world)

    def reset(self, key: jax.Array, params: EnvParams, world: World) -> tuple[EnvState, jax.Array]:
        """(state, obs (obs_dim,)) of a new random episode."""
        k_scn, k_obs = jax.random.split(key)
        return self.reset_to(k_obs, params, world, self.sample_scenario(k_scn, params, world))

    def reset_to(self, key: jax.Array, params: EnvParams, world: World, scenario: Scenario) -> tuple[EnvState, jax.Array]:
        """(state, obs) of an episode from a given scenario (fixed evaluation episodes)."""
        state = self._start(jax.random.fold_in(key, 1), params, world, scenario)
        frame = self.frame(key, state, params, world)
        state = state._replace(frames=jnp.tile(frame, (self.cfg.history, 1)))
        return state, self.observation(state)

    def _start(self, key: jax.Array, params: EnvParams, world: World, scenario: Scenario,
               crowd: Crowd | None = None) -> EnvState:
        """State at a scenario's start, before its first observation frame. Pedestrians are drawn from key (their
        count too with ped_count_min), or (autoreset in one building, a fixed count) the given crowd walks on, with
        those near the new start or goal moved away."""
        avoid = jnp.stack([scenario.pose[:2], scenario.goal]).astype(jnp.float32)
        sfp = social_force_params(params)
        drawn = self.cfg.ped_count_min >= 0
        if crowd is None or n_buildings(world) > 1 or drawn:  # a pool's next episode may lie in another building
            count = jax.random.randint(jax.random.fold_in(key, 0x9ED), (), self.cfg.ped_count_min,
                                       self.cfg.n_pedestrians + 1) if drawn else params.ped_count
            crowd = crowd_reset(key, self.cfg.n_pedestrians, count, world, avoid, params.ped_spawn_clear, sfp,
                                building=building_at(world, scenario.pose[:2]))
        elif self.cfg.n_pedestrians:
            crowd = clear_start(key, crowd, world, avoid, params.ped_spawn_clear)
        return EnvState(
            pose=scenario.pose.astype(jnp.float32),
            velocity=jnp.zeros(2),
            task=self.task.init(self.cfg, params, scenario),
            crowd=crowd,
            frames=jnp.zeros((self.cfg.history, self.cfg.frame_dim)),
            t=jnp.int32(0),
            collided=jnp.bool_(False),
            done=jnp.bool_(False),
        )

    def step(self, key: jax.Array, state: EnvState, action: jax.Array, params: EnvParams, world: World):
        """(state, obs, reward, terminated, truncated, info) after applying action (2,) (v [m/s], omega [rad/s])."""
        k_move, k_obs = jax.random.split(key)
        state, reward, terminated, truncated, info = self._move(k_move, state, action, params, world)
        state = self._push_frame(state, self.frame(k_obs, state, params, world), reset=jnp.bool_(False))
        return state, self.observation(state), reward, terminated, truncated, info

    def autoreset_step(self, key: jax.Array, state: EnvState, action: jax.Array, params: EnvParams, world: World):
        """Like step, but a state whose episode ended at the last step starts a new random episode instead,
        returning its first observation with reward 0 and no termination (Gymnasium's next-step autoreset).
        The lidar is cast once per call either way."""
        k_move, k_scn, k_obs = jax.random.split(key, 3)
        moved, reward, terminated, truncated, info = self._move(k_move, state, action, params, world)
        fresh = self._start(jax.random.fold_in(k_scn, 1), params, world, self.sample_scenario(k_scn, params, world),
                            crowd=moved.crowd)
        reset = state.done
        nxt = jax.tree.map(lambda a, b: jnp.where(reset, a, b), fresh, moved)
        nxt = self._push_frame(nxt, self.frame(k_obs, nxt, params, world), reset=reset)
        zero = jnp.bool_(False)
        info = jax.tree.map(lambda a: jnp.where(reset, jnp.zeros_like(a), a), info)
        return (nxt, self.observation(nxt), jnp.where(reset, 0.0, reward), jnp.where(reset, zero, terminated),
                jnp.where(reset, zero, truncated), info)

    # --- dynamics ------------------------------------------------------------------------------------
    def _move(self, key: jax.Array, state: EnvState, action: jax.Array, params: EnvParams, world: World):
        """Drive one control period, check collisions, score the task: (state, reward, term, trunc, info)."""
        cfg = self.cfg
        act = clip_action(jnp.asarray(action, jnp.float32), cfg.v_min, cfg.v_max, cfg.w_max)
        noise = jax.random.normal(key, (2,)) * jnp.stack([params.sigma_v, params.sigma_omega])
        executed = act + noise
        crowd = self._walk(jax.random.fold_in(key, 1), state, params, world)
        pose = unicycle_step(state.pose, executed[0], executed[1], cfg.dt)
        mid = unicycle_step(state.pose, executed[0], executed[1], cfg.dt / 2)
        wall_hit = (obstacle_distance(world, pose[:2]) < cfg.robot_radius) | (obstacle_distance(world, mid[:2]) < cfg.robot_radius)
        halfway = state.crowd.pos + 0.5 * (crowd.pos - state.crowd.pos)
        ped_hit = (_ped_gap(pose[:2], crowd) < cfg.robot_radius) | (
            _ped_gap(mid[:2], crowd._replace(pos=halfway)) < cfg.robot_radius)
        hit = wall_hit | ped_hit
        pose = jnp.where(hit, state.pose, pose)  # a colliding move is not executed
        velocity = jnp.where(hit, jnp.zeros(2), executed)
        wall_gap = jnp.maximum(obstacle_distance(world, pose[:2]) - cfg.robot_radius, 0.0)
        ped_gap = jnp.maximum(_ped_gap(pose[:2], crowd) - cfg.robot_radius, 0.0)
        gap = jnp.minimum(wall_gap, ped_gap)
        task, terms, goal, objective, success = self.task.update(cfg, params, state.task, pose, act, gap, hit)
        reward = jnp.dot(params.reward, jnp.stack([terms[k] for k in self.terms]))
        collided = state.collided | hit
        t = state.t + 1
        terminated = goal | (hit & params.collision_ends_episode)
        truncated = (t >= params.max_steps) & ~terminated
        info = StepInfo(terms=terms, collision=hit, wall_collision=wall_hit, ped_collision=ped_hit, goal_reached=goal, objective=objective,
                        success=success & ~collided, clearance=gap, wall_clearance=wall_gap, ped_clearance=ped_gap)
        state = state._replace(pose=pose, velocity=velocity, task=task, crowd=crowd, t=t, collided=collided,
                               done=terminated | truncated)
        return state, reward, terminated, truncated, info

    def _walk(self, key: jax.Array, state: EnvState, params: EnvParams, world: World) -> Crowd:
        """The pedestrians after one control period, reacting to the robot's pose and last velocity."""
        if self.cfg.n_pedestrians == 0:
            return state.crowd
        v = state.velocity[0] * jnp.stack([jnp.cos(state.pose[2]), jnp.sin(state.pose[2])])
        return crowd_step(key, state.crowd, world, state.pose[:2], v, social_force_params(params), self.cfg.dt,
                          self.cfg.ped_substeps)

    # --- observation ---------------------------------------------------------------------------------
    def frame(self, key: jax.Array, state: EnvState, params: EnvParams, world: World) -> jax.Array:
        """(frame_dim,) noisy lidar ranges [m] then the goal observation from a noisy pose estimate."""
        k_lidar, k_loc = jax.random.split(key)
        ranges = self.lidar(state, world)
        ranges = ranges + params.sigma_lidar * jax.random.normal(k_lidar, ranges.shape)
        ranges = jnp.clip(ranges, 0.0, self.cfg.max_range)
        est = state.pose.at[:2].add(params.sigma_localize * jax.random.normal(k_loc, (2,)))
        return jnp.concatenate([ranges, self.task.observe_goal(self.cfg, state.task, est)])

    def lidar(self, state: EnvState, world: World) -> jax.Array:
        """(n_beams,) noise-free ranges [m] from the true pose, to walls and pedestrians."""
        angles = state.pose[2] + self._angles
        walls = cast_rays(world, state.pose[:2], angles, self.cfg.max_range, self.cfg.lidar_iters)
        if self.cfg.n_pedestrians == 0:
            return walls
        c = state.crowd
        return jnp.minimum(walls, circle_ranges(state.pose[:2], angles, c.pos, c.radius, c.active, self.cfg.max_range))

    def _push_frame(self, state: EnvState, frame: jax.Array, reset: jax.Array) -> EnvState:
        """Append a frame to the history (or fill the history with it at a reset)."""
        shifted = jnp.concatenate([state.frames[1:], frame[None]])
        return state._replace(frames=jnp.where(reset, jnp.tile(frame, (self.cfg.history, 1)), shifted))

    def observation(self, state: EnvState) -> jax.Array:
        """(obs_dim,) flat stacked frames, oldest first."""
        return state.frames.reshape(-1)

    def observation_bounds(self, max_goal_dist: float) -> tuple[np.ndarray, np.ndarray]:
        """(obs_dim,) low and high bounds of the observation; targets lie within max_goal_dist [m]."""
        lidar_lo, lidar_hi = np.zeros(self.cfg.n_beams), np.full(self.cfg.n_beams, self.cfg.max_range)
        goal_lo = np.tile([0.0, -np.pi], self.cfg.goal_dim // 2)
        goal_hi = np.tile([max_goal_dist, np.pi], self.cfg.goal_dim // 2)
        lo = np.tile(np.concatenate([lidar_lo, goal_lo]), self.cfg.history).astype(np.float32)
        hi = np.tile(np.concatenate([lidar_hi, goal_hi]), self.cfg.history).astype(np.float32)
        return lo, hi


def social_force_params(params: EnvParams) -> SocialForceParams:
    """The social force model's parameters from the env params."""
    return SocialForceParams(
        radius=params.ped_radius, speed_mean=params.ped_speed_mean, speed_std=params.ped_speed_std,
        vmax_factor=params.ped_vmax_factor, tau=params.ped_tau, v0=params.ped_v0, sigma=params.ped_sigma,
        step_time=params.ped_step_time, cos_phi=jnp.cos(params.ped_view_angle), out_of_view=params.ped_out_of_view,
        u0=params.ped_wall_u0, wall_range=params.ped_wall_range, robot_v0=params.ped_robot_v0,
        robot_sigma=params.ped_robot_sigma, waypoint_radius=params.ped_waypoint_radius,
        lookahead=params.ped_lookahead, fluctuation=params.ped_fluctuation, wall_stop=params.ped_wall_stop)


def _ped_gap(xy: jax.Array, crowd: Crowd) -> jax.Array:
    """() distance from point xy (2,) to the nearest active pedestrian's disc [m] (inf if none)."""
    d = jnp.sqrt(sq_norm(crowd.pos - xy)) - crowd.radius
    return jnp.min(jnp.where(crowd.active, d, jnp.inf), initial=jnp.inf)
