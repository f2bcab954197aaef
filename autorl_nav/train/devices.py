"""A population spread over the CPU cores: one JAX CPU device per core, agents split along their leading axis.

XLA runs the small DDPG networks' programs on about one thread however many agents a population vmaps
(bench/notes/train_throughput.md, "One device per core"), so a second core only helps when the population is split over two
devices. Call use_cpu_cores() before JAX first computes anything (the CLI does); train() then shards every
population whose size the device count divides."""

from __future__ import annotations

import math
import os
import warnings

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

ENV_VAR = "AUTORL_NAV_CPU_DEVICES"  # how many CPU devices; default: the cores this process may run on


def use_cpu_cores(n: int | None = None) -> int:
    """Ask JAX for n CPU devices (default $AUTORL_NAV_CPU_DEVICES, else the usable cores) before its backend starts;
    returns how many it has (with a warning if JAX had started with another count). ValueError naming the
    variable for a value that is not a positive integer."""
    if n is None:
        text = os.environ.get(ENV_VAR, "")
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
        n = int(text) if text.strip().isdigit() else cores if not text else 0
        if n < 1:
            raise ValueError(f"{ENV_VAR} must be a positive integer, got {text!r}")
    try:
        jax.config.update("jax_num_cpu_devices", n)
    except RuntimeError:  # JAX has already computed: keep the devices it started with
        have = len(jax.devices("cpu"))
        if have != n:
            warnings.warn(f"JAX started before use_cpu_cores({n}): training runs on its {have} CPU device(s)",
                          stacklevel=2)
        return have
    return n


def population_sharding(k: int) -> NamedSharding | None:
    """Sharding of a leading agent axis of size k over the most default-backend devices that divide k; None if one."""
    devices = jax.devices()
    d = math.gcd(k, len(devices))
    return None if d == 1 else NamedSharding(Mesh(np.array(devices[:d]), ("agents",)), PartitionSpec("agents"))


def spread(tree, sharding: NamedSharding | None, replicate: bool = False):
    """tree placed along sharding (leading axis split), or copied whole to each of its devices (replicate)."""
    if sharding is None:
        return tree
    return jax.device_put(tree, NamedSharding(sharding.mesh, PartitionSpec()) if replicate else sharding)


def placed_like(tree, like):
    """tree with each leaf put where like's matching leaf lies (its sharding: zero-size leaves, which XLA keeps
    whole on every device, included), so that a jitted call given it reuses the program compiled for like."""
    return jax.tree.map(lambda a, ref: jax.device_put(a, ref.sharding), tree, like)
