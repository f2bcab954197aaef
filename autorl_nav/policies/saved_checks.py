"""Whether a saved actor is fit to drive a robot: finite arrays, a config its weights agree with, action bounds
within the robot's limits, a meta that is a mapping. NumPy only (deployment imports no JAX); each check returns
why not, naming the field (config.FIELD, meta.FIELD, an array's name), or None.
"""

from __future__ import annotations

import math

import numpy as np

CONFIG_INTS = {"n_beams": 1, "history": 1, "n_partial": 1, "max_waypoints": 2}  # int field -> its minimum
DEPLOY_FIELDS = ("task", "n_beams", "fov", "max_range", "history", "v_min", "v_max", "w_max")  # what a robot reads
PF_FIELDS = ("n_partial", "max_waypoints")  # and what a PF policy adds
ENV_PARAMS = ("goal_radius", "eval_goal_radius", "wp_spacing", "wp_radius")  # meta.env_params a robot reads [m]


def _number(x) -> bool:
    """x is a finite int or float (JSON number), not a bool."""
    try:
        return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
    except OverflowError:  # an int too large for a float
        return False


def config_problem(cfg: dict, obs_dim: int) -> str | None:
    """Why an actor's config is not one an obs_dim actor can drive a robot with (naming config.FIELD), or None;
    the checks of EnvConfig.__post_init__ for the fields deployment reads, without importing JAX."""
    if cfg.get("task") not in ("p2p", "pf"):
        return f"config.task must be 'p2p' or 'pf', got {cfg.get('task')!r}"
    for k in DEPLOY_FIELDS + (PF_FIELDS if cfg["task"] == "pf" else ()):
        if k not in cfg:
            return f"config.{k} missing"
    for k, lowest in CONFIG_INTS.items():
        if k in cfg and not (isinstance(cfg[k], int) and not isinstance(cfg[k], bool) and cfg[k] >= lowest):
            return f"config.{k} must be an integer >= {lowest}, got {cfg[k]!r}"
    bad = [k for k in ("fov", "max_range", "v_min", "v_max", "w_max") if not _number(cfg[k])]
    if bad:
        return f"config.{bad[0]} must be a finite number, got {cfg[bad[0]]!r}"
    ranges = {"fov": 0 < cfg["fov"] <= 2 * np.pi, "max_range": cfg["max_range"] > 0,
              "v_max": cfg["v_max"] > cfg["v_min"], "w_max": cfg["w_max"] > 0}
    bad = [k for k, ok in ranges.items() if not ok]
    if bad:
        return f"config.{bad[0]} out of range: {cfg[bad[0]]!r}"
    if cfg.get("pf_targets", "densified") not in ("densified", "vertices"):
        return f"config.pf_targets must be 'densified' or 'vertices', got {cfg['pf_targets']!r}"
    goal = 2 if cfg["task"] == "p2p" else 2 * cfg["n_partial"]
    if cfg["history"] * (cfg["n_beams"] + goal) != obs_dim:
        pf = "" if cfg["task"] == "p2p" else f", config.n_partial {cfg['n_partial']}"
        return (f"config.task {cfg['task']!r}, config.n_beams {cfg['n_beams']}, config.history {cfg['history']}"
                f"{pf} observe {cfg['history'] * (cfg['n_beams'] + goal)} inputs; the weights take {obs_dim}")
    return None


def limits(cfg: dict) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) (2,) float32 robot limits [v m/s, omega rad/s] of a sound config: [v_min, -w_max], [v_max, w_max]."""
    return (np.array([cfg["v_min"], -cfg["w_max"]], np.float32), np.array([cfg["v_max"], cfg["w_max"]], np.float32))


def bounds_problem(low: np.ndarray, high: np.ndarray, cfg: dict) -> str | None:
    """Why action bounds (2,) [m/s, rad/s] are inverted or past the robot limits of a sound config, or None."""
    if (low > high).any():
        return f"action_low {low.tolist()} above action_high {high.tolist()}"
    lo, hi = limits(cfg)
    if (low < lo).any():
        return f"action_low {low.tolist()} below the robot's limits in its config (v_min, -w_max) {lo.tolist()}"
    if (high > hi).any():
        return f"action_high {high.tolist()} above the robot's limits in its config (v_max, w_max) {hi.tolist()}"
    return None


def meta_problem(meta) -> str | None:
    """Why a policy's meta is not a mapping whose env_params (if any) are positive distances [m], or None."""
    if not isinstance(meta, dict):
        return f"meta must be a JSON object, got {type(meta).__name__}"
    trained = meta.get("env_params", {})
    if not isinstance(trained, dict):
        return f"meta.env_params must be a JSON object, got {type(trained).__name__}"
    bad = [k for k in ENV_PARAMS if k in trained and not (_number(trained[k]) and trained[k] > 0)]
    return f"meta.env_params.{bad[0]} must be a number > 0 [m], got {trained[bad[0]]!r}" if bad else None


def actor_problem(actor) -> str | None:
    """Why a NumpyActor (policies/saved.py) must not drive a robot (non-finite arrays, config, bounds, meta), or None."""
    arrays = {f"layer_{i}_{p}": a for i, lay in enumerate(actor.layers) for p, a in zip("wb", lay)}
    arrays.update(obs_scale=actor.obs_scale, action_low=actor.action_low, action_high=actor.action_high)
    bad = [k for k, a in arrays.items() if not np.isfinite(a).all()]
    if bad:
        return f"arrays {bad} hold NaN or inf"
    return (config_problem(actor.config, actor.obs_dim) or bounds_problem(actor.action_low, actor.action_high,
                                                                          actor.config) or meta_problem(actor.meta))
