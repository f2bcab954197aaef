"""Closed loop through ROS 1 (run by tests/test_ros1_node.py with a roscore up): our simulator as the robot.

It starts autorl_nav_node, publishes the simulated robot's scan (a 270 deg, 0.5 deg scanner, not the policy's
layout, so the node resamples) and odometry at 20 Hz, sends an RViz-style goal, and moves the simulated robot one
control period per /cmd_vel message it receives. Then it checks the node's stops: scans withheld while driving
(time to the first zero twist), scans back (driving resumes), SIGINT while driving (the last twist is zero).
Writes what it saw as JSON to argv[1].
"""

from __future__ import annotations

import json
import math
import queue
import signal
import subprocess
import sys
import threading
import time

import jax
import jax.numpy as jnp
import numpy as np

from autorl_nav.deploy.ros1_node import import_rospy
from autorl_nav.env.config import eval_params, make_params
from autorl_nav.env.env import NavEnv
from autorl_nav.env.state import Scenario
from autorl_nav.env.world_cache import get_world
from autorl_nav.policies.registry import saved_policy
from autorl_nav.policies.saved import policy_file
from autorl_nav.sim.grid import WorldConfig
from autorl_nav.sim.lidar import cast_rays
from autorl_nav.sim.procedural import empty_room

POLICY = "ddpg-hand"
START, GOAL, SECOND_GOAL = (2.0, 2.5, 0.3), (8.5, 2.5), (3.0, 4.0)  # [m, m, rad], [m]
SCAN_MIN, SCAN_INC, SCAN_N, SCAN_MAX = -math.radians(135), math.radians(0.5), 541, 25.0  # [rad], [rad], -, [m]
SENSOR_PERIOD = 0.05  # [s]


class SimRobot:
    """The simulated robot: state under a lock, one env step per command."""

    def __init__(self):
        cfg, _ = saved_policy(policy_file(POLICY))
        self.env, self.cfg = NavEnv(cfg), cfg
        self.world = get_world(empty_room(11.0, 11.0), WorldConfig(path_min_m=5.0, path_max_m=10.0, n_paths=16))
        self.params = eval_params(make_params("p2p", sigma_lidar=0.0, sigma_v=0.0, sigma_omega=0.0,
                                              sigma_localize=0.0, max_steps=10_000))
        scn = self.env.sample_scenario(jax.random.key(0), self.params, self.world)
        scn = Scenario(pose=jnp.array(START), goal=jnp.array(GOAL), path=scn.path, path_len=scn.path_len)
        self.state, _ = self.env.reset_to(jax.random.key(1), self.params, self.world, scn)
        self._step = jax.jit(self.env.step)
        angles = jnp.asarray(SCAN_MIN + SCAN_INC * np.arange(SCAN_N), jnp.float32)
        self._scan = jax.jit(lambda pose: cast_rays(self.world, pose[:2], pose[2] + angles, SCAN_MAX,
                                                    cfg.lidar_iters))
        self.lock, self.t, self.collided = threading.Lock(), 0, False
        self.step(0.0, 0.0)  # compile
        self.state, _ = self.env.reset_to(jax.random.key(1), self.params, self.world, scn)
        self.t = 0

    def step(self, v: float, w: float) -> None:
        with self.lock:
            self.state, _, _, _, _, info = self._step(jax.random.key(self.t), self.state, jnp.array([v, w]),
                                                      self.params, self.world)
            self.t += 1
            self.collided |= bool(info.collision)

    def sensors(self) -> tuple[np.ndarray, np.ndarray]:
        """(pose (3,), scan ranges (SCAN_N,) with +inf where nothing is within SCAN_MAX)."""
        with self.lock:
            pose = np.asarray(self.state.pose, np.float64)
        r = np.asarray(self._scan(jnp.asarray(pose, jnp.float32)), np.float64)
        return pose, np.where(r >= SCAN_MAX - 1e-3, np.inf, r)


