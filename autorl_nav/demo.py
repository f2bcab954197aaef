"""The quick-start job: a random and a straight-to-goal policy in the training building, with a picture."""

from __future__ import annotations

import json
import time
from pathlib import Path

import jax
import numpy as np
from tqdm import tqdm

from autorl_nav.env.config import eval_params, make_config, make_params
from autorl_nav.env.env import NavEnv
from autorl_nav.env.world_cache import get_world
from autorl_nav.eval.rollout import rollout
from autorl_nav.plots import episodes_in_map_coordinates, map_coordinates, plot_trajectories
from autorl_nav.policies.scripted import random_policy, straight_to_goal
from autorl_nav.sim.maps import load_map


def run_demo(map_name: str, task: str, episodes: int, seed: int, out_dir: Path, steps: int = 500) -> dict:
    """Roll out both scripted policies on the same evaluation episodes; write trajectories.png/.svg (map
    coordinates) and summary.json."""
    out_dir = Path(out_dir)
    t0 = time.perf_counter()
    world = get_world(map_name)
    shift = np.asarray(load_map(map_name).origin[:2], np.float64)  # map-local (the simulator's) -> map coordinates
    cfg = make_config(task)
    env = NavEnv(cfg)
    params = eval_params(make_params(task))
    keys = jax.random.split(jax.random.key(seed), episodes)
    scenarios = jax.vmap(env.sample_scenario, in_axes=(0, None, None))(keys, params, world)
    summary, drawn = {"map": map_name, "task": task, "episodes": episodes, "seed": seed, "policies": {}}, {}
    for policy in tqdm([random_policy(cfg), straight_to_goal(cfg)], desc="policies", unit="policy"):
        run = jax.jit(jax.vmap(lambda s, k: rollout(env, policy, params, world, s, k, steps)))
        tr = jax.tree.map(np.asarray, run(scenarios, keys))
        collided = tr.collision.any(-1)
        summary["policies"][policy.name] = {
            "success": float(tr.success.mean()),
            "collision": float(collided.mean()),
            "timeout": float((~tr.terminated).mean()),
            "mean_objective": float(tr.objective.mean()),
            "mean_return": float(tr.rewards.sum(-1).mean()),
            "mean_steps": float(tr.length.mean()),
        }
        drawn[policy.name] = [
            {"poses": tr.poses[i, : tr.length[i] + 1], "goal": scenarios.goal[i], "success": tr.success[i],
             "path": scenarios.path[i, : int(scenarios.path_len[i])] if task == "pf" else None}
            for i in range(episodes)
        ]
    occupied = np.asarray(world.sector_dist[0]) == 255
    figs = plot_trajectories(occupied, float(world.resolution), tuple(map_coordinates(world.origin, shift)),
                             episodes_in_map_coordinates(drawn, shift), out_dir / "trajectories",
                             title=f"{task.upper()} in {map_name}: {episodes} evaluation episodes")
    summary["figures"] = [str(p) for p in figs]
    summary["wall_s"] = round(time.perf_counter() - t0, 2)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary
