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

from autorl_nav.sim import hash_random
from autorl_nav.sim.grid import World
from autorl_nav.sim.lidar import cell_obstacle_vector

_EPS = 1e-6
_SQRT3 = 3.0**0.5  # uniform noise on [-sqrt 3, sqrt 3] has std 1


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


def sq_norm(v: jax.Array) -> jax.Array:
    """(...) squared length of v (..., 2); as a sum of two products (XLA CPU reduces a trailing axis of 2 slowly)."""
    return v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1]


def _dot(a: jax.Array, b: jax.Array) -> jax.Array:
    """(...) dot products of a, b (..., 2)."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]


# --- forces (pure functions of positions and velocities; tests compare them with references) ----------------
def driving_force(vel: jax.Array, direction: jax.Array, speed0: jax.Array, tau: jax.Array) -> jax.Array:
    """(M, 2) acceleration toward the desired velocity [m/s^2]; vel, direction (M, 2), speed0 (M,)."""
    return (speed0[:, None] * direction - vel) / tau


def ellipse_repulsion(rx, ry, step_b, ex, ey, v0, sigma) -> tuple[jax.Array, jax.Array]:
    """(fx, fy) of f_ab = -grad_{r_ab} V0 exp(-b / sigma) [m/s^2], from the components of r_ab = r_a - r_b [m] and
    of e_b, and step_b = |v_b| dt [m]; all of one shape (components apart: a trailing axis of 2 does not vectorize)."""
    yx, yy = rx - step_b * ex, ry - step_b * ey
    n1 = jnp.sqrt(rx * rx + ry * ry + _EPS**2)
    n2 = jnp.sqrt(yx * yx + yy * yy + _EPS**2)
    b = 0.5 * jnp.sqrt(jnp.maximum((n1 + n2) ** 2 - step_b**2, _EPS**2))
    scale = v0 / sigma * jnp.exp(-b / sigma) * (n1 + n2) / (4.0 * b)
    return scale * (rx / n1 + yx / n2), scale * (ry / n1 + yy / n2)


def view_weight(ex, ey, fx, fy, cos_phi, out_of_view) -> jax.Array:
    """w(e_a, -f_ab): 1 where the source of f_ab (along -f_ab) is within the view angle of e_a, else c.
    The test -e.f >= |f| cos(phi) is made on squares (no square root)."""
    ahead = -(ex * fx + ey * fy)
    square, bound = ahead * ahead, (fx * fx + fy * fy) * (cos_phi * cos_phi)
    seen = jnp.where(cos_phi >= 0, (ahead >= 0) & (square >= bound), (ahead >= 0) | (square <= bound))
    return jnp.where(seen, 1.0, out_of_view)


def wall_repulsion(r_aB: jax.Array, u0: jax.Array, wall_range: jax.Array) -> jax.Array:
    """(..., 2) -grad U0 exp(-|r_aB| / R) [m/s^2]; r_aB (..., 2) from the nearest wall point to the pedestrian."""
    d = jnp.sqrt(sq_norm(r_aB) + _EPS**2)
    return (u0 / wall_range * jnp.exp(-d / wall_range) / d)[..., None] * r_aB


def social_accelerations(crowd: Crowd, direction: jax.Array, walls: jax.Array, robot_xy: jax.Array,
                         robot_vel: jax.Array, p: SocialForceParams) -> dict[str, jax.Array]:
    """{'driving', 'pedestrians', 'walls', 'robot'}: (M, 2) accelerations [m/s^2] of each term.

    direction (M, 2) unit vectors to the next waypoints; walls (M, 2) r_aB; robot_vel (2,) world velocity [m/s].
    Every pair is computed densely: on XLA CPU an (M, M) broadcast is faster than gathering nearest neighbours.
    """
    m = crowd.pos.shape[0]
    x, y, dx, dy = crowd.pos[:, 0], crowd.pos[:, 1], direction[:, 0], direction[:, 1]
    step_b = jnp.sqrt(sq_norm(crowd.vel) + _EPS**2) * p.step_time  # (M,)
    fx, fy = ellipse_repulsion(x[:, None] - x[None], y[:, None] - y[None], step_b[None], dx[None], dy[None], p.v0,
                               p.sigma)  # (M, M): row a, column b
    pair = crowd.active[:, None] & crowd.active[None, :] & ~jnp.eye(m, dtype=bool)
    w = jnp.where(pair, view_weight(dx[:, None], dy[:, None], fx, fy, p.cos_phi, p.out_of_view), 0.0)
    peds = jnp.stack([jnp.sum(w * fx, 1), jnp.sum(w * fy, 1)], -1)
    speed_r = jnp.sqrt(sq_norm(robot_vel) + _EPS**2)
    e_r = robot_vel / speed_r
    rx, ry = ellipse_repulsion(x - robot_xy[0], y - robot_xy[1], speed_r * p.step_time, e_r[0], e_r[1], p.robot_v0,
                               p.robot_sigma)
    robot = (view_weight(dx, dy, rx, ry, p.cos_phi, p.out_of_view)[:, None] * jnp.stack([rx, ry], -1))
    return {"driving": driving_force(crowd.vel, direction, crowd.speed0, p.tau), "pedestrians": peds,
            "walls": wall_repulsion(walls, p.u0, p.wall_range), "robot": robot}


# --- routes and stepping --------------------------------------------------------------------------------------
def _vertex(world: World, src: jax.Array, dst: jax.Array, i: jax.Array) -> jax.Array:
    """(..., 2) vertex i of the route src -> dst [m] (one flat gather)."""
    _, q, r, _ = world.ped_routes.shape
    return world.ped_routes.reshape(-1, 2)[(src * q + dst % q) * r + i]


def _segment(crowd: Crowd, world: World) -> tuple[jax.Array, jax.Array]:
    """(M, 2), (M, 2): the route vertices before and at each pedestrian's next waypoint [m]."""
    return _vertex(world, crowd.src, crowd.dst, crowd.wp - 1), _vertex(world, crowd.src, crowd.dst, crowd.wp)


