"""Pedestrians: the social force model (Helbing & Molnar 1995) with route guidance, for one scene (vmap outside).

Each pedestrian a is a disc with position r_a and velocity v_a. Its acceleration is the sum of
- driving:  (v0_a e_a - v_a) / tau, e_a the unit vector to its next route waypoint, v0_a its desired speed;
- others:   sum_b w(e_a, -f_ab) f_ab,  f_ab = -grad_{r_ab} V0 exp(-b / sigma), with b the semi-minor axis of the
            ellipse through r_b that is stretched along b's step:  2b = sqrt((|r_ab| + |r_ab - s_b e_b|)^2 - s_b^2),
            s_b = |v_b| dt_step;  w = 1 when -f_ab lies within the view angle phi of e_a, else c (eq. 4);
- the wall: -grad U0 exp(-|r_aB| / R), r_aB from the nearest wall point (the map's distance field) to r_a;
- the robot: the same term as another pedestrian, with the robot's speed and heading and its own V0 and sigma;
- fluctuations: white noise, the paper's term for random variations of behaviour (it breaks head-on deadlocks).
Velocities are capped at vmax_factor * v0_a, then positions advance (semi-implicit Euler) in sub-steps. A move
that would bring a centre closer than `wall_stop` to a wall is not made (its velocity is zeroed).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from autorl_nav.sim.grid import World
from autorl_nav.sim.lidar import obstacle_vector

_EPS = 1e-6


class SocialForceParams(NamedTuple):
    """Traced model parameters, () float32 each."""

    radius: jax.Array  # disc radius [m]
    speed_mean: jax.Array  # mean desired speed v0 [m/s]
    speed_std: jax.Array  # spread of desired speeds [m/s]
    vmax_factor: jax.Array  # speed cap as a multiple of v0 [1]
    tau: jax.Array  # relaxation time [s]
    v0: jax.Array  # pedestrian potential strength V0 [m^2/s^2]
    sigma: jax.Array  # pedestrian potential range [m]
    step_time: jax.Array  # dt_step of the ellipse [s]
    cos_phi: jax.Array  # cosine of half the view angle [1]
    out_of_view: jax.Array  # c, weight of what is behind [1]
    u0: jax.Array  # wall potential strength U0 [m^2/s^2]
    wall_range: jax.Array  # R, wall potential range [m]
    robot_v0: jax.Array  # robot potential strength [m^2/s^2]
    robot_sigma: jax.Array  # robot potential range [m]
    waypoint_radius: jax.Array  # a route waypoint counts as passed within this distance [m]
    lookahead: jax.Array  # pedestrians head this far ahead of their projection on the route [m]
    fluctuation: jax.Array  # std of the random fluctuation force, per sub-step [m/s^2]
    wall_stop: jax.Array  # no move brings a centre closer than this to a wall [m]


class Crowd(NamedTuple):
    """Pedestrian state of one scene; M = the static slot count."""

    pos: jax.Array  # (M, 2) [m]
    vel: jax.Array  # (M, 2) [m/s]
    speed0: jax.Array  # (M,) desired speed [m/s]
    radius: jax.Array  # (M,) disc radius [m]
    src: jax.Array  # (M,) int32 route start node
    dst: jax.Array  # (M,) int32 route end node
    wp: jax.Array  # (M,) int32 index of the next waypoint on routes[src, dst]
    active: jax.Array  # (M,) bool: this slot walks, is seen and can be hit


# --- forces (pure functions of positions and velocities; tests compare them with references) ----------------
def driving_force(vel: jax.Array, direction: jax.Array, speed0: jax.Array, tau: jax.Array) -> jax.Array:
    """(M, 2) acceleration toward the desired velocity [m/s^2]; vel, direction (M, 2), speed0 (M,)."""
    return (speed0[:, None] * direction - vel) / tau


def ellipse_repulsion(r_ab: jax.Array, step_b: jax.Array, e_b: jax.Array, v0: jax.Array, sigma: jax.Array) -> jax.Array:
    """(..., 2) f_ab = -grad_{r_ab} V0 exp(-b / sigma) [m/s^2]; r_ab = r_a - r_b (..., 2), step_b = |v_b| dt (...), e_b (..., 2)."""
    y = r_ab - step_b[..., None] * e_b
    n1 = jnp.sqrt(jnp.sum(r_ab**2, -1) + _EPS**2)
    n2 = jnp.sqrt(jnp.sum(y**2, -1) + _EPS**2)
    b = 0.5 * jnp.sqrt(jnp.maximum((n1 + n2) ** 2 - step_b**2, _EPS**2))
    db = (n1 + n2)[..., None] * (r_ab / n1[..., None] + y / n2[..., None]) / (4.0 * b[..., None])
    return (v0 / sigma * jnp.exp(-b / sigma))[..., None] * db


def view_weight(e_a: jax.Array, f_ab: jax.Array, cos_phi: jax.Array, out_of_view: jax.Array) -> jax.Array:
    """(...,) w(e_a, -f_ab): 1 where the source of f_ab (along -f_ab) is within the view angle of e_a (..., 2), else c."""
    toward = -f_ab
    seen = jnp.sum(e_a * toward, -1) >= jnp.sqrt(jnp.sum(toward**2, -1)) * cos_phi
    return jnp.where(seen, 1.0, out_of_view)


def wall_repulsion(r_aB: jax.Array, u0: jax.Array, wall_range: jax.Array) -> jax.Array:
    """(..., 2) -grad U0 exp(-|r_aB| / R) [m/s^2]; r_aB (..., 2) from the nearest wall point to the pedestrian."""
    d = jnp.sqrt(jnp.sum(r_aB**2, -1) + _EPS**2)
    return (u0 / wall_range * jnp.exp(-d / wall_range) / d)[..., None] * r_aB


def social_accelerations(crowd: Crowd, direction: jax.Array, walls: jax.Array, robot_xy: jax.Array,
                         robot_vel: jax.Array, p: SocialForceParams) -> dict[str, jax.Array]:
    """{'driving', 'pedestrians', 'walls', 'robot'}: (M, 2) accelerations [m/s^2] of each term.

    direction (M, 2) unit vectors to the next waypoints; walls (M, 2) r_aB; robot_vel (2,) world velocity [m/s].
    """
    m = crowd.pos.shape[0]
    r_ab = crowd.pos[:, None, :] - crowd.pos[None, :, :]  # (M, M, 2)
    step_b = jnp.sqrt(jnp.sum(crowd.vel**2, -1) + _EPS**2) * p.step_time
    f_ab = ellipse_repulsion(r_ab, jnp.broadcast_to(step_b[None, :], (m, m)),
                             jnp.broadcast_to(direction[None], (m, m, 2)), p.v0, p.sigma)
    pair = crowd.active[:, None] & crowd.active[None, :] & ~jnp.eye(m, dtype=bool)
    w = view_weight(direction[:, None, :], f_ab, p.cos_phi, p.out_of_view)
    peds = jnp.sum(jnp.where(pair[..., None], w[..., None] * f_ab, 0.0), axis=1)
    speed_r = jnp.sqrt(jnp.sum(robot_vel**2) + _EPS**2)
    e_r = robot_vel / speed_r
    f_ar = ellipse_repulsion(crowd.pos - robot_xy, jnp.full((m,), speed_r * p.step_time), jnp.broadcast_to(e_r, (m, 2)),
                             p.robot_v0, p.robot_sigma)
    robot = view_weight(direction, f_ar, p.cos_phi, p.out_of_view)[:, None] * f_ar
    return {"driving": driving_force(crowd.vel, direction, crowd.speed0, p.tau), "pedestrians": peds,
            "walls": wall_repulsion(walls, p.u0, p.wall_range), "robot": robot}


# --- routes and stepping --------------------------------------------------------------------------------------
def _segment(crowd: Crowd, world: World) -> tuple[jax.Array, jax.Array]:
    """(M, 2), (M, 2): the route vertices before and at each pedestrian's next waypoint [m]."""
    route = world.ped_routes[crowd.src, crowd.dst]  # (M, R, 2)
    take = lambda i: jnp.take_along_axis(route, i[:, None, None], axis=1)[:, 0]
    return take(crowd.wp - 1), take(crowd.wp)


