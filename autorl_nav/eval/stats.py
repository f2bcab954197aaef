"""Aggregates of the per-episode table with 95 % confidence intervals."""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from autorl_nav.eval.metrics import OUTCOMES

Z95 = 1.959963984540054  # two-sided 95 % normal quantile
GROUP_KEYS = ("policy", "task", "building", "sweep", "pedestrians", "bucket", "noise_source", "noise_level")
MEAN_COLUMNS = ("objective", "path_length_m", "time_s", "spl", "min_wall_clearance_m", "min_ped_clearance_m",
                "mean_abs_omega", "reversals")
UNIT_COLUMNS = ("objective", "spl")  # within [0, 1]; every mean column is >= 0, so intervals are clipped to that


def wilson(successes: int, n: int) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion (well-behaved at 0 and 1 and for small n)."""
    if n == 0:
        return (math.nan, math.nan)
    p = successes / n
    centre = (p + Z95**2 / (2 * n)) / (1 + Z95**2 / n)
    half = Z95 / (1 + Z95**2 / n) * math.sqrt(p * (1 - p) / n + Z95**2 / (4 * n * n))
    return (max(0.0, min(p, centre - half)), min(1.0, max(p, centre + half)))  # rounding: lo <= p <= hi


def mean_ci(x: np.ndarray, low: float = -math.inf, high: float = math.inf) -> tuple[float, float, float]:
    """(mean, low, high): the mean of the finite values of x and its 95 % Student t interval, clipped to the
    range [low, high] the values can take (NaN if none)."""
    x = np.asarray(x, np.float64)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return (math.nan, math.nan, math.nan)
    m = float(x.mean())
    if len(x) == 1:
        return (m, math.nan, math.nan)
    half = float(stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x)))
    return (m, max(low, m - half), min(high, m + half))


def aggregate(rows: list[dict]) -> list[dict]:
    """One row per (policy, cell): episodes, each outcome's rate with its Wilson interval, and the mean with
    its t interval of every metric in MEAN_COLUMNS; in the order groups first appear."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in GROUP_KEYS), []).append(r)
    out = []
    for key, members in groups.items():
        agg = dict(zip(GROUP_KEYS, key))
        n = len(members)
        agg["episodes"] = n
        for o in OUTCOMES:
            k = sum(m["outcome"] == o for m in members)
            lo, hi = wilson(k, n)
            agg.update({o: k / n, f"{o}_lo": lo, f"{o}_hi": hi})
        for c in MEAN_COLUMNS:
            bounds = (0.0, 1.0 if c in UNIT_COLUMNS else math.inf)
            agg[c], agg[f"{c}_lo"], agg[f"{c}_hi"] = mean_ci(np.array([m[c] for m in members], np.float64), *bounds)
        out.append(agg)
    return out
