"""A curriculum over a training pool's buildings, by sampling for learnability (Rutherford et al. 2024, JaxNav's
companion method): a building is drawn in proportion to p (1 - p), p the population's current success there, so
that training time goes to buildings that are learnable but not yet solved. Evaluation keeps its own distribution."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from autorl_nav.env.config import EnvParams, eval_params
from autorl_nav.env.env import NavEnv
from autorl_nav.eval.episodes import outcomes, rollout_batch
from autorl_nav.policies.networks import actor_policy
from autorl_nav.sim.grid import World, n_buildings
from autorl_nav.train import learners

PROBE_SEED = 3_000_017  # root of the probes' episodes (folded with the step); evaluation and training never use it
FLOOR = 0.1  # no building's weight falls below this share of the largest: none is forgotten


def learnability_weights(success: np.ndarray) -> np.ndarray:
    """(B,) draw weights, summing to 1, of buildings of success rates (B,): p (1 - p), at least FLOOR of the
    largest; uniform where every building is solved or unsolved alike."""
    score = np.asarray(success, np.float64) * (1.0 - np.asarray(success, np.float64))
    if score.max() <= 0:
        return np.full(len(score), 1.0 / len(score))
    score = np.maximum(score, FLOOR * score.max())
    return score / score.sum()


@functools.partial(jax.jit, static_argnums=(0, 1, 5))
def probe(env_cfg, episodes: int, actor, scale, params: EnvParams, max_steps: int, world: World,
          key: jax.Array) -> jax.Array:
    """(B,) success rate of a deterministic actor (layers, (obs_dim,) input scale) on `episodes` fresh episodes of
    evaluation rules in each building of the pool, drawn from key."""
    env = NavEnv(env_cfg)
    b = n_buildings(world)
    policy = actor_policy(actor, scale, *(jnp.asarray(x) for x in env_cfg.action_bounds), "actor")
    rules = eval_params(params, max_steps)
    k_scn, k_run = jax.random.split(key)
    only = jnp.eye(b, dtype=jnp.float32)  # row i: every draw in building i (log 0 = -inf: never drawn)
    draw = lambda w, k: env.sample_scenario(k, rules, world._replace(building_weights=w))
    keys = jax.random.split(k_scn, (b, episodes))
    scns = jax.vmap(lambda w, ks: jax.vmap(lambda k: draw(w, k))(ks))(only, keys)
    flat = jax.tree.map(lambda a: a.reshape(b * episodes, *a.shape[2:]), scns)
    traj = rollout_batch(env, policy, rules, world, flat, jax.random.split(k_run, b * episodes),
                         jnp.full((b * episodes,), max_steps), max_steps)
    return outcomes(traj).success.reshape(b, episodes).mean(1)


def probe_key(steps: int) -> jax.Array:
    """The probe's key after `steps` env steps per agent: fresh episodes at every probe, the same on a resume."""
    return jax.random.fold_in(jax.random.key(PROBE_SEED), steps)


def population_success(cfg, state, env_params: EnvParams, world: World, steps: int) -> np.ndarray:
    """(B,) success per training building, averaged over the population's agents (state, env_params (K, ...)),
    each probed on cfg.curriculum_episodes episodes per building."""
    key = probe_key(steps)
    rates = []
    for i in range(int(np.shape(env_params.max_steps)[0])):
        agent, params = (jax.tree.map(lambda a: a[i], t) for t in (state, env_params))
        actor, scale = learners.actor(cfg, agent)
        rates.append(probe(cfg.env, cfg.curriculum_episodes, actor, scale, params, cfg.eval_max_steps, world, key))
    return np.mean(np.asarray(rates), 0)
