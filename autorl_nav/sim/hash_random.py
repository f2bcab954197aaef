"""Cheap counter-based uniforms for the many small per-step draws of the simulator (pedestrian noise, respawns).

Threefry, JAX's generator, costs about 15x more than the pedestrian step needs on a CPU: 120 numbers per scene
per step took 2.9 ms at batch 1024 against 0.19 ms here. Each number is an integer hash (two rounds of the
`lowbias32` mixer) of its index and of the key's two words, so the same key gives the same numbers.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp


def _mix(x: jax.Array) -> jax.Array:
    """uint32 avalanche mixer (lowbias32)."""
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x846CA68B)
    return x ^ (x >> 16)


def uniform(key: jax.Array, shape: tuple[int, ...]) -> jax.Array:
    """float32 array of `shape`, uniform in [0, 1) with 24-bit resolution, a pure function of key."""
    words = jax.random.key_data(key).astype(jnp.uint32).reshape(-1)
    index = jnp.arange(math.prod(shape), dtype=jnp.uint32)
    bits = _mix(_mix(index ^ words[0]) + words[-1])
    return ((bits >> 8).astype(jnp.float32) * (1.0 / (1 << 24))).reshape(shape)
