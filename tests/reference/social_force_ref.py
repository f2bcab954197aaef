"""The social force model's accelerations (Helbing & Molnar 1995, as sim/pedestrians.py states them), plain NumPy,
float64, one pedestrian and one pair at a time; the pedestrians' reference."""

from __future__ import annotations

import math

import numpy as np


def _b(r: np.ndarray, step: float, e: np.ndarray) -> float:
    """Semi-minor axis of the ellipse: 2b = sqrt((|r| + |r - step e|)^2 - step^2)."""
    return 0.5 * math.sqrt((np.linalg.norm(r) + np.linalg.norm(r - step * e)) ** 2 - step**2)


def _repulsion(r: np.ndarray, step: float, e: np.ndarray, v0: float, sigma: float, h: float = 1e-6) -> np.ndarray:
    """-grad_r V0 exp(-b(r) / sigma) by central differences of the potential."""
    pot = lambda q: v0 * math.exp(-_b(q, step, e) / sigma)
    return -np.array([(pot(r + d) - pot(r - d)) / (2 * h) for d in (np.array([h, 0.0]), np.array([0.0, h]))])


def _weight(e: np.ndarray, f: np.ndarray, cos_phi: float, c: float) -> float:
    """w(e, -f): 1 if the source of f is within the view angle, else c."""
    return 1.0 if np.dot(e, -f) >= np.linalg.norm(f) * cos_phi else c


def accelerations(pos, vel, speed0, active, direction, walls, robot_xy, robot_vel, p: dict) -> dict[str, np.ndarray]:
    """{'driving', 'pedestrians', 'walls', 'robot'}: (M, 2) accelerations [m/s^2] for the same inputs as
    sim.pedestrians.social_accelerations (p: its SocialForceParams as floats)."""
    m = len(pos)
    out = {k: np.zeros((m, 2)) for k in ("driving", "pedestrians", "walls", "robot")}
    robot_speed = np.linalg.norm(robot_vel)
    for a in range(m):
        e_a = direction[a]
        out["driving"][a] = (speed0[a] * e_a - vel[a]) / p["tau"]
        for b in range(m):
            if a == b or not (active[a] and active[b]):
                continue
            f = _repulsion(pos[a] - pos[b], np.linalg.norm(vel[b]) * p["step_time"], direction[b], p["v0"], p["sigma"])
            out["pedestrians"][a] += _weight(e_a, f, p["cos_phi"], p["out_of_view"]) * f
        d = np.linalg.norm(walls[a])
        out["walls"][a] = p["u0"] / p["wall_range"] * math.exp(-d / p["wall_range"]) * walls[a] / d
        f = _repulsion(pos[a] - robot_xy, robot_speed * p["step_time"], robot_vel / robot_speed, p["robot_v0"],
                       p["robot_sigma"])
        out["robot"][a] = _weight(e_a, f, p["cos_phi"], p["out_of_view"]) * f
    return out
