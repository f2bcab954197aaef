"""The training loop: run directory contents, best policies, checkpoint spacing, bad checkpoints, devices (a
resumed crash: test_train_outdir.py)."""

import dataclasses
import json
import logging
import re

import jax
import numpy as np
import pytest

from autorl_nav.env.config import make_config
from autorl_nav.policies.saved import load_policy
from autorl_nav.train import loop
from autorl_nav.train.checkpoint import CheckpointError
from autorl_nav.train.config import TrainConfig, make_hparams, stack_hparams

CFG = TrainConfig(env=make_config("p2p"), n_envs=4, buffer_size=2_000, batch_size=32, updates_per_iter=1,
                  learning_starts=40, total_steps=480, iters_per_chunk=20, eval_every=160, eval_episodes=4,
                  eval_max_steps=60)


def _run(tmp, room_world, **kw):
    hp = stack_hparams([make_hparams("p2p"), make_hparams("p2p", actor_lr=3e-4, eval_goal_radius=0.4)])
    keys = jax.random.split(jax.random.key(0), 2)
    return loop.train(CFG, hp, keys, out_dir=tmp, world=room_world, progress=False, **kw)


def test_run_directory_holds_curves_checkpoint_policies_and_summary(tmp_path, room_world):
    res = _run(tmp_path, room_world)
    assert res.eval_steps.tolist() == [160, 320, 480] and res.curves["objective"].shape == (3, 2)
    for name in ("config.json", "train.csv", "eval.csv", "checkpoint.npz", "checkpoint.json", "summary.json",
                 "learning_curves.png", "policies/agent_0.npz", "policies/agent_1.json"):
        assert (tmp_path / name).exists(), name
    assert len(list((tmp_path / "tb" / "agent_1").glob("events.out.tfevents.*"))) == 1
    rows = (tmp_path / "eval.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 3 * 2
    actor = load_policy(tmp_path / "policies" / "agent_0")
    obs = np.zeros(CFG.env.obs_dim, np.float32)
    assert actor.act(obs).shape == (2,)
    deployed = load_policy(tmp_path / "policies" / "agent_1").meta["env_params"]  # what deploy.Controller reads
    assert deployed == pytest.approx({"goal_radius": 0.25, "eval_goal_radius": 0.4, "wp_spacing": 1.0,
                                      "wp_radius": 0.5})
    assert json.loads((tmp_path / "summary.json").read_text())["agents"] == 2


def test_a_training_of_another_length_reuses_the_compiled_programs(tmp_path, room_world):
    """Successive halving's rungs train one shape for different budgets: the budget, the evaluation period and the
    map's name set no shape, so they compile nothing new, and the shorter run is the longer one's beginning."""
    full = _run(tmp_path / "full", room_world)
    sizes = [f._cache_size() for f in (loop._init, loop._chunk, loop._evaluate)]
    hp = stack_hparams([make_hparams("p2p"), make_hparams("p2p", actor_lr=3e-4, eval_goal_radius=0.4)])
    cfg = dataclasses.replace(CFG, total_steps=160, eval_every=80, map="another_name")
    short = loop.train(cfg, hp, jax.random.split(jax.random.key(0), 2), world=room_world, progress=False)
    assert [f._cache_size() for f in (loop._init, loop._chunk, loop._evaluate)] == sizes
    assert short.eval_steps.tolist() == [80, 160]
    assert np.array_equal(short.curves["shaped_return"][-1], full.curves["shaped_return"][0])


def test_best_policy_is_the_actor_of_the_best_evaluation(tmp_path, room_world, monkeypatch):
    scores, real_eval = iter([[0.2, 0.0], [0.5, 0.0], [0.3, 0.1]]), loop._evaluate

    def scripted(cfg, actors, *args):  # the real evaluation, with objectives 0.2, 0.5, 0.3 for agent 0
        ev = real_eval(cfg, actors, *args)
        scripted.actors.append(jax.tree.map(lambda a: np.array(a, copy=True), actors))
        return ev._replace(objective=np.asarray(next(scores), np.float32))

    scripted.actors = []
    monkeypatch.setattr(loop, "_evaluate", scripted)
    _run(tmp_path, room_world)
    best = load_policy(tmp_path / "policies" / "agent_0_best")
    assert best.meta["env_steps"] == 320 and best.meta["objective"] == 0.5
    at_320 = [lay["w"][0] for lay in scripted.actors[1]]
    at_480 = [lay["w"][0] for lay in scripted.actors[2]]
    assert all(np.allclose(w, ours) for w, ours in zip(at_320, [lay[0] for lay in best.layers]))
    assert not all(np.allclose(w, ours) for w, ours in zip(at_480, [lay[0] for lay in best.layers]))
    assert load_policy(tmp_path / "policies" / "agent_1_best").meta["env_steps"] == 480
    summary = json.loads((tmp_path / "summary.json").read_text())["best_eval"]
    assert summary["env_steps"] == [320, 480] and summary["objective"] == pytest.approx([0.5, 0.1])


def test_checkpoints_can_be_spaced_out_in_time_and_the_last_one_is_always_written(tmp_path, room_world, monkeypatch):
    saved, real_save = [], loop.RunDir.save

    def counting(self, state, history, building_weights=None):
        saved.append(int(np.asarray(state.steps)[0]))
        return real_save(self, state, history, building_weights)

    monkeypatch.setattr(loop.RunDir, "save", counting)
    _run(tmp_path / "every", room_world)
    assert saved == [160, 320, 480]  # by default at every evaluation
    saved.clear()
    spaced = _run(tmp_path / "spaced", room_world, checkpoint_every_s=1e9)
    assert saved == [480]
    assert spaced.eval_steps.tolist() == [160, 320, 480]  # the evaluations and best policies are not spaced out
    assert (tmp_path / "spaced" / "policies" / "agent_0_best.npz").exists()
    with pytest.raises(ValueError, match="checkpoint_every_s"):
        _run(tmp_path / "bad", room_world, checkpoint_every_s=-1.0)


def test_resume_refuses_a_checkpoint_of_another_config(tmp_path, room_world):
    _run(tmp_path, room_world)
    other = stack_hparams([make_hparams("p2p"), make_hparams("p2p", actor_lr=5e-4)])
    with pytest.raises(CheckpointError, match="different config"):
        loop.train(CFG, other, jax.random.split(jax.random.key(0), 2), out_dir=tmp_path, world=room_world,
                   progress=False, resume=True)


def test_resume_refuses_a_corrupt_checkpoint(tmp_path, room_world):
    _run(tmp_path, room_world)
    data = (tmp_path / "checkpoint.npz").read_bytes()
    (tmp_path / "checkpoint.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="checkpoint"):
        _run(tmp_path, room_world, resume=True)


def test_a_population_split_over_two_devices_trains_as_on_one(tmp_path, room_world):
    split = _run(tmp_path / "split", room_world)  # conftest asks for two CPU devices: the two agents get one each
    assert len(jax.tree.leaves(split.state.actor)[0].sharding.device_set) == 2
    whole = _run(tmp_path / "whole", room_world, split=False)
    assert len(jax.tree.leaves(whole.state.actor)[0].sharding.device_set) == 1
    for a, b in zip(jax.tree.leaves(split.state.actor), jax.tree.leaves(whole.state.actor)):
        assert np.allclose(np.asarray(a), np.asarray(b), atol=1e-5)  # each device compiles for K = 1: rounding
    for a, b in zip(jax.tree.leaves(split.state.replay), jax.tree.leaves(whole.state.replay)):
        assert np.allclose(np.asarray(a), np.asarray(b), atol=1e-3)  # poses drift by rounding: ranges within 1e-4 m
    assert np.allclose(split.curves["objective"], whole.curves["objective"])


def test_a_wall_clock_budget_shortens_the_progress_bar_to_the_steps_it_can_reach():
    assert loop.budget_total(6_000_000, 0, None, 3000.0) == 6_000_000  # no rate yet: the whole run
    assert loop.budget_total(6_000_000, 100_000, 1000.0, 3000.0) == 3_100_000  # the budget binds
    assert loop.budget_total(6_000_000, 100_000, 1000.0, 10**6) == 6_000_000  # the steps bind
    assert loop.budget_total(6_000_000, 100_000, 1000.0, -5.0) == 100_000  # out of time: done


def test_a_split_population_starts_split_and_compiles_its_chunk_once(room_world, caplog, monkeypatch):
    """_init places the fresh state as _chunk returns it, each device holding its own agents (not every agent's
    replay on both: 14.7 GB resident instead of 5.7 for 16 paper-P2P agents with 10^6 transitions,
    bench/experiments/population_memory.py), so the second chunk reuses the first one's program instead of compiling again."""
    cfg = dataclasses.replace(CFG, batch_size=16, total_steps=240)  # a shape no other test compiles
    hp = stack_hparams([make_hparams("p2p"), make_hparams("p2p", actor_lr=3e-4)])
    real_init, fresh = loop._init, []

    def init(*args):  # the fresh state's placement, read before the first chunk consumes (donates) it
        state = real_init(*args)
        fresh.append(_agents_per_device(state))
        return state

    monkeypatch.setattr(loop, "_init", init)
    with jax.log_compiles(True), caplog.at_level(logging.WARNING):
        res = loop.train(cfg, hp, jax.random.split(jax.random.key(0), 2), world=room_world, progress=False)
    compiles = [r for r in caplog.records if re.search(r"Finished XLA compilation of jit\(_?chunk\)", r.getMessage())]
    assert len(compiles) == 1
    assert fresh == [{(1, 1)}] and _agents_per_device(res.state) == {(1, 1)}  # one agent on each device


def _agents_per_device(tree) -> set:
    """The distinct (agents on device 0, on device 1, ...) over tree's leaves that hold data (XLA copies zero-size
    arrays, such as an empty crowd's, to every device whatever it is asked)."""
    return {tuple(s.data.shape[0] for s in a.addressable_shards) for a in jax.tree.leaves(tree) if a.size}


def _addresses(tree):
    """Every buffer address of tree's array leaves (all shards)."""
    return sorted(s.data.unsafe_buffer_pointer() for x in jax.tree.leaves(tree) for s in x.addressable_shards
                  if not jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key))


def test_the_replay_buffers_advised_to_use_huge_pages_are_those_training_ends_with(tmp_path, room_world, monkeypatch):
    """train() advises the replay memories once, after creating or loading them; each chunk donates the state, so
    the buffers it advised stay in place for the whole run (fresh and resumed)."""
    advised = []
    monkeypatch.setattr(loop, "advise_huge_pages", lambda tree: advised.append(_addresses(tree)) or 0)
    res = _run(tmp_path, room_world)
    assert len(advised) == 1 and advised[0] == _addresses(res.state.replay)
    resumed = _run(tmp_path, room_world, resume=True)
    assert len(advised) == 2 and advised[1] == _addresses(resumed.state.replay)
