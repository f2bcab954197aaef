"""Helpers the tasks share: sampling free positions and polar target observations."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from autorl_nav.sim.grid import World, n_buildings
from autorl_nav.sim.robot import wrap_angle


def sample_building(key: jax.Array, world: World) -> jax.Array:
    """() int32 a building of the world's pool, in proportion to world.building_weights (0, drawing nothing, in a
    world of one building)."""
    if n_buildings(world) == 1:
        return jnp.int32(0)
    return jax.random.categorical(jax.random.fold_in(key, 0xB1D6), jnp.log(world.building_weights)).astype(jnp.int32)


def sample_free_points(key: jax.Array, world: World, n: int, building: jax.Array) -> jax.Array:
    """(n, 2) uniform random points [m] inside cells of the building's start region (the robot's disc fits anywhere
    there)."""
    k_cell, k_jit = jax.random.split(key)
    w = world.sector_dist.shape[2]
    idx = world.free_cells[world.free_start[building] + jax.random.randint(k_cell, (n,), 0, world.n_free[building])]
    cells = jnp.stack([idx % w, idx // w], -1).astype(jnp.float32)
    return world.origin + (cells + jax.random.uniform(k_jit, (n, 2))) * world.resolution


def in_region(world: World, xy: jax.Array) -> jax.Array:
    """(...,) bool: points (..., 2) [m] lie in start-region cells."""
    h, w = world.region.shape
    g = jnp.floor((xy - world.origin) / world.resolution).astype(jnp.int32)
    inside = (g[..., 0] >= 0) & (g[..., 0] < w) & (g[..., 1] >= 0) & (g[..., 1] < h)
    return inside & world.region[jnp.clip(g[..., 1], 0, h - 1), jnp.clip(g[..., 0], 0, w - 1)]


def polar(targets: jax.Array, pose: jax.Array) -> jax.Array:
    """(K, 2) (distance [m], bearing [rad]) of targets (K, 2) [m] seen from pose (3,) [m, m, rad]."""
    rel = targets - pose[:2]
    return jnp.stack([jnp.hypot(rel[:, 0], rel[:, 1]), wrap_angle(jnp.arctan2(rel[:, 1], rel[:, 0]) - pose[2])], -1)


def random_heading(key: jax.Array) -> jax.Array:
    """() uniform heading in [-pi, pi) [rad]."""
    return jax.random.uniform(key, (), minval=-jnp.pi, maxval=jnp.pi)
