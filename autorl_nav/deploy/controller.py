"""A saved policy as a robot controller, NumPy only: lidar ranges, a pose and a goal (P2P) or a path (PF) in,
(v, omega) out, building the observation exactly as the simulator does (autorl_nav/env).

Per command: (PF) mark the waypoints reached from the pose, build the frame [ranges, target polar], push it
into the theta_n history (the first frame fills it), and run the actor. The caller gives ranges already in the
policy's layout (deploy/scan.resample_scan turns a LaserScan into them) and the localization's pose estimate.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from autorl_nav.policies.saved import NumpyActor, load_policy
from autorl_nav.policies.saved_checks import actor_problem, limits

MAX_ADVANCE = 3  # waypoints that may be passed in one command, as env/tasks/path_following.py


class NonFinite(ValueError):
    """An input (goal, path, pose, ranges) or the actor's command holds NaN or inf; .name says which."""

    def __init__(self, name: str, value):
        a = np.asarray(value, np.float64)
        shown = a.tolist() if a.size <= 4 else f"{int((~np.isfinite(a)).sum())} of {a.size} values NaN or inf"
        super().__init__(f"non-finite {name}: {shown}")
        self.name = name


def finite(name: str, value) -> np.ndarray:
    """value as a float64 array, or NonFinite naming it if it holds NaN or inf."""
    a = np.asarray(value, np.float64)
    if not np.isfinite(a).all():
        raise NonFinite(name, a)
    return a


