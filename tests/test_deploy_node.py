"""The node's decisions without ROS (deploy/node_core.NavCore, deploy/ros_shell.Shell): when it drives, when it
stops, what it publishes, and how it reads messages."""

import math
from types import SimpleNamespace as Msg

import numpy as np
import pytest

from autorl_nav.deploy.controller import Controller
from autorl_nav.deploy.node_core import Limits, NavCore
from autorl_nav.deploy.ros_shell import PARAMS, Shell, make_core, path_of, pose_of, yaw_of
from autorl_nav.deploy.scan import resample_scan
from autorl_nav.policies.saved import PolicyFileError, load_policy, policy_file, save_policy

FOV = math.radians(220.0)
A0, INC, COUNT = -math.radians(120.0), math.radians(1.0), 241  # a 240 deg scanner
RANGES = 2.0 + np.sin(np.arange(COUNT) / 9.0)


def _core(**limits) -> NavCore:
    return NavCore(Controller("ddpg-hand"), Limits(**limits))


def _feed(core: NavCore, t: float, pose=(1.0, 1.0, 0.2), ranges=RANGES) -> None:
    core.on_scan(ranges, A0, INC, 0.05, 20.0, t)
    core.on_pose(*pose, t)


def test_it_drives_only_with_a_goal_a_fresh_scan_and_a_fresh_pose():
    core = _core()
    assert core.control(0.0)[2:] == ("idle", False)  # nothing published without a goal
    core.on_goal(6.0, 4.0)
    assert core.control(0.0)[2:] == ("no_scan", True)  # a goal in force: the node holds the robot still
    core.on_scan(RANGES, A0, INC, 0.05, 20.0, 0.0)
    assert core.control(0.1)[2:] == ("no_pose", True)
    core.on_pose(1.0, 1.0, 0.2, 0.1)
    cmd = core.control(0.2)
    assert cmd.status == "driving" and cmd.publish
    ref = Controller("ddpg-hand")
    ref.set_goal([6.0, 4.0])
    scan = resample_scan(RANGES, A0, INC, 0.05, 20.0, 64, FOV, 10.0)
    assert (cmd.v, cmd.omega) == ref.command(scan.ranges, np.array([1.0, 1.0, 0.2]))
    assert abs(cmd.v) + abs(cmd.omega) > 0
    assert core.control(0.35)[2] == "stale_scan"  # the scan of t=0 is 0.35 s old
    _feed(core, 0.4)
    core.on_pose(1.0, 1.0, 0.2, 0.0)
    assert core.control(0.4)[2] == "stale_pose"


def test_the_watchdog_stops_a_moving_robot_once_its_inputs_go_stale():
    core = _core(scan_timeout=0.3, pose_timeout=0.5)
    core.on_goal(6.0, 4.0)
    assert core.watchdog(0.0) is None  # not moving: nothing to stop
    _feed(core, 0.0)
    assert core.control(0.0).status == "driving"
    assert core.watchdog(0.25) is None
    stop = core.watchdog(0.31)
    assert stop is not None and stop[:3] == (0.0, 0.0, "stale_scan") and stop.publish
    assert core.watchdog(0.35) is None  # stopped already
    _feed(core, 1.0)
    core.control(1.0)
    core.on_scan(RANGES, A0, INC, 0.05, 20.0, 1.5)  # scans go on, the pose does not
    assert core.watchdog(1.45) is None and core.watchdog(1.51).status == "stale_pose"


def test_after_a_stop_the_history_starts_afresh():
    core = _core()
    core.on_goal(6.0, 4.0)
    for k in range(4):  # a history of different frames
        _feed(core, 0.2 * k, pose=(1.0 + 0.1 * k, 1.0, 0.2))
        core.control(0.2 * k)
    core.control(2.0)  # stale: stop
    _feed(core, 2.1, pose=(2.0, 1.5, 0.0))
    fresh = Controller("ddpg-hand")
    fresh.set_goal([6.0, 4.0])
    scan = resample_scan(RANGES, A0, INC, 0.05, 20.0, 64, FOV, 10.0)
    assert tuple(core.control(2.1)[:2]) == fresh.command(scan.ranges, np.array([2.0, 1.5, 0.0]))


def test_it_stops_once_at_the_goal_and_then_leaves_the_topic_alone():
    core = _core(goal_tolerance=0.5)
    core.on_goal(1.3, 1.0)
    _feed(core, 0.0)  # 0.3 m from the goal
    assert tuple(core.control(0.0)) == (0.0, 0.0, "reached", True)
    assert core.control(0.2)[2:] == ("reached", False)
    core.on_goal(6.0, 4.0)
    _feed(core, 0.4)
    assert core.control(0.4).status == "driving"
    assert _core().tolerance == 0.25  # ddpg-hand's file has no env_params: the default


def test_blind_and_unusable_scanners_stop_the_robot():
    core = _core(max_blind=8)
    core.on_goal(6.0, 4.0)
    holes = RANGES.copy()
    holes[100:140] = np.nan  # 40 deg without a usable reading: more than 8 policy beams
    _feed(core, 0.0, ranges=holes)
    assert core.control(0.0).status == "blind"
    narrow = np.ones(91)
    core.on_scan(narrow, -math.pi / 4, math.radians(1.0), 0.05, 20.0, 0.1)
    assert core.control(0.1).status == "bad_scan" and "cannot see" in core.scan_error
    _feed(core, 0.2)
    assert core.control(0.2).status == "driving" and core.scan_error is None


