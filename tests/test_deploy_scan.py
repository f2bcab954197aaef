"""A real scanner's LaserScan resampled to the policy's 64 beams over 220 degrees (autorl_nav.deploy.scan)."""

import math
import subprocess
import sys

import numpy as np
import pytest

from autorl_nav.deploy.scan import ScanError, resample_scan
from autorl_nav.sim.beams import beam_angles

FOV, N, MAX = math.radians(220.0), 64, 10.0


def _scan(fn, angle_min=-math.radians(135.0), angle_max=math.radians(135.0), inc=math.radians(0.25)):
    """(ranges, angle_min, inc) of a 270-degree scanner whose ranges are fn(angles)."""
    angles = np.arange(angle_min, angle_max + inc / 2, inc)
    return fn(angles), angle_min, inc


def test_a_fine_scanner_of_a_smooth_scene_gives_the_policy_beams_values():
    ranges, a0, inc = _scan(lambda a: 2.0 + np.cos(a))
    out = resample_scan(ranges, a0, inc, 0.05, 30.0, N, FOV, MAX)
    theta, half = np.abs(beam_angles(N, FOV)), FOV / (2 * (N - 1))
    assert out.blind == 0 and out.ranges.shape == (N,)
    assert (out.ranges <= 2.0 + np.cos(theta) + 1e-6).all()  # the nearest reading within half a policy beam
    assert (out.ranges >= 2.0 + np.cos(theta + half) - 1e-6).all()


def test_a_thin_obstacle_between_policy_beams_is_not_lost():
    policy = beam_angles(N, FOV)
    gap = (policy[30] + policy[31]) / 2
    ranges, a0, inc = _scan(lambda a: np.where(np.abs(a - gap) < 1e-3, 0.7, 8.0))
    out = resample_scan(ranges, a0, inc, 0.05, 30.0, N, FOV, MAX)
    assert out.ranges.min() == pytest.approx(0.7) and np.argmin(out.ranges) in (30, 31)


def test_rep117_special_values():
    ranges, a0, inc = _scan(lambda a: np.full(a.shape, np.inf))
    assert np.allclose(resample_scan(ranges, a0, inc, 0.05, 5.6, N, FOV, MAX).ranges, 5.6)  # nothing within range_max
    ranges[:] = -np.inf
    assert np.allclose(resample_scan(ranges, a0, inc, 0.05, 5.6, N, FOV, MAX).ranges, 0.0)  # too close
    ranges[:] = 3.0
    ranges[::2] = np.nan
    ranges[1::4] = 0.01  # below range_min: invalid
    out = resample_scan(ranges, a0, inc, 0.05, 5.6, N, FOV, MAX)
    assert np.allclose(out.ranges, 3.0) and out.blind == 0
    ranges[:] = np.nan
    out = resample_scan(ranges, a0, inc, 0.05, 5.6, N, FOV, MAX)
    assert out.blind == N and np.allclose(out.ranges, 5.6)


def test_a_reversed_scanner_is_read_by_angle():
    ranges, a0, inc = _scan(lambda a: 2.0 + np.sin(a))
    fwd = resample_scan(ranges, a0, inc, 0.05, 30.0, N, FOV, MAX).ranges
    rev = resample_scan(ranges[::-1], a0 + (len(ranges) - 1) * inc, -inc, 0.05, 30.0, N, FOV, MAX).ranges
    assert np.allclose(fwd, rev)


def test_a_scanner_narrower_than_the_policy_is_refused():
    ranges, a0, inc = _scan(lambda a: np.ones(a.shape), -math.radians(90.0), math.radians(90.0))
    with pytest.raises(ScanError, match=r"covers \[-1.571, 1.571\] rad, the policy needs \[-1.920, 1.920\]"):
        resample_scan(ranges, a0, inc, 0.05, 30.0, N, FOV, MAX)
    with pytest.raises(ScanError, match="no angular extent"):
        resample_scan([1.0, 1.0], 0.0, 0.0, 0.05, 30.0, N, FOV, MAX)


def test_the_deploy_package_imports_no_jax():
    code = ("import sys, autorl_nav.deploy.scan, autorl_nav.deploy.controller, autorl_nav.deploy.node_core, "
            "autorl_nav.deploy.ros_shell, autorl_nav.deploy.ros1_node; "
            "from autorl_nav.deploy.controller import Controller; Controller('ddpg-hand'); "
            "assert 'jax' not in sys.modules and 'optuna' not in sys.modules")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