def _along(pos: jax.Array, a: jax.Array, b: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Projection of pos (M, 2) on segments a -> b: (M,) fraction t (unclipped), (M,) length [m], (M, 2) unit direction."""
    ab = b - a
    length = jnp.sqrt(jnp.sum(ab**2, -1) + _EPS**2)
    u = ab / length[:, None]
    return jnp.sum((pos - a) * u, -1) / length, length, u


def _target(crowd: Crowd, world: World, lookahead: jax.Array) -> jax.Array:
    """(M, 2) where each pedestrian heads: `lookahead` [m] beyond its projection on the current route segment,
    but not past the segment's end, so that one pushed off the route steers back to it [m]."""
    a, b = _segment(crowd, world)
    t, length, u = _along(crowd.pos, a, b)
    s = jnp.clip(t, 0.0, 1.0) * length
    return a + jnp.minimum(s + lookahead, length)[:, None] * u


def _next_node(key: jax.Array, src: jax.Array, world: World) -> jax.Array:
    """(M,) int32 a random node with a route from each src (M,)."""
    ok = world.ped_route_len[src] > 0  # (M, K)
    return jax.random.categorical(key, jnp.where(ok, 0.0, -jnp.inf), axis=-1).astype(jnp.int32)


def _advance_routes(key: jax.Array, crowd: Crowd, world: World, p: SocialForceParams) -> Crowd:
    """Pass a waypoint once within waypoint_radius of it (the route's end: within lookahead) or beyond it along the
    segment; at a route's end start a route to a new random node."""
    a, b = _segment(crowd, world)
    t, _, _ = _along(crowd.pos, a, b)
    n = world.ped_route_len[crowd.src, crowd.dst]
    reach = jnp.where(crowd.wp == n - 1, p.lookahead, p.waypoint_radius)
    near = (jnp.sum((b - crowd.pos) ** 2, -1) < reach**2) | (t >= 1.0)
    wp = crowd.wp + near.astype(jnp.int32)
    arrived = wp >= n
    fresh = _next_node(key, crowd.dst, world)
    return crowd._replace(src=jnp.where(arrived, crowd.dst, crowd.src), dst=jnp.where(arrived, fresh, crowd.dst),
                          wp=jnp.where(arrived, 1, wp))


def crowd_step(key: jax.Array, crowd: Crowd, world: World, robot_xy: jax.Array, robot_vel: jax.Array,
               p: SocialForceParams, dt: float, substeps: int) -> Crowd:
    """The crowd after one control period dt [s] in `substeps` equal sub-steps; the robot (2,), (2,) is held fixed."""
    h = dt / substeps

    def sub(c: Crowd, k: jax.Array) -> tuple[Crowd, None]:
        k_route, k_noise = jax.random.split(k)
        c = _advance_routes(k_route, c, world, p)
        to = _target(c, world, p.lookahead) - c.pos
        direction = to / jnp.sqrt(jnp.sum(to**2, -1, keepdims=True) + _EPS**2)
        walls = jax.vmap(lambda xy: obstacle_vector(world, xy))(c.pos)
        acc = sum(social_accelerations(c, direction, walls, robot_xy, robot_vel, p).values())
        acc = acc + p.fluctuation * jax.random.normal(k_noise, acc.shape)
        vel = c.vel + h * acc
        speed = jnp.sqrt(jnp.sum(vel**2, -1) + _EPS**2)
        vel = vel * jnp.minimum(1.0, p.vmax_factor * c.speed0 / speed)[:, None]
        pos = c.pos + h * vel
        blocked = jax.vmap(lambda xy: jnp.sqrt(jnp.sum(obstacle_vector(world, xy) ** 2)))(pos) < p.wall_stop
        keep = ~c.active | blocked
        return c._replace(pos=jnp.where(keep[:, None], c.pos, pos),
                          vel=jnp.where(keep[:, None], jnp.zeros_like(vel), vel)), None

    crowd, _ = jax.lax.scan(sub, crowd, jax.random.split(key, substeps))
    return crowd


def crowd_reset(key: jax.Array, n_slots: int, count: jax.Array, world: World, avoid_xy: jax.Array,
                clear: float, p: SocialForceParams) -> Crowd:
    """A crowd of `count` active pedestrians (of n_slots) spread along random routes, each at least `clear` [m]
    from the points avoid_xy (A, 2) where one can be found among 8 tries; walking at its desired speed."""
    k_src, k_dst, k_pos, k_speed = jax.random.split(key, 4)
    tries = 8
    n_nodes = world.ped_nodes.shape[0]
    src = jax.random.randint(k_src, (tries, n_slots), 0, n_nodes)
    dst = jax.vmap(lambda k, s: _next_node(k, s, world))(jax.random.split(k_dst, tries), src)
    n = world.ped_route_len[src, dst]  # (tries, M) >= 2
    u = jax.random.uniform(k_pos, (tries, n_slots)) * (n - 1).astype(jnp.float32)
    seg = jnp.clip(jnp.floor(u).astype(jnp.int32), 0, n - 2)
    a, b = world.ped_routes[src, dst, seg], world.ped_routes[src, dst, seg + 1]
    pos = a + (u - seg)[..., None] * (b - a)
    gap = jnp.min(jnp.sqrt(jnp.sum((pos[:, :, None] - avoid_xy) ** 2, -1)), axis=-1)  # (tries, M)
    pick = jnp.argmax(jnp.concatenate([gap >= clear, jnp.ones((1, n_slots), bool)]), axis=0)
    pick = jnp.minimum(pick, tries - 1)
    take = lambda x: jnp.take_along_axis(x, pick.reshape((1, n_slots) + (1,) * (x.ndim - 2)), axis=0)[0]
    src, dst, pos, wp, a, b = take(src), take(dst), take(pos), take(seg + 1), take(a), take(b)
    speed0 = jnp.maximum(p.speed_mean + p.speed_std * jax.random.normal(k_speed, (n_slots,)), 0.1)
    to = b - a
    vel = speed0[:, None] * to / jnp.sqrt(jnp.sum(to**2, -1, keepdims=True) + _EPS**2)
    return Crowd(pos=pos, vel=vel, speed0=speed0, radius=jnp.full((n_slots,), p.radius), src=src, dst=dst, wp=wp, active=jnp.arange(n_slots) < count)
