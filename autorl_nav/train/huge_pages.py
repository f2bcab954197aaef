"""Transparent huge pages for the replay memories: on Linux, ask the kernel to back each large CPU buffer with 2 MiB
pages, so that the batches' random reads from a 10⁶-transition memory stop missing the TLB on nearly every row
(bench/notes/train_throughput.md, "Huge pages for the replay memory": about 1.04 × more updates per second with a full memory).

Safe to call on any tree, any number of times: it skips small, non-CPU and key leaves, does nothing off Linux or
with AUTORL_NAV_HUGE_PAGES=0, and never changes a value. Where the kernel has THP set to `never`, or is older than
6.1 (no MADV_COLLAPSE), the advice is ignored or left to khugepaged."""

from __future__ import annotations

import ctypes
import os
import sys

import jax

ENV_VAR = "AUTORL_NAV_HUGE_PAGES"  # "0" turns the advice off
HUGE = 2 << 20  # [bytes] x86-64 and arm64 (4 KiB base pages) transparent huge page size
MIN_BYTES = 4 * HUGE  # smaller buffers are left alone
MADV_HUGEPAGE, MADV_COLLAPSE = 14, 25  # <linux/mman.h>


def _madvise():
    """libc's madvise(addr, length, advice) -> int, or None where there is none to call."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        fn = ctypes.CDLL(None, use_errno=True).madvise
    except (OSError, AttributeError):
        return None
    fn.argtypes, fn.restype = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int], ctypes.c_int
    return fn


def _cpu_buffers(tree):
    """(address, bytes) of every addressable CPU buffer of at least MIN_BYTES among tree's array leaves."""
    for leaf in jax.tree.leaves(tree):
        if not isinstance(leaf, jax.Array) or jax.dtypes.issubdtype(leaf.dtype, jax.dtypes.prng_key):
            continue
        for shard in leaf.addressable_shards:
            data = shard.data
            if data.nbytes >= MIN_BYTES and shard.device.platform == "cpu":
                yield data.unsafe_buffer_pointer(), data.nbytes


def huge_pages_enabled() -> bool:
    """Whether $AUTORL_NAV_HUGE_PAGES asks for the advice (unset or 1: yes, 0: no); ValueError naming it otherwise."""
    setting = os.environ.get(ENV_VAR, "1").strip()
    if setting not in ("0", "1", ""):
        raise ValueError(f"{ENV_VAR} must be 1 (advise huge pages, the default) or 0 (do not), got {setting!r}")
    return setting != "0"


def advise_huge_pages(tree) -> int:
    """Bytes of tree's large CPU buffers now advised to use huge pages (MADV_HUGEPAGE, then MADV_COLLAPSE to
    rebuild the pages already written); 0 where it does nothing. Each buffer's first and last partial 2 MiB keep
    small pages."""
    madvise = _madvise() if huge_pages_enabled() else None
    if madvise is None:
        return 0
    advised = 0
    for addr, size in _cpu_buffers(tree):
        start, end = -(-addr // HUGE) * HUGE, (addr + size) // HUGE * HUGE
        if end > start and madvise(start, end - start, MADV_HUGEPAGE) == 0:
            # MADV_COLLAPSE fails before Linux 6.1, with THP off, or over pages not written yet; pages written
            # later then fault in huge, and khugepaged rebuilds the rest in its own time
            madvise(start, end - start, MADV_COLLAPSE)
            advised += end - start
    return advised
