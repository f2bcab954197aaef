"""Differential-drive (unicycle) kinematics of a disc robot."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def wrap_angle(a: jax.Array) -> jax.Array:
    """Angle(s) wrapped to [-pi, pi) [rad]."""
    return jnp.mod(a + jnp.pi, 2 * jnp.pi) - jnp.pi


def unicycle_step(pose: jax.Array, v: jax.Array, omega: jax.Array, dt: float) -> jax.Array:
    """(3,) pose [m, m, rad] after driving at v [m/s] and omega [rad/s] for dt [s] (exact arc)."""
    x, y, th = pose
    dth = omega * dt
    # chord of the arc: length v dt sinc(dth / 2), direction th + dth / 2
    chord = v * dt * jnp.sinc(dth / (2 * jnp.pi))
    mid = th + dth / 2
    return jnp.stack([x + chord * jnp.cos(mid), y + chord * jnp.sin(mid), wrap_angle(th + dth)])


def clip_action(action: jax.Array, v_min: float, v_max: float, w_max: float) -> jax.Array:
    """(2,) (v [m/s], omega [rad/s]) clipped to the robot's bounds."""
    return jnp.stack([jnp.clip(action[0], v_min, v_max), jnp.clip(action[1], -w_max, w_max)])
