"""The ROS transports under deploy/ros_shell.Shell: each gives exactly the Transport protocol's methods (read from
the source, since the ROS 2 node imports only where rclpy exists), and the shell speaks to a node only through
them."""

import ast
import inspect
from pathlib import Path
from types import SimpleNamespace as Msg

import pytest

from autorl_nav.deploy import ros_shell
from autorl_nav.deploy.ros_shell import Shell, Transport
from tests.test_deploy_node import _core, _FakeTransport

DEPLOY = Path(ros_shell.__file__).parent


def _methods(cls) -> dict[str, list[str]]:
    """name -> parameter names of each public method a class defines (the protocol's own, from its signature)."""
    return {name: list(inspect.signature(f).parameters) for name, f in vars(cls).items()
            if inspect.isfunction(f) and not name.startswith("_")}


def _source_methods(path: Path, class_name: str) -> dict[str, list[str]]:
    """name -> parameter names of each public method of class_name in a source file (without importing it)."""
    [cls] = [n for n in ast.walk(ast.parse(path.read_text())) if isinstance(n, ast.ClassDef) and n.name == class_name]
    return {f.name: [a.arg for a in f.args.args] for f in cls.body
            if isinstance(f, ast.FunctionDef) and not f.name.startswith("_")}


@pytest.mark.parametrize("module, class_name", [("ros1_node.py", "Ros1Transport"), ("ros2_node.py", "Ros2Transport")])
def test_each_ros_transport_gives_the_protocol_methods(module, class_name):
    protocol = _methods(Transport)
    assert set(protocol) == {"now", "publish_twist", "publish_status", "warn"}
    assert _source_methods(DEPLOY / module, class_name) == protocol
    assert _methods(_FakeTransport) == protocol  # the fake that drives the shell in tests/test_deploy_node.py


def test_start_publishes_the_status_in_force():
    ros = _FakeTransport()
    shell = Shell(ros, _core(), "odometry")
    shell.start()
    assert ros.statuses == ["idle"] and ros.sent == []
    shell.goal_cb(Msg(header=Msg(frame_id="map"), pose=Msg(position=Msg(x=6.0, y=4.0))))
    shell.control_cb()  # a tick before start (the timers start first): no scan yet
    shell.start()
    assert ros.statuses == ["idle", "no_scan", "no_scan"] and ros.sent == [(0.0, 0.0)]
