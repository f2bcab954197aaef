"""Safe checkpoints of JAX/NumPy pytrees: path.npz (one array per leaf) + path.json (meta, manifest, sha256, versions).

Never pickle: leaves are stored as plain numeric arrays keyed by `jax.tree_util.keystr` of their path, typed PRNG
keys as their key data plus the impl name. Loading needs a template pytree (real arrays, or `jax.eval_shape` /
`jax.ShapeDtypeStruct` leaves) that gives the structure; every shape and dtype is checked against it.
The atomic file-pair writing (autorl_nav.files) is shared with the saved-policy format (autorl_nav.policies.saved).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from autorl_nav.files import pair_paths, read_doc, read_pair, write_pair

FORMAT = "autorl-nav-checkpoint"
VERSION = 1
_FIELDS = ("format", "version", "meta", "manifest", "sha256")


class CheckpointError(ValueError):
    """A checkpoint is missing, corrupt or does not match what is being loaded; names the file."""


def _is_key(dtype) -> bool:
    """Whether dtype is a typed PRNG key dtype (jax.random.key)."""
    return jnp.issubdtype(dtype, jax.dtypes.prng_key)


def _spec(leaf) -> dict:
    """Manifest entry {"shape", "dtype"[, "impl"]} of a leaf (array, ShapeDtypeStruct, or Python scalar)."""
    if not hasattr(leaf, "dtype"):
        leaf = np.asarray(leaf)
    spec = {"shape": [int(n) for n in leaf.shape], "dtype": str(leaf.dtype)}
    if _is_key(leaf.dtype):
        spec["impl"] = str(jax.random.key_impl(leaf)) if isinstance(leaf, jax.Array) else None
    return spec


def _flatten(tree) -> tuple[list[str], list, Any]:
    """(leaf keys, leaves, treedef) of a pytree; keys are jax.tree_util.keystr of each leaf's path."""
    with_paths, treedef = jax.tree_util.tree_flatten_with_path(tree)
    return [jax.tree_util.keystr(p) for p, _ in with_paths], [leaf for _, leaf in with_paths], treedef


def save_checkpoint(path: str | Path, tree, meta: dict) -> Path:
    """Write tree to path.npz and path.json atomically (json renamed last); meta must be JSON-serialisable."""
    keys, leaves, _ = _flatten(tree)
    if len(set(keys)) != len(keys):
        raise ValueError("save_checkpoint: two leaves share a key path")
    arrays, manifest = {}, {}
    for key, leaf in zip(keys, leaves):
        manifest[key] = _spec(leaf)
        if "impl" in manifest[key]:
            arrays[key] = np.asarray(jax.random.key_data(leaf))
        else:
            arrays[key] = np.asarray(leaf)
            if arrays[key].dtype.kind not in "biufc":
                raise TypeError(f"save_checkpoint: leaf {key} has unsupported dtype {arrays[key].dtype}")
    doc = {"format": FORMAT, "version": VERSION, "meta": meta, "manifest": manifest}
    return write_pair(path, arrays, doc)


def read_sidecar(path: str | Path) -> dict:
    """The checkpoint's whole json sidecar (format, version, meta, manifest, sha256, versions, git_revision)."""
    return read_doc(path, CheckpointError, _FIELDS)


def read_meta(path: str | Path) -> dict:
    """The meta dict saved with the checkpoint, read from the json alone (cheap; the npz is not opened)."""
    return read_sidecar(path)["meta"]


def _restore(name: str, key: str, spec: dict, arr: np.ndarray):
    """The leaf stored under key, checked against its manifest spec: a jnp array (typed PRNG keys rewrapped), or
    the NumPy array itself where JAX cannot hold its dtype (float64/int64 with x64 disabled), so bits are kept."""
    try:
        if "impl" in spec:
            leaf = jax.random.wrap_key_data(jnp.asarray(arr), impl=spec["impl"])
        else:
            leaf = jnp.asarray(arr) if jax.dtypes.canonicalize_dtype(arr.dtype) == arr.dtype else arr
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"{name}: leaf {key} cannot be restored ({e})") from None
    if list(leaf.shape) != spec["shape"] or str(leaf.dtype) != spec["dtype"]:
        raise CheckpointError(f"{name}: leaf {key} is {str(leaf.dtype)}{list(leaf.shape)}, "
                              f"its manifest says {spec['dtype']}{spec['shape']}")
    return leaf


def load_checkpoint(path: str | Path, template) -> tuple[Any, dict]:
    """(tree shaped like template, filled from path.npz as jnp arrays of the stored dtypes; meta dict)."""
    npz, js, _ = pair_paths(path)
    doc, arrays = read_pair(path, CheckpointError, _FIELDS)
    if doc["format"] != FORMAT or doc["version"] != VERSION:
        raise CheckpointError(f"{js}: format {doc['format']!r} version {doc['version']!r}, "
                              f"expected {FORMAT!r} version {VERSION}")
    manifest = doc["manifest"]
    keys, leaves, treedef = _flatten(template)
    missing, extra = sorted(set(keys) - set(manifest)), sorted(set(manifest) - set(keys))
    if missing or extra:
        raise CheckpointError(f"{npz}: leaves differ from the template: missing {missing}, extra {extra}")
    if set(arrays) != set(manifest):
        raise CheckpointError(f"{npz}: arrays do not match the manifest in {js.name}")
    out = []
    for key, leaf in zip(keys, leaves):
        want, found = _spec(leaf), manifest[key]
        if want["shape"] != found["shape"] or want["dtype"] != found["dtype"]:
            raise CheckpointError(f"{npz}: leaf {key}: template expects {want['dtype']}{want['shape']}, "
                                  f"file has {found['dtype']}{found['shape']}")
        if want.get("impl") not in (None, found.get("impl")):
            raise CheckpointError(f"{npz}: leaf {key}: template key impl {want['impl']}, file has {found['impl']}")
        out.append(_restore(str(npz), key, found, arrays[key]))
    return jax.tree_util.tree_unflatten(treedef, out), doc["meta"]
