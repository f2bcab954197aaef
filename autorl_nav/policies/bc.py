"""Behaviour cloning of APF (the paper's BC baseline): transitions from successful APF episodes, the AutoRL P2P
actor's network, supervised regression of the normalized action.

The paper: 100,000 training and 10,000 test transitions from successful APF episodes with goals 5-10 m away,
300 epochs of 20 batches of 512, 92 % test accuracy. Our accuracy counts a test action as right when both of its
normalized components (in [-1, 1]) are within 0.1 of APF's (5 % of each range); we also report the mean squared
error of the normalized action.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm import tqdm

from autorl_nav.env.config import EnvConfig, EnvParams, eval_params, make_config, make_params
from autorl_nav.env.env import NavEnv
from autorl_nav.env.world_cache import get_world
from autorl_nav.policies.apf import apf_policy
from autorl_nav.policies.base import Policy
from autorl_nav.policies.networks import actor_apply, init_actor, obs_scale
from autorl_nav.policies.saved import save_policy
from autorl_nav.sim.grid import World

ACCURACY_TOL = 0.1  # a normalized action component counts as right within this of the teacher's


class Transitions(NamedTuple):
    """(N, obs_dim) observations and (N, 2) teacher actions (v [m/s], omega [rad/s])."""

    obs: np.ndarray
    action: np.ndarray


class BCReport(NamedTuple):
    """Held-out imitation error of a trained BC actor."""

    train: int  # training transitions
    test: int  # held-out transitions
    test_mse: float  # mean squared error of the normalized action [1]
    test_accuracy: float  # fraction of test actions with both components within ACCURACY_TOL
    episodes: int  # teacher episodes run
    teacher_success: float  # fraction of them that succeeded (only those are kept)


HOLD_STEPS = 10  # teacher transitions kept after its first arrival at the goal [steps]


def _episodes(env: NavEnv, teacher: Policy, params: EnvParams, world: World, key: jax.Array, batch: int,
              n_steps: int):
    """(batch, n_steps, obs_dim) observations, (batch, n_steps, 2) actions, (batch, n_steps) alive, (batch, n_steps)
    success so far (before each step's action), (batch,) success at the end."""
    def one(k):
        k_reset, k_pol, k_run = jax.random.split(k, 3)
        state, obs = env.reset(k_reset, params, world)

        def body(c, kk):
            state, obs, carry, ended, success = c
            k_act, k_step = jax.random.split(kk)
            action, carry = teacher.act(carry, obs, k_act)
            nxt, nobs, _, term, trunc, info = env.step(k_step, state, action, params, world)
            alive = ~ended
            out = (obs, action, alive, success)
            keep = lambda a, b: jax.tree.map(lambda x, y: jnp.where(alive, x, y), a, b)
            c = (keep(nxt, state), keep(nobs, obs), keep(carry, c[2]), ended | term | trunc,
                 jnp.where(alive, info.success, success))
            return c, out
        init = (state, obs, teacher.init(k_pol), jnp.bool_(False), jnp.bool_(False))
        (*_, success), (o, a, alive, so_far) = jax.lax.scan(body, init, jax.random.split(k_run, n_steps))
        return o, a, alive, so_far, success
    return jax.jit(jax.vmap(one))(jax.random.split(key, batch))


def collect(cfg: EnvConfig, teacher: Policy, params: EnvParams, world: World, n: int, seed: int,
            batch: int = 512, n_steps: int = 300) -> tuple[Transitions, int, float]:
    """n transitions from the teacher's successful episodes (evaluation rules), their episode count and success.

    An episode does not end at the goal: its transitions run until HOLD_STEPS after the teacher first reached the
    evaluation radius, so that the student also sees how the teacher closes in on the goal and stops there."""
    env = NavEnv(cfg)
    strict = eval_params(params, n_steps)._replace(goal_radius=jnp.zeros_like(params.goal_radius))
    obs, act, episodes, successes = [], [], 0, 0
    key = jax.random.key(seed)
    with tqdm(total=n, desc="BC: teacher transitions", unit="tr") as bar:
        while sum(len(a) for a in act) < n:
            key, sub = jax.random.split(key)
            o, a, alive, so_far, success = (np.asarray(x) for x in _episodes(env, teacher, strict, world, sub, batch,
                                                                              n_steps))
            episodes, successes = episodes + batch, successes + int(success.sum())
            hold = np.cumsum(so_far, axis=1) <= HOLD_STEPS  # up to HOLD_STEPS steps after the first arrival
            keep = alive & hold & success[:, None]
            obs.append(o[keep]), act.append(a[keep])
            bar.update(min(int(keep.sum()), n - bar.n))
            bar.set_postfix(teacher_success=f"{successes / episodes:.2f}")
            if episodes >= 200 * batch and successes == 0:
                raise RuntimeError(f"BC: the teacher {teacher.name} succeeded in none of {episodes} episodes")
    o, a = np.concatenate(obs)[:n], np.concatenate(act)[:n]
    return Transitions(o.astype(np.float32), a.astype(np.float32)), episodes, successes / episodes


def normalized_action(cfg: EnvConfig, action: np.ndarray) -> np.ndarray:
    """(..., 2) actions (v, omega) mapped to [-1, 1] per component, the actor's tanh range."""
    low, high = np.array([cfg.v_min, -cfg.w_max]), np.array([cfg.v_max, cfg.w_max])  # float64, as the labels
    return (2.0 * (action - low) / (high - low) - 1.0).astype(np.float32)


def fit(cfg: EnvConfig, widths: tuple[int, ...], train: Transitions, seed: int, epochs: int = 300,
        batches_per_epoch: int = 20, batch: int = 512, lr: float = 1e-3) -> list:
    """Actor layers trained by Adam on the mean squared error of the normalized action (the paper's schedule)."""
    scale = jnp.asarray(obs_scale(cfg))
    x, y = jnp.asarray(train.obs), jnp.asarray(normalized_action(cfg, train.action))
    k_init, k_data = jax.random.split(jax.random.key(seed))
    layers = init_actor(k_init, cfg.obs_dim, widths)
    opt = optax.adam(lr)
    loss = lambda l, xb, yb: jnp.mean((actor_apply(l, xb, scale) - yb) ** 2)

    @jax.jit
    def epoch(carry, key):
        def step(c, k):
            l, s = c
            i = jax.random.randint(k, (batch,), 0, x.shape[0])
            value, g = jax.value_and_grad(loss)(l, x[i], y[i])
            u, s = opt.update(g, s)
            return (optax.apply_updates(l, u), s), value
        carry, values = jax.lax.scan(step, carry, jax.random.split(key, batches_per_epoch))
        return carry, values.mean()

    carry = (layers, opt.init(layers))
    with tqdm(jax.random.split(k_data, epochs), desc="BC: epochs", unit="epoch") as bar:
        for k in bar:
            carry, value = epoch(carry, k)
            bar.set_postfix(mse=f"{float(value):.4f}")
    return carry[0]


def imitation_error(cfg: EnvConfig, layers: list, test: Transitions) -> tuple[float, float]:
    """(mean squared error, accuracy) of the actor's normalized actions against the teacher's on test."""
    pred = np.asarray(actor_apply(layers, jnp.asarray(test.obs), jnp.asarray(obs_scale(cfg))))
    err = pred - normalized_action(cfg, test.action)
    return float(np.mean(err**2)), float(np.mean(np.all(np.abs(err) <= ACCURACY_TOL, axis=-1)))


def build_bc(cfg: EnvConfig, widths: tuple[int, ...], teacher: Policy, params: EnvParams, world: World,
             n_train: int = 100_000, n_test: int = 10_000, seed: int = 0, epochs: int = 300) -> tuple[list, BCReport]:
    """(actor layers, report): collect n_train + n_test teacher transitions, fit on the first, test on the rest.
    The test transitions come from later episodes than the training ones."""
    data, episodes, success = collect(cfg, teacher, params, world, n_train + n_test, seed)
    train = Transitions(data.obs[:n_train], data.action[:n_train])
    test = Transitions(data.obs[n_train:], data.action[n_train:])
    layers = fit(cfg, widths, train, seed, epochs=epochs)
    mse, accuracy = imitation_error(cfg, layers, test)
    return layers, BCReport(train=n_train, test=n_test, test_mse=mse, test_accuracy=accuracy, episodes=episodes,
                            teacher_success=success)


def clone_apf(map_: str, out: str | Path, transitions: int = 100_000, test: int = 10_000, seed: int = 0,
              epochs: int = 300, *, widths: tuple[int, ...]) -> tuple[Path, BCReport]:
    """(out.npz path, report): APF cloned on map_ into an obs_dim -> widths -> 2 actor (v [m/s], omega [rad/s])."""
    world = get_world(map_)
    cfg = make_config("p2p")
    layers, report = build_bc(cfg, widths, apf_policy(cfg), make_params("p2p"), world, transitions, test, seed, epochs)
    meta = {"policy": "bc", "teacher": "apf", "map": map_, "seed": seed, **report._asdict()}
    path = save_policy(out, layers, obs_scale(cfg), *cfg.action_bounds,
                       dataclasses.asdict(cfg), meta=meta)
    return path, report
