"""Every policy by name: the paper's baselines, the bundled trained ones, and any saved policy file by path.

`make_policy(name_or_path)` returns (EnvConfig, Policy): the config says which task the policy drives and the
observation it expects, so that evaluation can build the matching env.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from autorl_nav.env.config import EnvConfig, make_config
from autorl_nav.files import pair_paths
from autorl_nav.policies.apf import apf_policy
from autorl_nav.policies.base import Policy
from autorl_nav.policies.dwa import dwa_policy
from autorl_nav.policies.guided import prm_rl
from autorl_nav.policies.networks import actor_policy, params_of
from autorl_nav.policies.saved import BUNDLED, BUNDLED_FILES, PolicyFileError, load_policy, policy_file


@dataclass(frozen=True)
class Entry:
    """A named policy: its task, what it is, and how to build it."""

    task: str  # "p2p" or "pf"
    kind: str  # "classical", "learned" or "guided"
    description: str
    build: Callable[[], tuple[EnvConfig, Policy]]


def saved_policy(path: str | Path, name: str | None = None) -> tuple[EnvConfig, Policy]:
    """(config, Policy) of a saved actor file (policies/saved.py format), run in JAX."""
    actor = load_policy(path)
    fields = {f.name for f in dataclasses.fields(EnvConfig)}
    try:
        cfg = EnvConfig(**{k: v for k, v in actor.config.items() if k in fields})
    except (TypeError, ValueError) as e:
        raise PolicyFileError(f"{pair_paths(path)[1]}: its config is not a valid EnvConfig ({e})") from None
    if cfg.obs_dim != actor.obs_dim:
        raise PolicyFileError(f"{pair_paths(path)[0]}: the actor takes {actor.obs_dim} inputs, its config "
                              f"observes {cfg.obs_dim}")
    return cfg, actor_policy(params_of(actor.layers), actor.obs_scale, actor.action_low, actor.action_high,
                             name or str(path))


def _bundled(name: str) -> Callable[[], tuple[EnvConfig, Policy]]:
    """A builder of a policy shipped in policies/bundled/."""
    return lambda: saved_policy(BUNDLED / BUNDLED_FILES[name], name)


def _prm_rl() -> tuple[EnvConfig, Policy]:
    """PRM-RL with the bundled hand-tuned P2P DDPG policy; its targets are the PRM path's vertices (the roadmap's
    nodes, as in Faust et al.), not the path densified every metre."""
    p2p_cfg, p2p = saved_policy(BUNDLED / BUNDLED_FILES["ddpg-hand"], "ddpg-hand")
    pf = make_config("pf", pf_targets="vertices")
    return pf, prm_rl(pf, p2p_cfg, p2p)


REGISTRY: dict[str, Entry] = {
    "apf": Entry("p2p", "classical", "artificial potential fields on lidar (Khatib 1986)",
                 lambda: (make_config("p2p"), apf_policy(make_config("p2p")))),
    "dwa": Entry("p2p", "classical", "dynamic window approach (Fox, Burgard, Thrun 1997)",
                 lambda: (make_config("p2p"), dwa_policy(make_config("p2p")))),
    "bc": Entry("p2p", "learned", "behaviour cloning of APF, the AutoRL P2P actor's network",
                _bundled("bc")),
    "ddpg-hand": Entry("p2p", "learned", "DDPG, the trainer's defaults (hand-tuned reward), P2P",
                       _bundled("ddpg-hand")),
    "ddpg-hand-pf": Entry("pf", "learned", "DDPG, the trainer's defaults (hand-tuned reward), path following",
                          _bundled("ddpg-hand-pf")),
    "p2p": Entry("p2p", "learned", "the pretrained P2P navigator: PPO over a pool of buildings (docs/pretrained.md)",
                 _bundled("p2p")),
    "pf": Entry("pf", "learned", "the pretrained path follower: PPO over a pool of buildings (docs/pretrained.md)",
                _bundled("pf")),
    "prm-apf": Entry("pf", "guided", "APF toward the next waypoint of a PRM guidance path (Chiang et al. 2015)",
                     lambda: (make_config("pf"), apf_policy(make_config("pf")))),
    "prm-dwa": Entry("pf", "guided", "DWA toward the next waypoint of a PRM guidance path",
                     lambda: (make_config("pf"), dwa_policy(make_config("pf")))),
    "prm-rl": Entry("pf", "guided", "the ddpg-hand P2P policy from waypoint to waypoint (Faust et al. 2018)", _prm_rl),
}


def policy_names() -> list[str]:
    """Names make_policy knows (besides paths of saved policy files)."""
    return list(REGISTRY)


def saved_file(name_or_path: str | Path) -> Path:
    """The saved policy file (stem) behind a bundled name, autorl:RUN_DIR or a path (policies/saved.policy_file);
    ValueError naming what is missing, and saying so when the name is a classical policy."""
    if str(name_or_path) in REGISTRY and str(name_or_path) not in BUNDLED_FILES:
        raise ValueError(f"{name_or_path}: a classical policy, not a saved network; saved ones: "
                         f"{sorted(BUNDLED_FILES)}, a file path, or autorl:RUN_DIR")
    return policy_file(name_or_path)


def make_policy(name_or_path: str | Path) -> tuple[EnvConfig, Policy]:
    """(config, Policy) of a registered name or of a saved policy file; a clear error for anything else."""
    if str(name_or_path) in REGISTRY:
        return REGISTRY[str(name_or_path)].build()
    npz, js, _ = pair_paths(name_or_path)
    if npz.exists() or js.exists():
        return saved_policy(name_or_path)
    raise ValueError(f"unknown policy {str(name_or_path)!r}: not one of {policy_names()} and no saved policy "
                     f"file {npz} / {js}")
