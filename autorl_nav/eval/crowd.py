"""Crowd liveness: do the pedestrians of a building keep walking, off the walls and off each other?"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from autorl_nav.sim.grid import World
from autorl_nav.sim.lidar import obstacle_distance
from autorl_nav.sim.pedestrians import SocialForceParams, crowd_reset, crowd_step

_FAR = np.array([1e4, 1e4], np.float32)  # the robot, out of the way (NumPy: importing starts no JAX backend)


def crowd_liveness(world: World, p: SocialForceParams, n: int = 40, steps: int = 500, dt: float = 0.2,
                   substeps: int = 2, seed: int = 0) -> dict[str, float]:
    """Statistics of n pedestrians walking `steps` control periods without a robot: median and mean speed [m/s],
    the fraction of pedestrian-steps below 0.1 m/s, the smallest centre-to-wall distance [m], the fraction of
    pedestrian-steps whose disc touches a wall, and the fraction of pair-steps whose discs overlap."""
    key_reset, key_walk = jax.random.split(jax.random.key(seed))
    crowd = crowd_reset(key_reset, n, jnp.int32(n), world, _FAR[None], 1.0, p)

    def body(c, k):
        c = crowd_step(k, c, world, _FAR, jnp.zeros(2), p, dt, substeps)
        d = jnp.linalg.norm(c.pos[:, None] - c.pos[None], axis=-1) + 1e3 * jnp.eye(n)
        wall = jax.vmap(lambda xy: obstacle_distance(world, xy))(c.pos)
        return c, (jnp.linalg.norm(c.vel, axis=-1), wall, jnp.sum(d < c.radius[:, None] + c.radius[None]) / 2)

    walk = jax.jit(lambda c, k: jax.lax.scan(body, c, jax.random.split(k, steps))[1])
    speed, wall, overlaps = (np.asarray(a) for a in walk(crowd, key_walk))
    return {"median_speed": float(np.median(speed)), "mean_speed": float(speed.mean()),
            "stopped_fraction": float((speed < 0.1).mean()), "min_wall_distance": float(wall.min()),
            "wall_touch_fraction": float((wall < float(p.radius)).mean()),
            "overlap_fraction": float(overlaps.sum() / (steps * n * (n - 1) / 2)), "max_speed": float(speed.max())}
