"""What the ROS 1 and ROS 2 nodes share: their parameters, message conversion and callbacks around NavCore.

ROS 1 and ROS 2 messages have the same fields (sensor_msgs/LaserScan, nav_msgs/Odometry, nav_msgs/Path,
geometry_msgs/PoseStamped, PoseWithCovarianceStamped, Twist), so one shell serves both; a node gives it a
Transport: its clock, publishers and logger (deploy/ros1_node.Ros1Transport, deploy/ros2_node.Ros2Transport).
Without TF the goal or path must be in the pose's frame: a pose in another frame than the goal in force is
ignored (so it goes stale and the robot stops) and said so.
"""

from __future__ import annotations

import math
import threading
from typing import Protocol

import numpy as np

from autorl_nav.deploy.controller import Controller
from autorl_nav.deploy.node_core import Command, Limits, NavCore

PARAMS = {  # node parameter -> default (topic names are relative, so a namespace or remapping moves them)
    "policy": "",  # saved policy file, bundled name (ddpg-hand, bc, ...) or autorl:RUN_DIR; required
    "scan_topic": "scan",
    "pose_topic": "odom",
    "pose_type": "odometry",  # odometry (nav_msgs/Odometry), pose (PoseStamped), pose_with_covariance (amcl_pose)
    "goal_topic": "/move_base_simple/goal",  # geometry_msgs/PoseStamped, as RViz's "2D Nav Goal" sends it
    "path_topic": "path",  # nav_msgs/Path, for a PF policy
    "cmd_vel_topic": "cmd_vel",
    "goal_tolerance": 0.0,  # [m]; 0: the policy's evaluation goal radius
    "scan_timeout": 0.3,  # [s]
    "pose_timeout": 0.3,  # [s]
    "max_blind": 8,
    "scan_angle_offset": 0.0,  # [rad] yaw of the scanner on the base
    "wp_spacing": 0.0,  # [m] PF; 0: as trained
    "wp_radius": 0.0,  # [m] PF; 0: as trained
}
POSE_TYPES = ("odometry", "pose", "pose_with_covariance")
CONTROL_PERIOD = 0.2  # [s] the policy's 5 Hz
WATCHDOG_PERIOD = 0.05  # [s] how often stale inputs are checked while driving


def yaw_of(q) -> float:
    """Yaw [rad] of a geometry_msgs/Quaternion."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def pose_of(msg, pose_type: str):
    """(x, y, yaw) [m, m, rad] of an Odometry, PoseStamped or PoseWithCovarianceStamped message."""
    pose = msg.pose.pose if pose_type in ("odometry", "pose_with_covariance") else msg.pose
    return pose.position.x, pose.position.y, yaw_of(pose.orientation)


def path_of(msg) -> np.ndarray:
    """(V, 2) [m] vertices of a nav_msgs/Path."""
    return np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses], np.float64).reshape(-1, 2)


def make_core(param) -> NavCore:
    """The NavCore configured by param(name) -> value (defaults in PARAMS); ValueError naming a bad parameter."""
    if not param("policy"):
        raise ValueError("parameter policy is required: a saved policy file, a bundled name or autorl:RUN_DIR")
    if param("pose_type") not in POSE_TYPES:
        raise ValueError(f"parameter pose_type={param('pose_type')!r}: one of {POSE_TYPES}")
    ctl = Controller(param("policy"), wp_spacing=param("wp_spacing") or None, wp_radius=param("wp_radius") or None)
    limits = Limits(goal_tolerance=param("goal_tolerance") or None, scan_timeout=float(param("scan_timeout")),
                    pose_timeout=float(param("pose_timeout")), max_blind=int(param("max_blind")),
                    scan_angle_offset=float(param("scan_angle_offset")))
    return NavCore(ctl, limits)


class Transport(Protocol):
    """What the shell needs of a middleware: a clock, the two publishers and a logger."""

    def now(self) -> float:
        """The node's clock [s] (sim time where the middleware uses it)."""

    def publish_twist(self, v: float, omega: float) -> None:
        """Send a Twist on the velocity topic: linear.x = v [m/s], angular.z = omega [rad/s]."""

    def publish_status(self, status: str) -> None:
        """Log a new status and publish it on the node's latched status topic."""

    def warn(self, text: str) -> None:
        """Log a warning (throttled)."""


