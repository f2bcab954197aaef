"""How a phase names its winner: its top trials are trained again with fresh training seeds, and every seed's
policy is re-evaluated on fresh episodes, so that neither a lucky evaluation nor a lucky training seed wins.
Re-evaluations are stored per seed under "number/replica" (replica 0: the trial's own training run)."""

from __future__ import annotations

import hashlib

import numpy as np

METRICS = ("objective", "success", "shaped_return")


def run_key(number: int, replica: int) -> str:
    """'7/2': the key of trial 7's training seed 2 in the stored re-evaluations."""
    return f"{number}/{replica}"


def missing_seeds(runs: dict, numbers, seeds: int) -> list[tuple[int, int]]:
    """(number, replica) pairs, replica 1 .. seeds-1, that have no stored training run yet."""
    return [(n, r) for n in sorted(numbers) for r in range(1, seeds) if run_key(n, r) not in runs]


def split_evenly(items: list, most: int) -> list[list]:
    """items in ceil(len / most) consecutive parts whose sizes differ by at most one."""
    parts = -(-len(items) // most)
    bounds = np.linspace(0, len(items), parts + 1).round().astype(int)
    return [items[a:b] for a, b in zip(bounds[:-1], bounds[1:])]


def members_tag(members: list[tuple[int, int]]) -> str:
    """A short name for a set of (number, replica) agents: a population directory is never reused by another."""
    return hashlib.sha1(repr(sorted(members)).encode()).hexdigest()[:10]


def judged(runs: dict, number: int, seeds: int) -> dict:
    """A trial's re-evaluation over its `seeds` training seeds: the means of METRICS over the seeds that trained
    (seed 0, the trial's own run, always did), objective_se the standard error of the mean over those seeds (one
    seed: its evaluation's), the seeds' own objectives (None: diverged), and how many diverged."""
    got = [runs[run_key(number, r)] for r in range(seeds)]
    ok = [g for g in got if not g.get("failed")]
    out = {"seeds": seeds, "failed_seeds": len(got) - len(ok), "seed_objectives": [g.get("objective") for g in got]}
    out.update({m: float(np.mean([g[m] for g in ok])) for m in METRICS})
    spread = [g["objective"] for g in ok]
    out["objective_se"] = (float(np.std(spread, ddof=1) / np.sqrt(len(ok))) if len(ok) > 1
                           else float(ok[0]["objective_se"]))
    return out
