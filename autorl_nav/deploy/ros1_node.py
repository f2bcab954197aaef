"""autorl_nav_node: a saved policy driving a robot through ROS 1 (rospy), deploy/ros_shell.Shell on a rospy transport.

Subscribes to the scan (sensor_msgs/LaserScan), the pose (nav_msgs/Odometry or a pose topic), a goal
(geometry_msgs/PoseStamped, as RViz sends it) or a path (nav_msgs/Path); publishes geometry_msgs/Twist at 5 Hz
while a goal is in force, and its state on ~status (std_msgs/String, latched). Parameters: ros_shell.PARAMS, as
private parameters (`autorl_nav_node _policy:=ddpg-hand _pose_topic:=/odom`).
"""

from __future__ import annotations

import sys
from pathlib import Path

from autorl_nav.deploy.ros_shell import CONTROL_PERIOD, PARAMS, WATCHDOG_PERIOD, Shell, make_core

SYSTEM_PATHS = ("/opt/ros/noetic/lib/python3/dist-packages", "/usr/lib/python3/dist-packages")  # Debian's ROS 1


def import_rospy():
    """rospy, from this Python's path or else from a system ROS 1 install (appended after this environment's
    packages, so they keep precedence); SystemExit saying how to install it if there is none."""
    try:
        import rospy
    except ImportError:
        sys.path.extend(d for d in SYSTEM_PATHS if (Path(d) / "rospy").is_dir() and d not in sys.path)
        try:
            import rospy
        except ImportError:
            raise SystemExit("autorl_nav_node: rospy not found. Install ROS 1 (Debian: apt install ros-core "
                             "python3-rospy python3-sensor-msgs python3-nav-msgs python3-geometry-msgs) or source "
                             "your ROS setup.bash") from None
    return rospy


class Ros1Transport:
    """ros_shell.Transport on rospy: its clock (sim time when /use_sim_time is set), publishers and logger."""

    def __init__(self, rospy, cmd_pub, status_pub):
        self.rospy, self.cmd_pub, self.status_pub = rospy, cmd_pub, status_pub

    def now(self) -> float:
        return self.rospy.get_time()

    def publish_twist(self, v: float, omega: float) -> None:
        from geometry_msgs.msg import Twist

        msg = Twist()
        msg.linear.x, msg.angular.z = v, omega
        self.cmd_pub.publish(msg)

    def publish_status(self, status: str) -> None:
        self.rospy.loginfo(f"autorl_nav_node: {status}")
        self.status_pub.publish(status)

    def warn(self, text: str) -> None:
        self.rospy.logwarn_throttle(2.0, text)


def main() -> int:
    """Run the node until ROS shuts it down; 2 (with a logged reason) for a bad parameter or policy."""
    rospy = import_rospy()
    from geometry_msgs.msg import Twist
    from std_msgs.msg import String

    rospy.init_node("autorl_nav_node")
    param = lambda name: rospy.get_param("~" + name, PARAMS[name])
    try:
        core = make_core(param)
    except ValueError as e:  # PolicyFileError, ScanError and bad parameters are ValueErrors
        rospy.logfatal(f"autorl_nav_node: {e}")
        return 2
    transport = Ros1Transport(rospy, rospy.Publisher(param("cmd_vel_topic"), Twist, queue_size=1),
                              rospy.Publisher("~status", String, queue_size=1, latch=True))
    shell = Shell(transport, core, param("pose_type"))
    for topic, message, callback in shell.inputs(param):
        rospy.Subscriber(topic, message, callback, queue_size=1)
    rospy.on_shutdown(shell.shutdown)
    rospy.Timer(rospy.Duration(CONTROL_PERIOD), shell.control_cb)
    rospy.Timer(rospy.Duration(WATCHDOG_PERIOD), shell.watchdog_cb)
    shell.start()
    rospy.spin()
    return 0


if __name__ == "__main__":
    sys.exit(main())