class Shell:
    """Callbacks from messages to a NavCore, publishing its decisions through a Transport."""

    def __init__(self, transport: Transport, core: NavCore, pose_type: str):
        self.transport, self.core, self.pose_type = transport, core, pose_type
        self.goal_frame: str | None = None
        self.status = "idle"
        self.lock = threading.Lock()  # a decision and its publishing are one step (the timers run in threads)

    def start(self) -> None:
        """Publish the status in force ("idle" until a tick changes it); a node calls it once it is set up."""
        with self.lock:
            self.transport.publish_status(self.status)

    def inputs(self, param) -> list[tuple[str, type, object]]:
        """(topic, message class, callback) of each topic the node subscribes to: the scan, the pose, and the goal
        (P2P) or the path (PF). The message classes have the same modules in ROS 1 and ROS 2."""
        from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
        from nav_msgs.msg import Odometry, Path
        from sensor_msgs.msg import LaserScan

        pose = {"odometry": Odometry, "pose": PoseStamped, "pose_with_covariance": PoseWithCovarianceStamped}
        target = ((param("goal_topic"), PoseStamped, self.goal_cb) if self.core.ctl.task == "p2p" else
                  (param("path_topic"), Path, self.path_cb))
        return [(param("scan_topic"), LaserScan, self.scan_cb),
                (param("pose_topic"), pose[self.pose_type], self.pose_cb), target]

    def scan_cb(self, msg) -> None:
        """A sensor_msgs/LaserScan."""
        self.core.on_scan(msg.ranges, msg.angle_min, msg.angle_increment, msg.range_min, msg.range_max,
                          self.transport.now())

    def pose_cb(self, msg) -> None:
        """The robot's pose (message type per pose_type), used only in the goal's frame."""
        frame = msg.header.frame_id
        if self.goal_frame and frame and frame != self.goal_frame:
            self.transport.warn(f"pose in frame {frame!r}, the goal in {self.goal_frame!r}: ignored (no TF here)")
            return
        self.core.on_pose(*pose_of(msg, self.pose_type), self.transport.now())

    def goal_cb(self, msg) -> None:
        """A geometry_msgs/PoseStamped goal (P2P)."""
        try:
            self.core.on_goal(msg.pose.position.x, msg.pose.position.y)
            self.goal_frame = msg.header.frame_id
        except ValueError as e:
            self.transport.warn(f"goal ignored: {e}")

    def path_cb(self, msg) -> None:
        """A nav_msgs/Path (PF), starting at the robot."""
        try:
            self.core.on_path(path_of(msg))
            self.goal_frame = msg.header.frame_id
        except ValueError as e:
            self.transport.warn(f"path ignored: {e}")

    def _send(self, cmd: Command | None) -> None:
        """Publish a decision if it says so, and report a change of status."""
        if cmd is None:
            return
        if cmd.publish:
            self.transport.publish_twist(cmd.v, cmd.omega)
        if cmd.status != self.status:
            self.status = cmd.status
            if cmd.status == "bad_scan":
                self.transport.warn(self.core.scan_error)
            self.transport.publish_status(cmd.status)

    def control_cb(self, *_) -> None:
        """The 5 Hz control tick."""
        with self.lock:
            self._send(self.core.control(self.transport.now()))

    def watchdog_cb(self, *_) -> None:
        """The 20 Hz check for inputs gone stale while driving."""
        with self.lock:
            self._send(self.core.watchdog(self.transport.now()))

    def shutdown(self) -> None:
        """Stop the robot: a zero twist whatever the state."""
        with self.lock:
            self.transport.publish_twist(0.0, 0.0)