def polar(targets: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """(K, 2) (distance [m], bearing [rad] in [-pi, pi)) of targets (K, 2) [m] seen from pose (3,) [m, m, rad]."""
    rel = targets - pose[:2]
    bearing = np.arctan2(rel[:, 1], rel[:, 0]) - pose[2]
    return np.stack([np.hypot(rel[:, 0], rel[:, 1]), (bearing + np.pi) % (2 * np.pi) - np.pi], -1)


def densify(vertices: np.ndarray, spacing: float, max_waypoints: int) -> np.ndarray:
    """(n, 2) waypoints evenly along a polyline (V, 2) [m] at most spacing [m] apart, ending on its last vertex
    (more apart if max_waypoints are too few), as env/tasks/path_following.densify."""
    seg = np.hypot(*np.diff(vertices, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    n = int(np.clip(np.ceil(cum[-1] / spacing) + 1, 2, max_waypoints))
    s = np.arange(n) * cum[-1] / (n - 1)
    j = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(vertices) - 2)
    frac = np.where(seg[j] > 0, (s - cum[j]) / np.where(seg[j] > 0, seg[j], 1.0), 0.0)
    pts = vertices[j] + frac[:, None] * (vertices[j + 1] - vertices[j])
    pts[s >= cum[-1]] = vertices[-1]
    return pts


class Controller:
    """One robot driven by a saved policy; P2P needs set_goal, PF set_path, before the first command."""

    def __init__(self, policy: str | NumpyActor, wp_spacing: float | None = None, wp_radius: float | None = None):
        """policy: a NumpyActor, a saved policy file, a bundled name or autorl:RUN_DIR. PF waypoint spacing and
        reach radius [m] default to the ones the policy was trained with (its meta's env_params). An actor unfit
        for the robot its config describes (non-finite weights, bounds past its limits) is refused (ValueError)."""
        why = actor_problem(policy) if isinstance(policy, NumpyActor) else None
        if why:
            raise ValueError(f"the actor cannot drive a robot: {why}")
        self.actor = policy if isinstance(policy, NumpyActor) else load_policy(policy)
        cfg, trained = self.actor.config, self.actor.meta.get("env_params", {})
        self.task, self.n_beams, self.history = cfg["task"], int(cfg["n_beams"]), int(cfg["history"])
        self.wp_spacing = trained.get("wp_spacing") if wp_spacing is None else wp_spacing
        self.wp_radius = trained.get("wp_radius") if wp_radius is None else wp_radius
        if self.task == "pf" and (self.wp_spacing is None or self.wp_radius is None):
            raise ValueError("this PF policy's file does not say the waypoint spacing and reach radius it was trained "
                             "with (EnvParams wp_spacing, wp_radius): give wp_spacing and wp_radius")
        self.targets: np.ndarray | None = None
        self.next_wp = 0
        self.frames: deque = deque(maxlen=self.history)

    def reset_history(self) -> None:
        """Forget the theta_n frames (after a gap in the inputs); the next frame fills the history again."""
        self.frames.clear()

    def set_goal(self, xy) -> None:
        """A new P2P goal (2,) [m]; the history starts again."""
        if self.task != "p2p":
            raise ValueError("set_goal is for a P2P policy; a PF policy follows set_path")
        self.targets, self.next_wp = finite("goal", xy).reshape(1, 2), 0
        self.reset_history()

    def set_path(self, vertices) -> None:
        """A new PF guidance path (V, 2) [m], V >= 2, its first vertex at the start; the history starts again."""
        if self.task != "pf":
            raise ValueError("set_path is for a PF policy; a P2P policy drives to set_goal")
        v = finite("path", vertices).reshape(-1, 2)
        if len(v) < 2:
            raise ValueError(f"a path needs at least 2 vertices, got {len(v)}")
        cfg = self.actor.config
        dense = cfg.get("pf_targets") != "vertices"
        self.targets = densify(v, self.wp_spacing, int(cfg["max_waypoints"])) if dense else v
        self.next_wp = 0
        self.reset_history()

    @property
    def done(self) -> bool:
        """PF: every waypoint reached (P2P: never; the caller decides when the goal is reached)."""
        return self.task == "pf" and self.targets is not None and self.next_wp >= len(self.targets)

    def _advance(self, xy: np.ndarray) -> None:
        """Pass, in order, the waypoints within wp_radius of xy (at most MAX_ADVANCE)."""
        for _ in range(MAX_ADVANCE):
            if self.next_wp < len(self.targets) and np.hypot(*(self.targets[self.next_wp] - xy)) <= self.wp_radius:
                self.next_wp += 1

    def observation(self, ranges, pose) -> np.ndarray:
        """(obs_dim,) float32 flat history after adding the frame of ranges (n_beams,) [m] (+inf reads as
        max_range) at pose (3,) [m, m, rad], in float64 until the frame (map coordinates of UTM size keep their
        precision); NonFinite for a NaN range or a non-finite pose, which leave the history as it was."""
        if self.targets is None:
            raise ValueError("no goal or path yet: call set_goal (P2P) or set_path (PF) first")
        r, pose = np.asarray(ranges, np.float64).reshape(-1), finite("pose", pose).reshape(3)
        if np.isnan(r).any():
            raise NonFinite("ranges", r)
        if len(r) != self.n_beams:
            raise ValueError(f"the policy takes {self.n_beams} ranges, got {len(r)} (see deploy.scan.resample_scan)")
        if self.task == "pf":
            self._advance(pose[:2])
            idx = np.minimum(self.next_wp + np.arange(int(self.actor.config["n_partial"])), len(self.targets) - 1)
            target = polar(self.targets[idx], pose).reshape(-1)
        else:
            target = polar(self.targets, pose).reshape(-1)
        frame = np.concatenate([np.clip(r, 0.0, float(self.actor.config["max_range"])), target])
        if not self.frames:
            self.frames.extend([frame] * self.history)
        self.frames.append(frame)
        return np.concatenate(list(self.frames)).astype(np.float32)

    def command(self, ranges, pose) -> tuple[float, float]:
        """(v [m/s], omega [rad/s]) for ranges (n_beams,) [m] seen at pose (3,) [m, m, rad], clipped to the robot's
        limits (config v_min, v_max, w_max); NonFinite for non-finite inputs or a non-finite command."""
        u = self.actor.act(self.observation(ranges, pose))
        if not np.isfinite(u).all():
            raise NonFinite("command", u)
        v, w = np.clip(u, *limits(self.actor.config))
        return float(v), float(w)