def main(out_path: str) -> None:
    rospy = import_rospy()
    from geometry_msgs.msg import PoseStamped, Twist
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import LaserScan
    from std_msgs.msg import String

    robot = SimRobot()
    rospy.init_node("autorl_nav_sim", disable_signals=True)
    scan_pub = rospy.Publisher("scan", LaserScan, queue_size=1)
    odom_pub = rospy.Publisher("odom", Odometry, queue_size=1)
    goal_pub = rospy.Publisher("/move_base_simple/goal", PoseStamped, queue_size=1)
    twists: queue.Queue = queue.Queue()
    statuses: list[str] = []
    rospy.Subscriber("cmd_vel", Twist, lambda m: twists.put((time.monotonic(), m.linear.x, m.angular.z)))
    rospy.Subscriber("autorl_nav_node/status", String, lambda m: statuses.append(m.data))
    node = subprocess.Popen([sys.executable, "-m", "autorl_nav.deploy.ros1_node", f"_policy:={POLICY}",
                             "__name:=autorl_nav_node"])
    report: dict = {}
    scanning, last_scan = threading.Event(), [0.0]
    scanning.set()
    stop_sensors = threading.Event()

    def sensor_loop():
        while not stop_sensors.is_set():
            pose, ranges = robot.sensors()
            stamp = rospy.Time.now()
            odom = Odometry()
            odom.header.stamp, odom.header.frame_id, odom.child_frame_id = stamp, "map", "base_link"
            odom.pose.pose.position.x, odom.pose.pose.position.y = pose[0], pose[1]
            odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = math.sin(pose[2] / 2), math.cos(pose[2] / 2)
            odom_pub.publish(odom)
            if scanning.is_set():
                scan = LaserScan(angle_min=SCAN_MIN, angle_max=SCAN_MIN + SCAN_INC * (SCAN_N - 1),
                                 angle_increment=SCAN_INC, range_min=0.05, range_max=SCAN_MAX, ranges=ranges.tolist())
                scan.header.stamp, scan.header.frame_id = stamp, "laser"
                scan_pub.publish(scan)
                last_scan[0] = time.monotonic()
            time.sleep(SENSOR_PERIOD)

    def send_goal(xy):
        msg = PoseStamped()
        msg.header.frame_id, msg.header.stamp = "map", rospy.Time.now()
        msg.pose.position.x, msg.pose.position.y, msg.pose.orientation.w = xy[0], xy[1], 1.0
        goal_pub.publish(msg)

    def drive(n: int, move: bool = True) -> list:
        """The next n twists (time, v, w), each moving the robot if move; [] if the node stops publishing."""
        got = []
        for _ in range(n):
            try:
                got.append(twists.get(timeout=3.0))
            except queue.Empty:
                break
            if move:
                robot.step(got[-1][1], got[-1][2])
        return got

    try:
        deadline = time.monotonic() + 120
        while (goal_pub.get_num_connections() == 0 or scan_pub.get_num_connections() == 0) and node.poll() is None:
            if time.monotonic() > deadline:
                raise RuntimeError("the node did not subscribe within 120 s")
            time.sleep(0.1)
        threading.Thread(target=sensor_loop, daemon=True).start()
        time.sleep(0.5)
        send_goal(GOAL)
        # 1. closed loop to the goal
        moving = []
        while "reached" not in statuses and robot.t < 300 and not robot.collided and node.poll() is None:
            got = drive(1)
            if not got:
                break
            moving.append(got[0])
        time.sleep(0.3)
        pose, _ = robot.sensors()
        report.update(reached="reached" in statuses, collided=robot.collided, steps=robot.t,
                      final_distance=float(np.hypot(pose[0] - GOAL[0], pose[1] - GOAL[1])),
                      max_speed=max((abs(v) for _, v, _ in moving), default=0.0))
        # 2. a second goal; scans stop while driving
        while not twists.empty():
            twists.get()
        send_goal(SECOND_GOAL)
        before = drive(5)
        scanning.clear()
        time.sleep(SENSOR_PERIOD * 2)
        stopped_at = last_scan[0]
        after = drive(15, move=False)
        zeros = [t for t, v, w in after if v == 0.0 and w == 0.0]
        first_zero = zeros[0] - stopped_at if zeros else None
        report.update(driving_before=[abs(v) + abs(w) > 0 for _, v, w in before],
                      first_zero_after_scans_stopped=first_zero,
                      all_zero_after_first=bool(zeros) and all(v == 0.0 and w == 0.0 for t, v, w in after
                                                               if t >= zeros[0]),
                      twists_after_stop=len(after))
        # 3. scans come back: the node drives again
        scanning.set()
        resumed = drive(10)
        report.update(resumed=any(abs(v) + abs(w) > 0 for _, v, w in resumed))
        # 4. SIGINT while driving: the last twist is zero
        node.send_signal(signal.SIGINT)
        report.update(node_rc=node.wait(timeout=30))
        time.sleep(0.5)
        rest = []
        while not twists.empty():
            rest.append(twists.get())
        report.update(last_twist_after_shutdown=list(rest[-1][1:]) if rest else None, statuses=statuses)
    finally:
        stop_sensors.set()
        if node.poll() is None:
            node.kill()
        with open(out_path, "w") as f:
            json.dump(report, f, indent=1)
        rospy.signal_shutdown("done")


if __name__ == "__main__":
    main(sys.argv[1])
