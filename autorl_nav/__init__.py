"""autorl-nav: robot navigation behaviours learned end to end, with reward and network found by search."""

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

for _id, _task in (("autorl_nav/P2P-v0", "p2p"), ("autorl_nav/PF-v0", "pf")):
    if _id not in registry:
        register(id=_id, entry_point="autorl_nav.env.gym:NavGymEnv",
                 vector_entry_point="autorl_nav.env.gym:NavVectorEnv", kwargs={"task": _task})
