"""A robot never gets a NaN or out-of-limit twist: non-finite inputs stop it with a status naming the input, the
command is checked and clipped to the robot's limits before it is published, and map coordinates of UTM size
keep their precision."""

import dataclasses
import math

import numpy as np
import pytest

from autorl_nav.deploy.controller import Controller
from autorl_nav.deploy.node_core import Limits, NavCore

A0, INC, COUNT = -math.radians(120.0), math.radians(1.0), 241  # a 240 deg scanner
RANGES = 2.0 + np.sin(np.arange(COUNT) / 9.0)
UTM = np.array([500_123.37, 4_649_876.91])  # [m] an easting/northing of a real map


def _driving(pose=(1.0, 1.0, 0.2), goal=(6.0, 4.0)) -> NavCore:
    """A ddpg-hand NavCore with a goal and fresh inputs at t=0, driving."""
    core = NavCore(Controller("ddpg-hand"))
    core.on_goal(*goal)
    core.on_scan(RANGES, A0, INC, 0.05, 20.0, 0.0)
    core.on_pose(*pose, 0.0)
    assert core.control(0.0).status == "driving"
    return core


@pytest.mark.parametrize("pose", [(math.nan, 1.0, 0.2), (1.0, math.inf, 0.2), (1.0, 1.0, math.nan),
                                  (1.0, 1.0, -math.inf)])
def test_a_non_finite_pose_commands_zero_naming_the_pose(pose):
    core = _driving()
    core.on_pose(*pose, 0.1)
    stop = core.watchdog(0.1)  # a moving robot stops at once, without waiting for the control tick
    assert tuple(stop) == (0.0, 0.0, "bad_pose", True)
    core.on_scan(RANGES, A0, INC, 0.05, 20.0, 0.2)
    assert tuple(core.control(0.2)) == (0.0, 0.0, "bad_pose", True)
    assert len(core.ctl.frames) == 0  # the history starts afresh, as after any stop
    core.on_pose(1.0, 1.0, 0.2, 0.3)
    assert core.control(0.3).status == "driving"


def test_the_controller_refuses_non_finite_inputs_naming_them():
    ctl = Controller("ddpg-hand")
    with pytest.raises(ValueError, match="goal"):
        ctl.set_goal([math.nan, 1.0])
    assert ctl.targets is None  # the bad goal is not kept
    ctl.set_goal([6.0, 4.0])
    with pytest.raises(ValueError, match="pose"):
        ctl.command(np.full(64, 3.0), [1.0, math.inf, 0.0])
    ranges = np.full(64, 3.0)
    ranges[7] = math.nan
    with pytest.raises(ValueError, match="ranges"):
        ctl.command(ranges, [1.0, 1.0, 0.0])
    assert len(ctl.frames) == 0  # nothing of the refused inputs entered the history
    pf = Controller("ddpg-hand-pf")
    with pytest.raises(ValueError, match="path"):
        pf.set_path([[0.0, 0.0], [math.inf, 1.0]])


def test_a_scan_whose_fields_give_non_finite_ranges_is_a_bad_scan():
    core = _driving()
    core.on_scan(np.full(COUNT, math.inf), A0, INC, 0.05, math.nan, 0.1)  # range_max NaN: +inf reads as NaN
    cmd = core.control(0.1)
    assert tuple(cmd) == (0.0, 0.0, "bad_scan", True) and "range_max" in core.scan_error
    with pytest.raises(ValueError, match="scan_angle_offset"):
        Limits(scan_angle_offset=math.nan)


def _swap_actor(ctl: Controller, **fields) -> None:
    """Replace fields of the controller's actor after it was checked (what a bug or a hand-built actor could do)."""
    ctl.actor = dataclasses.replace(ctl.actor, **fields)


def test_an_actor_with_nan_weights_is_refused_and_never_published():
    ctl = Controller("ddpg-hand")
    (w0, b0), *rest = ctl.actor.layers
    w_nan = w0.copy()
    w_nan[3, 4] = math.nan
    nan_actor = dataclasses.replace(ctl.actor, layers=((w_nan, b0), *rest))
    with pytest.raises(ValueError, match="layer_0_w.*NaN"):
        Controller(nan_actor)
    core = _driving()
    _swap_actor(core.ctl, layers=((w_nan, b0), *rest))
    core.on_pose(1.0, 1.0, 0.2, 0.2)
    core.on_scan(RANGES, A0, INC, 0.05, 20.0, 0.2)
    assert tuple(core.control(0.2)) == (0.0, 0.0, "bad_command", True)


def test_commands_are_clipped_to_the_robot_limits():
    """Bounds of +-3 (inverted ones drove at -2.33 m/s) still give v in [-0.2, 1] m/s, omega in [-1, 1] rad/s."""
    ctl = Controller("ddpg-hand")
    with pytest.raises(ValueError, match="action_low"):
        Controller(dataclasses.replace(ctl.actor, action_low=np.float32([1.0, 1.0]),
                                       action_high=np.float32([-0.2, -1.0])))
    _swap_actor(ctl, action_low=np.float32([-3.0, -3.0]), action_high=np.float32([3.0, 3.0]))
    rng = np.random.default_rng(0)
    commands, raw = [], []
    for k in range(40):
        ctl.set_goal(rng.uniform(-8, 8, 2))
        ranges, pose = rng.uniform(0.2, 10.0, 64), rng.uniform(-3, 3, 3)
        raw.append(ctl.actor.act(ctl.observation(ranges, pose)))
        ctl.reset_history()
        commands.append(ctl.command(ranges, pose))
    v, w = np.array(commands).T
    assert v.min() >= -0.2 - 1e-7 and v.max() <= 1.0 + 1e-7 and np.abs(w).max() <= 1.0 + 1e-7
    raw = np.array(raw)
    assert (raw[:, 0] < -0.2).any() and (np.abs(raw[:, 1]) > 1).any()  # the clipping did something
    np.testing.assert_allclose(commands, np.clip(raw, [-0.2, -1.0], [1.0, 1.0]), atol=1e-6)


def test_utm_sized_map_coordinates_keep_their_precision():
    """The goal minus the pose is taken in float64: a map at x ~ 500 km drives as the same map at the origin."""
    near, far = _driving(), _driving(pose=(*(UTM + 1.0), 0.2), goal=UTM + [6.0, 4.0])
    for k in range(1, 6):
        t, xy, yaw = 0.2 * k, np.array([1.0 + 0.13 * k, 1.0 + 0.07 * k]), 0.2 - 0.05 * k
        for core, origin in ((near, 0.0), (far, UTM)):
            core.on_scan(RANGES, A0, INC, 0.05, 20.0, t)
            core.on_pose(*(xy + origin), yaw, t)
        a, b = near.control(t), far.control(t)
        assert a.status == b.status == "driving"
        np.testing.assert_allclose([b.v, b.omega], [a.v, a.omega], atol=1e-5)
    np.testing.assert_allclose(far.ctl.observation(np.full(64, 3.0), [*(UTM + 2.0), 0.1]),
                               near.ctl.observation(np.full(64, 3.0), [2.0, 2.0, 0.1]), atol=1e-5)
