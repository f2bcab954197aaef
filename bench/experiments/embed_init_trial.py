"""The critic's observation embedding at init: its last layer drawn within the output layers' +-3e-3 (as train()
draws it) or within +-1/sqrt(fan-in) (the DDPG paper bounds only the output layers so). Trains 4 paper-P2P agents
of the default recipe in train_gdc3_wing with one of the two and prints one JSON line of held-out success and
collision curves (100 episodes every 100k env steps).

Run from the repository root: python bench/experiments/embed_init_trial.py small|fan_in [steps] [first seed] [buffer]
(defaults 500000 0 and TrainConfig's replay size, 10**6 since 2026-12-22; about 7 minutes on 2 idle cores;
--smoke: the arm defaults to small, and 2 agents train a few chunks)
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

sys.path[:0] = [str(Path(__file__).resolve().parents[i]) for i in (2, 1)]  # the repository root, then bench/

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from autorl_nav.policies import networks  # noqa: E402
from autorl_nav.train import ddpg  # noqa: E402
from autorl_nav.train.config import TrainConfig, make_hparams, make_train_config, stack_hparams  # noqa: E402
from autorl_nav.train.devices import use_cpu_cores  # noqa: E402
from autorl_nav.train.loop import train  # noqa: E402
from smoke import ARGS, SMOKE, TRAIN  # noqa: E402


def critic_with_fan_in_embedding(key, obs_dim, embed, joint, act_dim=2, bias_init="fan_in"):
    """networks.init_critic with the embedding's last weights and biases uniform +-1/sqrt(its fan-in)."""
    k_e, k_j = jax.random.split(key)
    sizes = (obs_dim, *embed)
    emb = networks.init_mlp(k_e, sizes, final_scale=float(1 / np.sqrt(sizes[-2])), bias_init=bias_init)
    return {"embed": emb, "joint": networks.init_mlp(k_j, (embed[-1] + act_dim, *joint, 1), bias_init=bias_init)}


def main() -> None:
    use_cpu_cores()  # before JAX computes: the 4 agents split over the cores
    arm = ARGS[0] if ARGS or not SMOKE else "small"
    steps = int(ARGS[1]) if len(ARGS) > 1 else TRAIN["total_steps"] if SMOKE else 500_000
    first = int(ARGS[2]) if len(ARGS) > 2 else 0
    buffer = int(ARGS[3]) if len(ARGS) > 3 else TRAIN["buffer_size"] if SMOKE else TrainConfig.buffer_size
    if arm not in ("small", "fan_in"):
        raise SystemExit(f"first argument: small or fan_in, not {arm!r}")
    if arm == "fan_in":
        ddpg.init_critic = critic_with_fan_in_embedding  # what init_agent calls
    cfg = make_train_config("p2p", **{**dict(map="train_gdc3_wing", eval_every=100_000, eval_episodes=100),
                                      **(TRAIN if SMOKE else {}), "total_steps": steps, "buffer_size": buffer})
    seeds = list(range(first, first + (2 if SMOKE else 4)))
    start = time.time()
    with tempfile.TemporaryDirectory() as out:
        res = train(cfg, stack_hparams([make_hparams("p2p") for _ in seeds]),
                    jax.vmap(jax.random.key)(jnp.array(seeds)), out_dir=out, progress=False)
    print(json.dumps({"embed_init": arm, "buffer_size": buffer, "seeds": seeds, "wall_s": round(time.time() - start),
                      "env_steps": res.eval_steps.tolist(),
                      "success": np.round(res.curves["success"], 3).T.tolist(),
                      "collision": np.round(res.curves["collision"], 3).T.tolist()}))


if __name__ == "__main__":
    main()
