"""autorl_nav_node for ROS 2 (rclpy): the same deploy/ros_shell.Shell as the ROS 1 node, on an rclpy transport.

Importable only where rclpy exists (a sourced ROS 2 install). UNTESTED here: our CI machines have no ROS 2
(Debian ships ROS 1 only); the shared logic under it (NavCore, Shell) is tested through the ROS 1 node.
Run: `python -m autorl_nav.deploy.ros2_node --ros-args -p policy:=ddpg-hand -p pose_topic:=/odom`.
"""

from __future__ import annotations

import sys

import rclpy
from geometry_msgs.msg import Twist
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, qos_profile_sensor_data
from std_msgs.msg import String

from autorl_nav.deploy.ros_shell import CONTROL_PERIOD, PARAMS, WATCHDOG_PERIOD, Shell, make_core


class Ros2Transport:
    """ros_shell.Transport on an rclpy node: its clock, publishers and logger."""

    def __init__(self, node: Node, cmd_pub, status_pub):
        self.node, self.cmd_pub, self.status_pub = node, cmd_pub, status_pub

    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def publish_twist(self, v: float, omega: float) -> None:
        msg = Twist()
        msg.linear.x, msg.angular.z = float(v), float(omega)
        self.cmd_pub.publish(msg)

    def publish_status(self, status: str) -> None:
        self.node.get_logger().info(f"autorl_nav_node: {status}")
        self.status_pub.publish(String(data=status))

    def warn(self, text: str) -> None:
        self.node.get_logger().warn(text, throttle_duration_sec=2.0)


def main(args=None) -> int:
    """Spin the node until shutdown (Ctrl-C), then command zero; 2 for a bad parameter or policy."""
    try:  # Ctrl-C raises KeyboardInterrupt with the context still up, so the zero twist can go out (Humble+)
        from rclpy.signals import SignalHandlerOptions

        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except ImportError:
        rclpy.init(args=args)
    node = Node("autorl_nav_node")
    for name, default in PARAMS.items():
        node.declare_parameter(name, default)
    param = lambda name: node.get_parameter(name).value
    try:
        core = make_core(param)
    except ValueError as e:
        node.get_logger().fatal(f"autorl_nav_node: {e}")
        node.destroy_node()
        rclpy.shutdown()
        return 2
    latched = QoSProfile(depth=1, durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
    transport = Ros2Transport(node, node.create_publisher(Twist, param("cmd_vel_topic"), 1),
                              node.create_publisher(String, "~/status", latched))
    shell = Shell(transport, core, param("pose_type"))
    for topic, message, callback in shell.inputs(param):  # the scan with the sensor-data QoS (best effort)
        node.create_subscription(message, topic, callback, qos_profile_sensor_data if callback == shell.scan_cb else 1)
    node.create_timer(CONTROL_PERIOD, shell.control_cb)
    node.create_timer(WATCHDOG_PERIOD, shell.watchdog_cb)
    shell.start()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        try:
            shell.shutdown()
        except Exception as e:  # noqa: BLE001 - a context already shut down; say so rather than hide it
            print(f"autorl_nav_node: could not publish the zero twist at shutdown: {e}", file=sys.stderr)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
