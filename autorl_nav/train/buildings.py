"""The buildings of a training run: its training pool (maps and random floor plans) and its validation buildings,
kept apart, each as one World (sim/pool.py)."""

from __future__ import annotations

import functools
import os
from importlib import resources
from pathlib import Path

from autorl_nav.env.world_cache import get_world
from autorl_nav.sim.floorplans import TRAIN_SEEDS, VALIDATION_SEEDS, random_floorplan, scattered
from autorl_nav.sim.grid import World, WorldConfig, build_world
from autorl_nav.sim.maps import bundled_map_names, load_map
from autorl_nav.sim.pool import PoolError, available_bytes, pool_bytes, pool_world, world_bytes

EVAL_PATH_SEED = 1_000_003  # PF evaluation paths come from a pool that training never samples
MEMORY_SHARE = 0.5  # a pool may take at most this share of the memory available when it is built


def training_names(cfg) -> list[str]:
    """The training pool: cfg.map, cfg.maps, cfg.scatter scattered copies of each of them ('scatter:SEED:MAP',
    seeds from TRAIN_SEEDS), then cfg.procedural random floor plans."""
    maps = [cfg.map, *cfg.maps]
    copies = [f"scatter:{TRAIN_SEEDS + i}:{m}" for m in maps for i in range(cfg.scatter)]
    return [*maps, *copies, *(f"floorplan:{TRAIN_SEEDS + i}" for i in range(cfg.procedural))]


def validation_names(cfg) -> list[str]:
    """The validation buildings: cfg.val_maps, then cfg.val_procedural random floor plans (seeds from
    VALIDATION_SEEDS); none: validation runs on held-out episodes of the training pool."""
    return [*cfg.val_maps, *(f"floorplan:{VALIDATION_SEEDS + i}" for i in range(cfg.val_procedural))]


def _map_file(name: str) -> Path:
    """The YAML file of a bundled map name or a YAML path."""
    return Path(str(resources.files("autorl_nav.maps") / f"{name}.yaml")) if name in bundled_map_names() else Path(name)


def _same_map(a: str, b: str) -> bool:
    """Whether two map names or YAML paths name one map file."""
    if a == b:
        return True
    fa, fb = _map_file(a), _map_file(b)
    return fa.exists() and fb.exists() and os.path.samefile(fa, fb)


def check_apart(train: list[str], val: list[str]) -> None:
    """PoolError naming the map that is both a training and a validation building."""
    for v in val:
        if any(_same_map(v, t) for t in train):
            raise PoolError(f"{v}: is a training building and a validation building; validation needs buildings "
                            f"that training never sees")


@functools.lru_cache(maxsize=64)
def building(name: str, cfg: WorldConfig) -> World:
    """The World of a bundled map name, a ROS map YAML path, 'floorplan:SEED' or 'scatter:SEED:MAP' (the map with
    small obstacles scattered in its open space, sim/floorplans.scattered)."""
    if name.startswith("floorplan:"):
        return build_world(random_floorplan(int(name.split(":", 1)[1])), cfg)
    if name.startswith("scatter:"):
        _, seed, map_ = name.split(":", 2)
        return build_world(scattered(load_map(map_), int(seed)), cfg)
    return get_world(name, cfg)


def pool(names: list[str], cfg: WorldConfig, copies: int = 1) -> World:
    """One World of the named buildings; PoolError when the pool, `copies` times (one per device), would take more
    than MEMORY_SHARE of the memory available."""
    worlds = [building(n, cfg) for n in names]
    if len(worlds) == 1:
        return worlds[0]
    need = pool_bytes(worlds) * copies
    free = available_bytes()
    if free is not None and need > MEMORY_SHARE * free:
        sizes = ", ".join(f"{n} {world_bytes(w) / 2**20:.0f} MiB" for n, w in zip(names, worlds))
        raise PoolError(f"a pool of {len(names)} buildings needs {need / 2**30:.1f} GiB ({copies} copies of its "
                        f"atlas), over {MEMORY_SHARE:.0%} of the {free / 2**30:.1f} GiB available; use fewer or "
                        f"smaller buildings ({sizes})")
    return pool_world(worlds, names)


def run_worlds(cfg, copies: int = 1) -> tuple[World, World]:
    """(training world, validation world) of a TrainConfig: the pool, and its validation buildings or (none named) the
    pool again, with PF evaluation paths from a separate path pool."""
    world_cfg = WorldConfig(robot_radius=cfg.env.robot_radius)
    train_names, val_names = training_names(cfg), validation_names(cfg)
    check_apart(train_names, val_names)
    train = pool(train_names, world_cfg, copies)
    if val_names:
        return train, pool(val_names, world_cfg, copies)
    if cfg.env.task == "pf":
        return train, pool(train_names, WorldConfig(robot_radius=cfg.env.robot_radius, seed=EVAL_PATH_SEED), copies)
    return train, train
