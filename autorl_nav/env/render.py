"""RGB frames of a world and robot (PIL only, no matplotlib): map, robot, lidar rays, goal or path."""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw

from autorl_nav.sim.grid import World

FREE, WALL = (255, 255, 255), (40, 40, 40)
ROBOT, RAY, GOAL, PATH, PED = (30, 110, 220), (250, 170, 60), (30, 170, 60), (150, 90, 200), (220, 60, 60)


class Canvas:
    """Map image scaled to at most max_px on its long side, with world-to-pixel conversion."""

    def __init__(self, world: World, max_px: int = 600):
        occupied = np.asarray(world.sector_dist[0]) == 255  # (H, W), row 0 at the bottom
        h, w = occupied.shape
        self.scale = min(1.0, max_px / max(h, w))  # [px / cell]
        self.res = float(world.resolution)
        self.origin = np.asarray(world.origin, np.float64)
        self.height_px = max(1, round(h * self.scale))
        img = np.where(occupied[::-1, :, None], np.array(WALL, np.uint8), np.array(FREE, np.uint8))
        self.base = Image.fromarray(img.astype(np.uint8)).resize((max(1, round(w * self.scale)), self.height_px),
                                                                 Image.Resampling.BOX)

    def px(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) map-local points [m] (the simulator's frame) -> pixel coordinates (x right, y down)."""
        g = (np.asarray(xy, np.float64) - self.origin) / self.res * self.scale
        return np.stack([g[..., 0], self.height_px - g[..., 1]], -1)

    def radius_px(self, r: float) -> float:
        """A length [m] in pixels, at least 2."""
        return max(2.0, r / self.res * self.scale)


def render_frame(canvas: Canvas, pose: np.ndarray, ranges: np.ndarray, angles: np.ndarray, robot_radius: float,
                 goal: np.ndarray | None = None, path: np.ndarray | None = None,
                 pedestrians: np.ndarray | None = None, ped_radius: float = 0.3) -> np.ndarray:
    """(H_px, W_px, 3) uint8 frame. pose (3,), ranges/angles (B,) relative [m, rad], path (K, 2), pedestrians (M, 2)."""
    img = canvas.base.copy()
    draw = ImageDraw.Draw(img)
    pose = np.asarray(pose, np.float64)
    if path is not None and len(path) > 1:
        draw.line([tuple(p) for p in canvas.px(path)], fill=PATH, width=2)
    ends = pose[:2] + np.asarray(ranges)[:, None] * np.stack([np.cos(pose[2] + angles), np.sin(pose[2] + angles)], -1)
    c = tuple(canvas.px(pose[:2]))
    for e in canvas.px(ends):
        draw.line([c, tuple(e)], fill=RAY, width=1)
    for target, color, rad in ([(goal, GOAL, 0.25)] if goal is not None else []) + \
            [(p, PED, ped_radius) for p in (pedestrians if pedestrians is not None else [])]:
        q, r = canvas.px(target), canvas.radius_px(rad)
        draw.ellipse([q[0] - r, q[1] - r, q[0] + r, q[1] + r], fill=color)
    r = canvas.radius_px(robot_radius)
    draw.ellipse([c[0] - r, c[1] - r, c[0] + r, c[1] + r], fill=ROBOT)
    tip = canvas.px(pose[:2] + 2.5 * robot_radius * np.array([np.cos(pose[2]), np.sin(pose[2])]))
    draw.line([c, tuple(tip)], fill=(0, 0, 0), width=2)
    return np.asarray(img)
