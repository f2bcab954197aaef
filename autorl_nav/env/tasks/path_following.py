"""Path following (PF): reach a guidance path's waypoints in order (paper, Section III)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from autorl_nav.env.config import EnvConfig, EnvParams
from autorl_nav.env.state import PFState, Scenario
from autorl_nav.env.tasks.base import polar, random_heading, sample_building
from autorl_nav.sim.grid import World

MAX_ADVANCE = 3  # waypoints that may be reached in one step


def _arc(path: jax.Array, path_len: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(V - 1,) segment lengths (0 past path_len) and (V,) arc length at each vertex [m] of a padded polyline."""
    seg = jnp.linalg.norm(path[1:] - path[:-1], axis=-1) * (jnp.arange(1, path.shape[0]) < path_len)
    return seg, jnp.concatenate([jnp.zeros(1), jnp.cumsum(seg)])


def densify(path: jax.Array, path_len: jax.Array, spacing: jax.Array, m: int) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Waypoints (m, 2) [m] evenly along the polyline at most `spacing` apart (more apart if m is too few),
    their count () int32, and the path length from each to the end (m,) [m]. Ends on the last vertex."""
    v = path.shape[0]
    seg, cum = _arc(path, path_len)
    total = cum[-1]
    n = jnp.clip(jnp.ceil(total / spacing).astype(jnp.int32) + 1, 2, m)
    k = jnp.arange(m)
    s = jnp.minimum(k, n - 1) * total / (n - 1)  # (m,) arc length of each waypoint, padded with the end
    j = jnp.clip(jnp.searchsorted(cum, s, side="right") - 1, 0, v - 2)
    frac = jnp.where(seg[j] > 0, (s - cum[j]) / jnp.where(seg[j] > 0, seg[j], 1.0), 0.0)
    pts = path[j] + frac[:, None] * (path[j + 1] - path[j])
    pts = jnp.where((s >= total)[:, None], path[jnp.maximum(path_len - 1, 0)], pts)
    return pts, n, total - s


def vertex_waypoints(path: jax.Array, path_len: jax.Array, m: int) -> tuple[jax.Array, jax.Array, jax.Array]:
    """densify's outputs for the path's own vertices as waypoints: (m, 2) [m] padded with the last, their count,
    and the path length from each to the end (m,) [m]."""
    _, cum = _arc(path, path_len)
    idx = jnp.minimum(jnp.arange(m), path_len - 1)
    return path[idx], jnp.minimum(path_len, m), cum[-1] - cum[idx]


def sample_scenario(key: jax.Array, cfg: EnvConfig, params: EnvParams, world: World) -> Scenario:
    """A pooled guidance path of a random building of the world's pool, in a random direction, starting at its first
    vertex with a random heading."""
    k_path, k_dir, k_head = jax.random.split(key, 3)
    b = sample_building(key, world)
    p = world.path_start[b] + jax.random.randint(k_path, (), 0, world.n_paths[b])
    path, n = world.paths[p], world.path_lengths[p]
    idx = jnp.arange(path.shape[0])
    reverse = jax.random.bernoulli(k_dir)
    path = jnp.where(reverse, path[jnp.clip(n - 1 - idx, 0, n - 1)], path)
    pose = jnp.concatenate([path[0], random_heading(k_head)[None]])
    return Scenario(pose=pose, goal=path[n - 1], path=path, path_len=n)


def _advance(wps: jax.Array, n: jax.Array, nxt: jax.Array, xy: jax.Array, radius: jax.Array) -> jax.Array:
    """Index of the first unreached waypoint after reaching, in order, those within radius of xy."""
    for _ in range(MAX_ADVANCE):
        nxt = nxt + ((nxt < n) & (jnp.linalg.norm(wps[jnp.minimum(nxt, n - 1)] - xy) <= radius))
    return nxt


def _remaining(ts: PFState, xy: jax.Array) -> jax.Array:
    """Path length still to go from xy [m]: to the next waypoint, then along the path."""
    i = jnp.minimum(ts.next_wp, ts.n_waypoints - 1)
    return jnp.where(ts.next_wp >= ts.n_waypoints, 0.0, jnp.linalg.norm(ts.waypoints[i] - xy) + ts.arc[i])


def init(cfg: EnvConfig, params: EnvParams, scenario: Scenario) -> PFState:
    """Task state at the start pose: waypoint 0 (the start) counts as reached."""
    if cfg.pf_targets == "vertices":
        wps, n, arc = vertex_waypoints(scenario.path, scenario.path_len, cfg.max_waypoints)
    else:
        wps, n, arc = densify(scenario.path, scenario.path_len, params.wp_spacing, cfg.max_waypoints)
    ewps, ne, _ = densify(scenario.path, scenario.path_len, params.eval_wp_spacing, cfg.max_waypoints)
    xy = scenario.pose[:2]
    ts = PFState(waypoints=wps, n_waypoints=n, next_wp=_advance(wps, n, jnp.int32(0), xy, params.wp_radius), arc=arc,
                 eval_waypoints=ewps, n_eval=ne, next_eval=_advance(ewps, ne, jnp.int32(0), xy, params.eval_wp_radius),
                 remaining=jnp.float32(0.0))
    return ts._replace(remaining=_remaining(ts, xy))


def update(cfg: EnvConfig, params: EnvParams, ts: PFState, pose: jax.Array, action: jax.Array,
           gap: jax.Array, collided: jax.Array) -> tuple[PFState, dict, jax.Array, jax.Array, jax.Array]:
    """(task state, unweighted reward terms, path end reached, true objective, success) after a step to pose."""
    xy = pose[:2]
    nxt = _advance(ts.waypoints, ts.n_waypoints, ts.next_wp, xy, params.wp_radius)
    nev = jnp.where(collided, ts.next_eval, _advance(ts.eval_waypoints, ts.n_eval, ts.next_eval, xy, params.eval_wp_radius))
    ts = ts._replace(next_wp=nxt, next_eval=nev)
    remaining = _remaining(ts, xy)
    finished = nxt >= ts.n_waypoints
    i = jnp.minimum(nxt, ts.n_waypoints - 1)
    terms = {
        "step": jnp.float32(1.0),
        "dist": jnp.where(finished, 0.0, jnp.linalg.norm(ts.waypoints[i] - xy)),
        "collision": collided.astype(jnp.float32),
        "clearance": (gap < params.clearance_dist).astype(jnp.float32),
        "progress": ts.remaining - remaining,
        "goal": finished.astype(jnp.float32),
    }
    objective = (nev - 1).astype(jnp.float32) / jnp.maximum(ts.n_eval - 1, 1).astype(jnp.float32)
    return ts._replace(remaining=remaining), terms, finished, objective, nev >= ts.n_eval


def observe_goal(cfg: EnvConfig, ts: PFState, pose_est: jax.Array) -> jax.Array:
    """(2 * n_partial,) (distance [m], bearing [rad]) of the next n_partial unreached waypoints."""
    idx = jnp.minimum(ts.next_wp + jnp.arange(cfg.n_partial), ts.n_waypoints - 1)
    return polar(ts.waypoints[idx], pose_est).reshape(-1)