def _along(pos: jax.Array, a: jax.Array, b: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Projection of pos (M, 2) on segments a -> b: (M,) fraction t (unclipped), (M,) length [m], (M, 2) unit direction."""
    ab = b - a
    length = jnp.sqrt(sq_norm(ab) + _EPS**2)
    u = ab / length[:, None]
    return _dot(pos - a, u) / length, length, u


def _heading(pos: jax.Array, a: jax.Array, b: jax.Array, lookahead: jax.Array) -> jax.Array:
    """(M, 2) unit vectors toward `lookahead` [m] beyond each projection on its segment a -> b, but not past the
    segment's end, so that one pushed off the route steers back to it."""
    t, length, u = _along(pos, a, b)
    to = a + jnp.minimum(jnp.clip(t, 0.0, 1.0) * length + lookahead, length)[:, None] * u - pos
    return to / jnp.sqrt(sq_norm(to) + _EPS**2)[..., None]


def _next_node(u: jax.Array, src: jax.Array, back: jax.Array, world: World) -> jax.Array:
    """(...) int32 a random other node from src, u uniform in [0, 1); `back` (a node with a route from src) where
    the drawn one has none."""
    q = world.ped_routes.shape[1]
    node = (src + 1 + jnp.minimum(jnp.floor(u * (q - 1)).astype(jnp.int32), q - 2)) % q + src // q * q
    return jnp.where(world.ped_route_len[src, node % q] > 0, node, back)


def _advance_routes(u: jax.Array, crowd: Crowd, a: jax.Array, b: jax.Array, world: World,
                    p: SocialForceParams) -> Crowd:
    """Pass the waypoint b once within waypoint_radius of it (the route's end: within lookahead) or beyond it along
    the segment a -> b; at a route's end start a route to a new random node (u (M,) uniform in [0, 1))."""
    t, _, _ = _along(crowd.pos, a, b)
    n = world.ped_route_len[crowd.src, crowd.dst % world.ped_routes.shape[1]]
    reach = jnp.where(crowd.wp == n - 1, p.lookahead, p.waypoint_radius)
    near = (sq_norm(b - crowd.pos) < reach**2) | (t >= 1.0)
    wp = crowd.wp + near.astype(jnp.int32)
    arrived = wp >= n
    fresh = _next_node(u, crowd.dst, crowd.src, world)
    return crowd._replace(src=jnp.where(arrived, crowd.dst, crowd.src), dst=jnp.where(arrived, fresh, crowd.dst),
                          wp=jnp.where(arrived, 1, wp))


def crowd_step(key: jax.Array, crowd: Crowd, world: World, robot_xy: jax.Array, robot_vel: jax.Array,
               p: SocialForceParams, dt: float, substeps: int) -> Crowd:
    """The crowd after one control period dt [s] in `substeps` equal sub-steps; the robot (2,), (2,) is held fixed.
    The fluctuation is uniform noise of std `fluctuation` per component (hash_random: threefry would cost more
    than the forces)."""
    h = dt / substeps
    wall_vectors = jax.vmap(lambda xy: cell_obstacle_vector(world, xy))

    def sub(carry: tuple[Crowd, jax.Array], u: jax.Array) -> tuple[tuple[Crowd, jax.Array], None]:
        c, walls = carry
        a, b = _segment(c, world)
        acc = sum(social_accelerations(c, _heading(c.pos, a, b, p.lookahead), walls, robot_xy, robot_vel, p).values())
        acc = acc + p.fluctuation * _SQRT3 * (2.0 * u[:, 1:] - 1.0)
        vel = c.vel + h * acc
        speed = jnp.sqrt(sq_norm(vel) + _EPS**2)
        vel = vel * jnp.minimum(1.0, p.vmax_factor * c.speed0 / speed)[:, None]
        pos = c.pos + h * vel
        moved = wall_vectors(pos)
        keep = ~c.active | (sq_norm(moved) < p.wall_stop**2)
        c = c._replace(pos=jnp.where(keep[:, None], c.pos, pos), vel=jnp.where(keep[:, None], jnp.zeros_like(vel), vel))
        return (_advance_routes(u[:, 0], c, a, b, world, p), jnp.where(keep[:, None], walls, moved)), None

    draws = hash_random.uniform(key, (substeps, crowd.pos.shape[0], 3))
    (crowd, _), _ = jax.lax.scan(sub, (crowd, wall_vectors(crowd.pos)), draws)
    return crowd


def _point_on_route(world: World, src: jax.Array, dst: jax.Array, u: jax.Array) -> tuple[jax.Array, jax.Array,
                                                                                          jax.Array]:
    """The point at fraction u in [0, 1) of the vertices of routes src -> dst (...): (..., 2) position [m],
    (...) int32 index of its next waypoint, (..., 2) unit direction of its segment."""
    n = world.ped_route_len[src, dst % world.ped_routes.shape[1]]
    s = u * (n - 1).astype(jnp.float32)
    seg = jnp.clip(jnp.floor(s).astype(jnp.int32), 0, n - 2)
    a, b = _vertex(world, src, dst, seg), _vertex(world, src, dst, seg + 1)
    to = b - a
    return a + (s - seg)[..., None] * to, seg + 1, to / jnp.sqrt(sq_norm(to) + _EPS**2)[..., None]


def crowd_reset(key: jax.Array, n_slots: int, count: jax.Array, world: World, avoid_xy: jax.Array,
                clear: float, p: SocialForceParams, tries: int = 8, building: jax.Array = 0) -> Crowd:
    """A crowd of `count` active pedestrians (of n_slots) spread along random routes of the building, each at least
    `clear` [m] from the points avoid_xy (A, 2) where one can be found among `tries`; walking at its desired speed."""
    k_src, k_dst, k_pos, k_speed = jax.random.split(key, 4)
    n_nodes = world.ped_routes.shape[1]
    src = jax.random.randint(k_src, (tries, n_slots), 0, n_nodes) + building * n_nodes
    dst = _next_node(jax.random.uniform(k_dst, (tries, n_slots)), src, src, world)
    pos, wp, direction = _point_on_route(world, src, dst, jax.random.uniform(k_pos, (tries, n_slots)))
    gap = jnp.min(jnp.sqrt(sq_norm(pos[:, :, None] - avoid_xy)), axis=-1)  # (tries, M)
    pick = jnp.argmax(jnp.concatenate([gap >= clear, jnp.ones((1, n_slots), bool)]), axis=0)
    pick = jnp.minimum(pick, tries - 1)
    take = lambda x: jnp.take_along_axis(x, pick.reshape((1, n_slots) + (1,) * (x.ndim - 2)), axis=0)[0]
    src, dst, pos, wp, direction = take(src), take(dst), take(pos), take(wp), take(direction)
    speed0 = jnp.maximum(p.speed_mean + p.speed_std * jax.random.normal(k_speed, (n_slots,)), 0.1)
    return Crowd(pos=pos, vel=speed0[:, None] * direction, speed0=speed0, radius=jnp.full((n_slots,), p.radius),
                 src=src, dst=dst, wp=wp, active=jnp.arange(n_slots) < count)


def clear_start(key: jax.Array, crowd: Crowd, world: World, avoid_xy: jax.Array, clear: jax.Array) -> Crowd:
    """The crowd walking on into a new episode, but with each pedestrian within `clear` [m] of the points avoid_xy
    (A, 2) moved to a random point of its own route, facing along it (one try: cheap enough for every autoreset
    step; one still near after it stays there)."""
    pos, wp, direction = _point_on_route(world, crowd.src, crowd.dst, hash_random.uniform(key, crowd.speed0.shape))
    near = (jnp.min(sq_norm(crowd.pos[:, None] - avoid_xy), axis=-1) < clear**2)[:, None]
    return crowd._replace(pos=jnp.where(near, pos, crowd.pos), vel=jnp.where(near, crowd.speed0[:, None] * direction,
                                                                             crowd.vel),
                          wp=jnp.where(near[:, 0], wp, crowd.wp))
