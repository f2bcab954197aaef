"""What a navigation node decides, free of ROS: scans, poses and goals in (with their arrival times), a twist out.

The ROS 1 and ROS 2 nodes (deploy/ros1_node.py, deploy/ros2_node.py) are thin shells that turn messages into
these calls and publish what `control` and `watchdog` return. Times are seconds on the node's own clock, taken
when a message arrives, so a sensor computer's clock offset does not matter.

Rules: while a goal (P2P) or path (PF) is in force the node owns the velocity topic and commands at the control
rate. It drives only with a fresh scan (younger than scan_timeout) in which at most max_blind policy beams read
nothing usable, and a fresh, finite pose; otherwise it commands zero and forgets the observation history, so it
starts afresh when the inputs return. Its command is clipped to the robot's limits, and never NaN or inf. Within
goal_tolerance of the goal (or the path's end) it commands zero once and the goal is done; with no goal in force
it publishes nothing, leaving the topic to others (teleop, another planner).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from autorl_nav.deploy.controller import Controller, NonFinite
from autorl_nav.deploy.scan import Resampled, ScanError, resample_scan

DRIVING = "driving"
STOP_REASONS = ("no_scan", "stale_scan", "blind", "bad_scan", "no_pose", "stale_pose", "bad_pose",
                "bad_command")  # zero, goal kept; bad_pose: NaN or inf in it, bad_command: the actor's is
DEFAULT_GOAL_TOLERANCE = 0.25  # [m] when neither the caller nor the policy's file gives one


@dataclass(frozen=True)
class Limits:
    """When the node may drive; every field is a node parameter of the same name."""

    goal_tolerance: float | None = None  # [m]; None: the policy's eval_goal_radius, else DEFAULT_GOAL_TOLERANCE
    scan_timeout: float = 0.3  # [s] a scan older than this is stale
    pose_timeout: float = 0.3  # [s] a pose older than this is stale
    max_blind: int = 8  # policy beams allowed to have no usable reading
    scan_angle_offset: float = 0.0  # [rad] the scanner's zero angle in the robot's frame (its mounting yaw)

    def __post_init__(self):
        bad = [f"{k}={getattr(self, k)}" for k in ("goal_tolerance", "scan_timeout", "pose_timeout")
               if getattr(self, k) is not None and not getattr(self, k) > 0] + \
              ([f"max_blind={self.max_blind}"] if self.max_blind < 0 else []) + \
              ([f"scan_angle_offset={self.scan_angle_offset}"] if not np.isfinite(self.scan_angle_offset) else [])
        if bad:
            raise ValueError(f"node parameters out of range: {', '.join(bad)} (timeouts and the goal tolerance "
                             f"must be > 0, max_blind >= 0, scan_angle_offset finite)")


class Command(NamedTuple):
    """One control decision: publish (v [m/s], omega [rad/s]) unless publish is False; status says why."""

    v: float
    omega: float
    status: str  # DRIVING, a STOP_REASONS entry, "reached" or "idle"
    publish: bool


class NavCore:
    """One robot's navigation state; every method may be called from any thread."""

    def __init__(self, controller: Controller, limits: Limits = Limits()):
        self.ctl, self.limits = controller, limits
        cfg, trained = controller.actor.config, controller.actor.meta.get("env_params", {})
        self.n_beams, self.fov, self.max_range = int(cfg["n_beams"]), float(cfg["fov"]), float(cfg["max_range"])
        self.tolerance = limits.goal_tolerance or trained.get("eval_goal_radius", DEFAULT_GOAL_TOLERANCE)
        self.lock = threading.Lock()
        self.scan: tuple[Resampled, float] | None = None  # (resampled, arrival time [s])
        self.scan_error: str | None = None  # the last scan's ScanError message (it cannot feed the policy)
        self.pose: tuple[np.ndarray, float] | None = None  # ((x, y, yaw) [m, m, rad], arrival time [s])
        self.active = False  # a goal or path is in force
        self.moving = False  # the last published command was not a zero
        self.rest = "idle"  # status with no goal in force: "idle", or "reached" after a goal

    def on_scan(self, ranges, angle_min: float, angle_increment: float, range_min: float, range_max: float,
                now: float) -> None:
        """A LaserScan's fields; a scanner that cannot cover the policy's view is kept as the stop reason."""
        try:
            scan = resample_scan(ranges, angle_min + self.limits.scan_angle_offset, angle_increment, range_min,
                                 range_max, self.n_beams, self.fov, self.max_range)
        except ScanError as e:
            with self.lock:
                self.scan, self.scan_error = None, str(e)
            return
        if not np.isfinite(scan.ranges).all():
            with self.lock:
                self.scan, self.scan_error = None, (f"the scan gives non-finite ranges (range_min {range_min}, "
                                                    f"range_max {range_max})")
            return
        with self.lock:
            self.scan, self.scan_error = (scan, now), None

    def on_pose(self, x: float, y: float, yaw: float, now: float) -> None:
        """The robot's pose estimate in the goal's frame [m, m, rad]."""
        with self.lock:
            self.pose = (np.array([x, y, yaw], np.float64), now)

    def on_goal(self, x: float, y: float) -> None:
        """A new P2P goal [m] (ValueError for a PF policy)."""
        with self.lock:
            self.ctl.set_goal([x, y])
            self.active = True

    def on_path(self, vertices) -> None:
        """A new PF path (V, 2) [m] starting at the robot (ValueError for a P2P policy or fewer than 2 vertices)."""
        with self.lock:
            self.ctl.set_path(vertices)
            self.active = True

    @property
    def end(self) -> np.ndarray:
        """(2,) the last goal or the last path's end [m] (the controller's last target)."""
        return self.ctl.targets[-1]

    def _stop_reason(self, now: float) -> str | None:
        """Why the robot may not drive now (a STOP_REASONS entry), or None."""
        lim = self.limits
        if self.scan is None:
            return "bad_scan" if self.scan_error else "no_scan"
        if now - self.scan[1] > lim.scan_timeout:
            return "stale_scan"
        if self.scan[0].blind > lim.max_blind:
            return "blind"
        if self.pose is None:
            return "no_pose"
        if now - self.pose[1] > lim.pose_timeout:
            return "stale_pose"
        if not np.isfinite(self.pose[0]).all():
            return "bad_pose"
        return None

    def _stop(self, status: str) -> Command:
        """A zero command, published if the robot may be moving or a goal is in force."""
        publish = self.moving or self.active
        self.moving = False
        self.ctl.reset_history()
        return Command(0.0, 0.0, status, publish)

    def control(self, now: float) -> Command:
        """The command of one control period (call at the policy's 5 Hz)."""
        with self.lock:
            if not self.active:
                return Command(0.0, 0.0, self.rest, False)
            reason = self._stop_reason(now)
            if reason:
                return self._stop(reason)
            pose = self.pose[0]
            if np.hypot(*(pose[:2] - self.end)) <= self.tolerance or self.ctl.done:
                cmd = self._stop("reached")
                self.active, self.rest = False, "reached"
                return cmd
            try:
                v, w = self.ctl.command(self.scan[0].ranges, pose)  # finite and within the robot's limits
            except NonFinite:  # the scan and pose were checked above: the actor's command is NaN or inf
                return self._stop("bad_command")
            self.moving = True
            return Command(v, w, DRIVING, True)

    def watchdog(self, now: float) -> Command | None:
        """A zero command to publish at once if the robot is moving on inputs gone stale (call often: 20 Hz)."""
        with self.lock:
            reason = self._stop_reason(now) if self.moving else None
            return self._stop(reason) if reason else None
