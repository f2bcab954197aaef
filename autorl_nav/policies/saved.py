"""A trained actor as a file pair (.npz arrays + .json sidecar) and a NumPy-only actor that runs it; imports no JAX.

The pair is written and read by autorl_nav.files (atomic, sha256-checked, with provenance), as checkpoints are.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from autorl_nav.files import pair_paths, read_pair, write_pair
from autorl_nav.policies.saved_checks import actor_problem, meta_problem

FORMAT = "autorl-nav-policy"
VERSION = 1
BUNDLED = Path(__file__).parent / "bundled"  # trained policies shipped with the package (docs/baselines.md)
BUNDLED_FILES = {"bc": "bc_p2p", "ddpg-hand": "ddpg_hand_p2p", "ddpg-hand-pf": "ddpg_hand_pf",
                 "p2p": "pretrained_p2p", "pf": "pretrained_pf"}  # name -> file stem


class PolicyFileError(ValueError):
    """A policy file is missing, corrupt or malformed; names the file."""


def _check_chain(shapes: list[tuple], obs_dim: int) -> str | None:
    """Why these (w shape, b shape) pairs are not an obs_dim -> ... -> 2 MLP, or None if they are."""
    n_in = obs_dim
    for i, (w, b) in enumerate(shapes):
        if len(w) != 2 or w[0] != n_in or tuple(b) != (w[1],):
            return f"layer {i}: w {tuple(w)}, b {tuple(b)} do not follow an input of {n_in}"
        n_in = w[1]
    return None if shapes and n_in == 2 else f"last layer outputs {n_in}, expected 2"


def save_policy(path: str | Path, actor_layers, obs_scale, action_low, action_high, config,
                meta: dict | None = None) -> Path:
    """Write an actor ([{"w": (n_in, n_out), "b": (n_out,)}, ...], jax or numpy) as path.npz + path.json."""
    pairs = [(lay["w"], lay["b"]) if isinstance(lay, dict) else tuple(lay) for lay in actor_layers]
    arrays = {}
    for i, (w, b) in enumerate(pairs):
        arrays[f"layer_{i}_w"], arrays[f"layer_{i}_b"] = np.asarray(w, np.float32), np.asarray(b, np.float32)
    for name, v in (("obs_scale", obs_scale), ("action_low", action_low), ("action_high", action_high)):
        arrays[name] = np.asarray(v, np.float32)
    shapes = [(arrays[f"layer_{i}_w"].shape, arrays[f"layer_{i}_b"].shape) for i in range(len(pairs))]
    why = _check_chain(shapes, arrays["obs_scale"].shape[0] if arrays["obs_scale"].ndim == 1 else -1)
    if why or arrays["action_low"].shape != (2,) or arrays["action_high"].shape != (2,):
        raise ValueError(f"save_policy: not an obs_dim -> 2 actor with (2,) action bounds: {why}")
    config = dataclasses.asdict(config) if dataclasses.is_dataclass(config) else dict(config)
    doc = {"format": FORMAT, "version": VERSION, "layers": [list(w) for w, _ in shapes], "config": config,
           "meta": dict(meta or {})}
    return write_pair(path, arrays, doc)


@dataclass(frozen=True, eq=False)
class NumpyActor:
    """A deterministic DDPG actor in float32 NumPy: obs (..., obs_dim) -> (v [m/s], omega [rad/s])."""

    layers: tuple[tuple[np.ndarray, np.ndarray], ...]  # ((w (n_in, n_out), b (n_out,)), ...) float32
    obs_scale: np.ndarray  # (obs_dim,) float32 input scaling
    action_low: np.ndarray  # (2,) float32 [m/s, rad/s]
    action_high: np.ndarray  # (2,) float32 [m/s, rad/s]
    config: dict  # environment configuration the actor was trained for (EnvConfig fields)
    meta: dict  # free-form provenance written by the trainer

    @property
    def obs_dim(self) -> int:
        """Length of the flat observation the actor expects."""
        return int(self.obs_scale.shape[0])

    def normalized(self, obs) -> np.ndarray:
        """(..., 2) float32 normalized action in [-1, 1]; mirrors networks.actor_apply."""
        x = np.asarray(obs, np.float32)
        if x.shape[-1:] != (self.obs_dim,):
            raise ValueError(f"observation must end in ({self.obs_dim},), got shape {x.shape}")
        x = x * self.obs_scale
        for w, b in self.layers[:-1]:
            x = np.maximum(x @ w + b, np.float32(0))
        w, b = self.layers[-1]
        return np.tanh(x @ w + b)

    def act(self, obs) -> np.ndarray:
        """(..., 2) float32 action (v [m/s], omega [rad/s]) for observations (..., obs_dim)."""
        u = self.normalized(obs)
        return self.action_low + (u + np.float32(1)) * np.float32(0.5) * (self.action_high - self.action_low)


def load_policy(path: str | Path) -> NumpyActor:
    """The NumpyActor stored at path (with or without suffix), a bundled name or autorl:RUN_DIR; PolicyFileError
    naming the file and field if it is not sound or not fit to drive the robot its config describes."""
    path = policy_file(path)
    doc, arrays = read_pair(path, PolicyFileError, ("format", "version", "layers", "config", "sha256"))
    npz, js, _ = pair_paths(path)
    if doc["format"] != FORMAT or doc["version"] != VERSION or not isinstance(doc["config"], dict):
        raise PolicyFileError(f"{js}: format {doc['format']!r} version {doc['version']!r} with a config dict, "
                              f"expected {FORMAT!r} version {VERSION}")
    meta = {} if doc.get("meta") is None else doc["meta"]
    why = meta_problem(meta)
    if why:
        raise PolicyFileError(f"{js}: {why}")
    n = len(doc["layers"]) if isinstance(doc["layers"], list) else 0
    names = [f"layer_{i}_{p}" for i in range(n) for p in "wb"] + ["obs_scale", "action_low", "action_high"]
    missing, extra = sorted(set(names) - set(arrays)), sorted(set(arrays) - set(names))
    if missing or extra:
        raise PolicyFileError(f"{npz}: arrays do not match {js.name}: missing {missing}, extra {extra}")
    bad = [k for k in names if arrays[k].dtype != np.float32]
    if bad:
        raise PolicyFileError(f"{npz}: arrays {bad} are not float32")
    layers = tuple((arrays[f"layer_{i}_w"], arrays[f"layer_{i}_b"]) for i in range(n))
    scale = arrays["obs_scale"]
    why = _check_chain([(w.shape, b.shape) for w, b in layers], scale.shape[0] if scale.ndim == 1 else -1)
    if why is None and [list(w.shape) for w, _ in layers] != doc["layers"]:
        why = f"layer shapes differ from {js.name}"
    if why or arrays["action_low"].shape != (2,) or arrays["action_high"].shape != (2,):
        raise PolicyFileError(f"{npz}: not an obs_dim -> 2 actor with (2,) action bounds: {why}")
    for a in arrays.values():
        a.setflags(write=False)
    actor = NumpyActor(layers, scale, arrays["action_low"], arrays["action_high"], dict(doc["config"]), dict(meta))
    why = actor_problem(actor)  # the controller's check of an actor handed to it in memory
    if why:
        raise PolicyFileError(f"{npz}, {js}: {why}")
    return actor


def policy_file(spec: str | Path) -> Path:
    """The saved policy file (stem) behind a bundled name, autorl:RUN_DIR (a search's best) or a path;
    PolicyFileError naming what is missing."""
    spec = str(spec)
    if spec in BUNDLED_FILES:
        return BUNDLED / BUNDLED_FILES[spec]
    path = Path(spec[len("autorl:"):]) / "best_policy" if spec.startswith("autorl:") else Path(spec)
    npz, js, _ = pair_paths(path)
    if not (npz.exists() or js.exists()):
        kind = "no best policy of a finished autorl-nav search" if spec.startswith("autorl:") else "no saved policy file"
        raise PolicyFileError(f"{spec}: {kind} ({npz} / {js}); saved ones: {sorted(BUNDLED_FILES)}, a file path, "
                              f"or autorl:RUN_DIR")
    return path
