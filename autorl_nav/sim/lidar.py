"""1D lidar: exact grid ray casting, accelerated by the sector skip fields, plus circles (pedestrians)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from autorl_nav.sim.beams import beam_angles  # noqa: F401  (re-exported: the lidar's layout)
from autorl_nav.sim.grid import World

_EPS_CELLS = 1e-4  # step just past a cell boundary [cells]
_NEIGHBOURS = np.array([(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1)], np.int32)  # (9, 2); NumPy: importing starts no JAX backend


def cast_rays(world: World, xy: jax.Array, angles: jax.Array, max_range: float, iters: int) -> jax.Array:
    """(N,) range [m] from point xy (2,) [m] along absolute angles (N,) [rad] to the first obstacle cell.

    Each iteration either skips by the sector field's safe distance or, next to obstacles, steps to the
    next cell boundary (an Amanatides-Woo traversal step), so the result is exact once it converges;
    a ray that has not converged after `iters` iterations reports the distance reached so far.
    """
    sectors, h, w = world.sector_dist.shape
    table = world.sector_dist.reshape(-1)
    g = (xy - world.origin) / world.resolution
    dx, dy = jnp.cos(angles), jnp.sin(angles)
    sdx = jnp.where(jnp.abs(dx) < 1e-9, jnp.copysign(1e-9, dx), dx)
    sdy = jnp.where(jnp.abs(dy) < 1e-9, jnp.copysign(1e-9, dy), dy)
    wrapped = jnp.mod(angles + jnp.pi, 2 * jnp.pi)
    base = jnp.clip((wrapped * (sectors / (2 * jnp.pi))).astype(jnp.int32), 0, sectors - 1) * (h * w)
    t_max = max_range / world.resolution
    step_x, step_y = (dx > 0).astype(jnp.float32), (dy > 0).astype(jnp.float32)

    def body(_, t):
        px, py = g[0] + t * dx, g[1] + t * dy
        cx, cy = jnp.floor(px), jnp.floor(py)
        ix = jnp.clip(cx.astype(jnp.int32), 0, w - 1)
        iy = jnp.clip(cy.astype(jnp.int32), 0, h - 1)
        skip = table[base + iy * w + ix]
        to_edge = jnp.minimum((cx + step_x - px) / sdx, (cy + step_y - py) / sdy) + _EPS_CELLS
        advance = jnp.maximum(skip.astype(jnp.float32), to_edge)
        return jnp.where(skip == 255, t, jnp.minimum(t + advance, t_max))

    t = jax.lax.fori_loop(0, iters, body, jnp.zeros_like(angles))
    return jnp.minimum(t * world.resolution, max_range)


def circle_ranges(xy: jax.Array, angles: jax.Array, centers: jax.Array, radii: jax.Array, active: jax.Array,
                  max_range: float) -> jax.Array:
    """(N,) range [m] from xy (2,) along angles (N,) to the nearest active circle (M, 2), (M,) [m]; max_range if none."""
    rx, ry = centers[:, 0] - xy[0], centers[:, 1] - xy[1]  # (M,) each; components apart, no (N, 2) @ (2, M)
    b = jnp.cos(angles)[:, None] * rx + jnp.sin(angles)[:, None] * ry  # (N, M) distance to the closest approach
    c = rx * rx + ry * ry - radii**2  # (M,) > 0 outside the circle
    disc = b * b - c
    t = b - jnp.sqrt(jnp.maximum(disc, 0.0))
    hit = active & (disc >= 0) & ((t >= 0) | (c <= 0))
    t = jnp.where(c <= 0, 0.0, t)
    return jnp.min(jnp.where(hit, t, max_range), axis=-1, initial=max_range)


def _square_offsets(world: World, xy: jax.Array) -> jax.Array:
    """(9, 2) offsets (x, y) [cells] to xy from the nearest point of the obstacle square nearest to each of the
    3 x 3 cells around it (zero inside a square)."""
    _, h, w = world.sector_dist.shape
    g = (xy - world.origin) / world.resolution
    ix = jnp.clip(jnp.floor(g[0]).astype(jnp.int32) + _NEIGHBOURS[:, 1], 0, w - 1)
    iy = jnp.clip(jnp.floor(g[1]).astype(jnp.int32) + _NEIGHBOURS[:, 0], 0, h - 1)
    return _offset_from_square(g, world.nearest[iy, ix].astype(jnp.float32))


def _offset_from_square(g: jax.Array, cell: jax.Array) -> jax.Array:
    """(..., 2) offsets (x, y) [cells] to grid point g (2,) from the nearest point of the squares of cells (..., 2)
    given as (iy, ix); zero inside a square."""
    return jnp.stack([g[0] - jnp.clip(g[0], cell[..., 1], cell[..., 1] + 1.0),
                      g[1] - jnp.clip(g[1], cell[..., 0], cell[..., 0] + 1.0)], -1)


def obstacle_distance(world: World, xy: jax.Array) -> jax.Array:
    """() distance from point xy (2,) [m] to the nearest obstacle square among those nearest to the 3 x 3
    cells around it (exact but in rare corner cases, where it can exceed the truth by a fraction of a cell) [m]."""
    off = _square_offsets(world, xy)
    return jnp.min(jnp.hypot(off[:, 0], off[:, 1])) * world.resolution


def obstacle_vector(world: World, xy: jax.Array) -> jax.Array:
    """(2,) vector [m] to xy (2,) from the nearest obstacle point (as obstacle_distance finds it); its norm is
    that distance and its direction the distance field's gradient."""
    off = _square_offsets(world, xy)
    return off[jnp.argmin(jnp.sum(off * off, -1))] * world.resolution


def cell_obstacle_vector(world: World, xy: jax.Array) -> jax.Array:
    """(2,) like obstacle_vector, from the obstacle square nearest to xy's own cell centre only (one lookup
    instead of nine; off by at most a fraction of a cell near corners) [m]."""
    _, h, w = world.sector_dist.shape
    g = (xy - world.origin) / world.resolution
    cell = world.nearest[jnp.clip(jnp.floor(g[1]).astype(jnp.int32), 0, h - 1),
                         jnp.clip(jnp.floor(g[0]).astype(jnp.int32), 0, w - 1)].astype(jnp.float32)
    return _offset_from_square(g, cell) * world.resolution
