"""A real scanner's ranges resampled to the policy's beams (NumPy only).

Readings follow ROS REP 117 (sensor_msgs/LaserScan): a range in [range_min, range_max] is a return; +inf is
"nothing within range"; -inf is "too close to measure"; NaN and finite values outside the limits are invalid.
Each policy beam takes the nearest valid reading among the scanner beams within half a policy beam of it (the
conservative choice: an obstacle between two policy beams is not lost). +inf reads as the smaller of the
scanner's range_max and the policy's max_range (nothing is known beyond either), -inf as 0. A policy beam with
no usable reading reads "nothing within range" too, and is counted, so that a caller can refuse to drive blind.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from autorl_nav.sim.beams import beam_angles


class ScanError(ValueError):
    """A scanner that cannot feed the policy."""


class Resampled(NamedTuple):
    """The policy's view of one scan."""

    ranges: np.ndarray  # (n_beams,) float32 [m] in [0, max_range]
    blind: int  # policy beams without a usable reading


def check_coverage(angle_min: float, angle_increment: float, count: int, fov: float) -> None:
    """ScanError unless the scanner's beams cover the policy's field of view [-fov/2, fov/2] (to within half an
    increment at each end)."""
    if count < 1 or not math.isfinite(angle_increment) or angle_increment == 0.0:
        raise ScanError(f"a scan of {count} beams with angle_increment {angle_increment} has no angular extent")
    ends = sorted((angle_min, angle_min + (count - 1) * angle_increment))
    slack = abs(angle_increment) / 2
    if ends[0] - slack > -fov / 2 or ends[1] + slack < fov / 2:
        raise ScanError(f"the scanner covers [{ends[0]:.3f}, {ends[1]:.3f}] rad, the policy needs "
                        f"[{-fov / 2:.3f}, {fov / 2:.3f}] rad ({math.degrees(fov):.0f} deg): it cannot see the "
                        f"whole field of view the policy was trained with")


def resample_scan(ranges, angle_min: float, angle_increment: float, range_min: float, range_max: float,
                  n_beams: int, fov: float, max_range: float) -> Resampled:
    """The policy's n_beams ranges over fov [rad] from a scan's ranges (N,) [m] at angle_min + i * angle_increment
    [rad] (0 = straight ahead, counter-clockwise positive, as the robot's frame and the simulator's)."""
    r = np.asarray(ranges, np.float64).reshape(-1)
    check_coverage(angle_min, angle_increment, len(r), fov)
    far = min(float(range_max), float(max_range))
    value = np.where(r == np.inf, far, np.where(r == -np.inf, 0.0, r))
    usable = np.isinf(r) | (np.isfinite(r) & (r >= range_min) & (r <= range_max))
    scan_angles = angle_min + np.arange(len(r)) * angle_increment
    policy = beam_angles(n_beams, fov).astype(np.float64)
    half = fov / (2 * (n_beams - 1)) if n_beams > 1 else abs(angle_increment) / 2
    near = np.abs(scan_angles[None, :] - policy[:, None]) <= max(half, abs(angle_increment) / 2) + 1e-9
    window = near & usable[None, :]
    out = np.min(np.where(window, value[None, :], np.inf), axis=1)
    blind = ~window.any(axis=1)
    out = np.clip(np.where(blind, far, out), 0.0, max_range)
    return Resampled(out.astype(np.float32), int(blind.sum()))
