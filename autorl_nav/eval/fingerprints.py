"""Content hashes of what an evaluation block depends on besides its cell: the policy and the building's map.

A resumed evaluation reuses a stored block only when both hashes match, so a policy file or a map replaced under
the same label is never reported with the old file's results.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from importlib import resources
from pathlib import Path

import yaml

from autorl_nav.env.config import EnvConfig
from autorl_nav.files import pair_paths
from autorl_nav.policies.apf import APF_DEFAULTS
from autorl_nav.policies.dwa import DWA_DEFAULTS
from autorl_nav.policies.registry import REGISTRY
from autorl_nav.policies.saved import BUNDLED_FILES, PolicyFileError, policy_file
from autorl_nav.sim.maps import MapError, OccupancyMap, bundled_map_names

CODE_PARAMS = {"apf": APF_DEFAULTS, "prm-apf": APF_DEFAULTS, "dwa": DWA_DEFAULTS, "prm-dwa": DWA_DEFAULTS}
SAVED_INSIDE = {"prm-rl": "ddpg-hand"}  # registry policies built on a bundled saved policy


def _digest(parts: list[bytes]) -> str:
    """Hex sha256 of byte strings, each length-prefixed (no two lists hash alike by concatenation)."""
    h = hashlib.sha256()
    for p in parts:
        h.update(len(p).to_bytes(8, "little"))
        h.update(p)
    return h.hexdigest()


def _json(obj) -> bytes:
    return json.dumps(obj, sort_keys=True, default=str).encode()


def _pair_bytes(stem: Path) -> list[bytes]:
    """The .npz and .json bytes of a saved policy pair."""
    npz, js, _ = pair_paths(stem)
    try:
        return [npz.read_bytes(), js.read_bytes()]
    except OSError as e:
        raise PolicyFileError(f"{e.filename}: cannot read the policy file to hash it ({e.strerror})") from None


def policy_sha256(spec: str, cfg: EnvConfig) -> str:
    """Hex sha256 of a policy: its files' bytes (.npz and .json) for a saved, bundled or autorl:RUN_DIR policy;
    its name, config and parameters for one defined in code (apf, dwa, prm-rl with its bundled network, ...)."""
    spec = str(spec)
    config = _json(dataclasses.asdict(cfg))
    if spec in BUNDLED_FILES or spec.startswith("autorl:"):
        return _digest([b"saved"] + _pair_bytes(policy_file(spec)))
    if spec in REGISTRY or not any(p.exists() for p in pair_paths(spec)[:2]):
        inside = [b for name in (SAVED_INSIDE.get(spec),) if name for b in _pair_bytes(policy_file(name))]
        return _digest([b"code", spec.encode(), config, _json(CODE_PARAMS.get(spec, {}))] + inside)
    return _digest([b"saved"] + _pair_bytes(Path(spec)))


def occupancy_sha256(m: OccupancyMap) -> str:
    """Hex sha256 of an in-memory map: its grid's bytes and shape, resolution and origin."""
    return _digest([b"grid", m.occupied.tobytes(), _json([m.occupied.shape, m.resolution, m.origin])])


def map_sha256(building: str | OccupancyMap) -> str:
    """Hex sha256 of a building's map: its YAML's bytes and its image's bytes (an OccupancyMap: its arrays)."""
    if isinstance(building, OccupancyMap):
        return occupancy_sha256(building)
    if building in bundled_map_names():
        with resources.as_file(resources.files("autorl_nav.maps")) as root:
            return _yaml_map_sha256(Path(root) / f"{building}.yaml")
    return _yaml_map_sha256(Path(building))


def _yaml_map_sha256(yaml_path: Path) -> str:
    """Hex sha256 of a map_server YAML's bytes and of the bytes of the image it names."""
    try:
        text = yaml_path.read_bytes()
        image = Path(yaml.safe_load(text)["image"])
        image = image if image.is_absolute() else yaml_path.parent / image
        return _digest([b"yaml", text, image.read_bytes()])
    except (OSError, yaml.YAMLError, KeyError, TypeError) as e:
        raise MapError(f"{yaml_path}: cannot read the map and its image to hash them ({e})") from None
