"""The lidar's beam layout, NumPy only (the simulator's lidar and the deployment controller share it)."""

from __future__ import annotations

import numpy as np


def beam_angles(n_beams: int, fov: float) -> np.ndarray:
    """(n_beams,) beam angles relative to the heading, evenly over the field of view, centred [rad]."""
    if n_beams == 1:
        return np.zeros(1, np.float32)
    return np.linspace(-fov / 2, fov / 2, n_beams, dtype=np.float32)