def test_the_mounting_offset_turns_the_scan():
    turned = _core(scan_angle_offset=math.radians(10.0))
    turned.on_scan(RANGES, A0 - math.radians(10.0), INC, 0.05, 20.0, 0.0)
    plain = _core()
    plain.on_scan(RANGES, A0, INC, 0.05, 20.0, 0.0)
    assert np.array_equal(turned.scan[0].ranges, plain.scan[0].ranges)


def test_bad_limits_and_tasks_are_refused_with_the_field_named():
    with pytest.raises(ValueError, match="scan_timeout=0"):
        Limits(scan_timeout=0)
    with pytest.raises(ValueError, match="max_blind=-1"):
        Limits(max_blind=-1)
    core = _core()
    with pytest.raises(ValueError, match="set_path is for a PF policy"):
        core.on_path([[0.0, 0.0], [1.0, 0.0]])
    pf = NavCore(Controller("ddpg-hand-pf"))
    pf.on_path([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]])
    assert np.array_equal(pf.end, [3.0, 4.0])


def test_policy_meta_gives_the_pf_waypoints_and_the_goal_tolerance(tmp_path):
    src = load_policy(policy_file("ddpg-hand-pf"))
    meta = {"env_params": {"wp_spacing": 1.5, "wp_radius": 0.7, "eval_goal_radius": 0.4, "goal_radius": 1.0}}
    save_policy(tmp_path / "pf", [{"w": w, "b": b} for w, b in src.layers], src.obs_scale, src.action_low,
                src.action_high, src.config, meta)
    ctl = Controller(str(tmp_path / "pf"))
    assert (ctl.wp_spacing, ctl.wp_radius) == (1.5, 0.7)
    assert NavCore(ctl).tolerance == 0.4
    assert (Controller("ddpg-hand-pf").wp_spacing, Controller("ddpg-hand-pf").wp_radius) == (1.0, 0.5)
    save_policy(tmp_path / "old", [{"w": w, "b": b} for w, b in src.layers], src.obs_scale, src.action_low,
                src.action_high, src.config, {})
    with pytest.raises(ValueError, match="does not say the waypoint spacing"):
        Controller(str(tmp_path / "old"))


class _FakeTransport:
    """A ros_shell.Transport on a hand-set clock that records what it would publish and log."""

    def __init__(self):
        self.t, self.sent, self.warnings, self.statuses = 0.0, [], [], []

    def now(self):
        return self.t

    def publish_twist(self, v, omega):
        self.sent.append((v, omega))

    def publish_status(self, status):
        self.statuses.append(status)

    def warn(self, text):
        self.warnings.append(text)


def _pose_msg(x, y, yaw, frame="map", stamped_pose=False):
    pose = Msg(position=Msg(x=x, y=y, z=0.0), orientation=Msg(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))
    return Msg(header=Msg(frame_id=frame), pose=pose if stamped_pose else Msg(pose=pose))


def test_the_shell_reads_messages_and_ignores_poses_in_another_frame():
    ros = _FakeTransport()
    shell = Shell(ros, _core(), "odometry")
    assert yaw_of(_pose_msg(0, 0, 2.5).pose.pose.orientation) == pytest.approx(2.5)
    assert pose_of(_pose_msg(1.0, 2.0, -1.0, stamped_pose=True), "pose") == pytest.approx((1.0, 2.0, -1.0))
    path = Msg(poses=[Msg(pose=Msg(position=Msg(x=float(i), y=2.0 * i))) for i in range(3)])
    assert np.array_equal(path_of(path), [[0, 0], [1, 2], [2, 4]])
    shell.goal_cb(Msg(header=Msg(frame_id="map"), pose=Msg(position=Msg(x=6.0, y=4.0))))
    shell.scan_cb(Msg(ranges=RANGES, angle_min=A0, angle_increment=INC, range_min=0.05, range_max=20.0))
    shell.pose_cb(_pose_msg(1.0, 1.0, 0.2, frame="odom"))
    assert shell.core.pose is None and "frame 'odom'" in ros.warnings[-1]
    shell.control_cb()
    assert ros.statuses == ["no_pose"] and ros.sent == [(0.0, 0.0)]
    shell.pose_cb(_pose_msg(1.0, 1.0, 0.2))
    shell.control_cb()
    assert ros.statuses[-1] == "driving" and ros.sent[-1] != (0.0, 0.0)
    ros.t = 0.5
    shell.watchdog_cb()
    assert ros.sent[-1] == (0.0, 0.0) and ros.statuses[-1] == "stale_scan"
    shell.path_cb(path)  # a path for a P2P policy: warned, not raised
    assert "path ignored" in ros.warnings[-1]
    shell.shutdown()
    assert ros.sent[-1] == (0.0, 0.0)


def test_make_core_names_the_bad_parameter(tmp_path):
    param = lambda over: (lambda name: over.get(name, PARAMS[name]))
    with pytest.raises(ValueError, match="parameter policy is required"):
        make_core(param({}))
    with pytest.raises(ValueError, match="pose_type='tf'"):
        make_core(param({"policy": "ddpg-hand", "pose_type": "tf"}))
    with pytest.raises(PolicyFileError, match="no saved policy file"):
        make_core(param({"policy": str(tmp_path / "nope")}))
    with pytest.raises(ValueError, match="pose_timeout=-1"):
        make_core(param({"policy": "ddpg-hand", "pose_timeout": -1.0}))
    core = make_core(param({"policy": "ddpg-hand", "goal_tolerance": 0.6, "max_blind": 3}))
    assert core.tolerance == 0.6 and core.limits.max_blind == 3
