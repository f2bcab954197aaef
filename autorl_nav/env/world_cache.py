"""Worlds by map name or path, built once per process (the disk cache keeps the heavy parts)."""

from __future__ import annotations

import functools
import os

from autorl_nav.sim.grid import World, WorldConfig, build_world
from autorl_nav.sim.maps import OccupancyMap, load_map


@functools.lru_cache(maxsize=16)
def _world_by_name(name: str, cfg: WorldConfig) -> World:
    """The built world of a bundled map name or YAML path."""
    return build_world(load_map(name), cfg)


def get_world(map_: str | os.PathLike | OccupancyMap, cfg: WorldConfig = WorldConfig()) -> World:
    """A World for a bundled map name, a ROS map YAML path, or an OccupancyMap."""
    if isinstance(map_, OccupancyMap):
        return build_world(map_, cfg)
    return _world_by_name(os.fspath(map_), cfg)
