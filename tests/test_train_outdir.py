"""The run directory train() writes: a directory holding a run is never overwritten without resume, a resume is
validated before anything is written, a killed run resumes to the uninterrupted one, learning curves are cut back to
the checkpoint, stale temp files go, and a budget that never reaches learning_starts is warned about."""

import dataclasses
import json
import re
import shutil
import warnings

import jax
import numpy as np
import pytest

from autorl_nav.cli import main
from autorl_nav.env.config import make_config
from autorl_nav.train import loop
from autorl_nav.train.checkpoint import CheckpointError
from autorl_nav.train.config import TrainConfig, make_hparams, make_train_config, no_learning_warning, stack_hparams
from autorl_nav.train import learners
from autorl_nav.train.run_dir import RunDirError, RunDirWarning
from tests.test_train_ppo import CFG as PPO_CFG, _hp as _ppo_hp  # PPO's run of the same shape: 80 steps a chunk

CFG = TrainConfig(env=make_config("p2p"), n_envs=4, buffer_size=2_000, batch_size=32, updates_per_iter=1,
                  learning_starts=40, total_steps=320, iters_per_chunk=20, eval_every=160, eval_episodes=4,
                  eval_max_steps=60)  # 80 steps a chunk, evaluations (and checkpoints) at 160 and 320 steps


def _hp(actor_lr=3e-4):
    return stack_hparams([make_hparams("p2p"), make_hparams("p2p", actor_lr=actor_lr)])


def _parallel_hp():
    return stack_hparams([make_hparams("p2p", target_noise=0.2), make_hparams("p2p", actor_lr=1e-3)])


# the learners and DDPG with its options beyond the paper (twin critics: a critic pytree with a leading axis)
LEARNERS = {"ddpg": (CFG, _hp), "ppo": (PPO_CFG, _ppo_hp),
            "ddpg-parallel": (dataclasses.replace(CFG, twin_critics=True, policy_delay=2, critic_layernorm=True),
                              _parallel_hp)}
FINISHED = {"ddpg": "finished", "ppo": "finished_ppo", "ddpg-parallel": "finished_parallel"}


def _run(out, world, hp=None, learner="ddpg", **kw):
    cfg, make_hp = LEARNERS[learner]
    return loop.train(cfg, make_hp() if hp is None else hp, jax.random.split(jax.random.key(0), 2), out_dir=out,
                      world=world, progress=False, **kw)


@pytest.fixture(scope="module")
def finished(tmp_path_factory, room_world):
    """A finished run directory (trained into a directory that existed and was empty) and its result."""
    out = tmp_path_factory.mktemp("finished")
    return out, _run(out, room_world)


@pytest.fixture(scope="module")
def finished_ppo(tmp_path_factory, room_world):
    """The same for PPO."""
    out = tmp_path_factory.mktemp("finished_ppo")
    return out, _run(out, room_world, learner="ppo")


@pytest.fixture(scope="module")
def finished_parallel(tmp_path_factory, room_world):
    """The same for DDPG with the parallel-environment options."""
    out = tmp_path_factory.mktemp("finished_parallel")
    return out, _run(out, room_world, learner="ddpg-parallel")


def _copy(finished, tmp_path):
    return shutil.copytree(finished[0], tmp_path / "run")


def _snapshot(root):
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _csv_steps(path):
    """(env_steps, agent) of every row of a learning-curve CSV."""
    rows = path.read_text().strip().splitlines()[1:]
    return [(int(r.split(",")[0]), int(r.split(",")[1])) for r in rows]


@pytest.mark.parametrize("present", ["config.json", "checkpoint.json", "train.csv"])
def test_a_directory_holding_a_run_is_refused_without_resume(finished, tmp_path, room_world, present):
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(finished[0] / present, run / present)
    before = _snapshot(run)
    with pytest.raises(RunDirError, match=f"{re.escape(str(run))}.*{present}.*resume"):
        _run(run, room_world)
    assert _snapshot(run) == before


def test_the_train_command_refuses_a_finished_run_without_resume(finished, tmp_path, capsys):
    run = _copy(finished, tmp_path)
    before = _snapshot(run)
    assert main(["train", "--steps", "320", "--seeds", "2", "--out", str(run)]) == 2
    err = capsys.readouterr().err
    assert "already holds a run" in err and "--resume" in err and str(run) in err
    assert _snapshot(run) == before  # eval.csv still reads 160, 320 once per agent; the checkpoint is untouched


def test_a_resume_refused_for_another_config_writes_nothing(finished, tmp_path, room_world):
    run = _copy(finished, tmp_path)
    before = _snapshot(run)
    with pytest.raises(CheckpointError, match="different config"):
        _run(run, room_world, hp=_hp(actor_lr=5e-4), resume=True)
    assert _snapshot(run) == before  # config.json still holds the run's own config


def test_a_resume_without_checkpoint_of_another_config_is_refused(finished, tmp_path, room_world):
    run = _copy(finished, tmp_path)
    for name in ("checkpoint.json", "checkpoint.npz"):
        (run / name).unlink()
    before = _snapshot(run)
    with pytest.raises(RunDirError, match="config.json"):
        _run(run, room_world, hp=_hp(actor_lr=5e-4), resume=True)
    assert _snapshot(run) == before


@pytest.mark.parametrize("learner", list(LEARNERS))
@pytest.mark.parametrize("killed_at, checkpoint", [(2, 0), (3, 160)], ids=["before-a-checkpoint", "after-one"])
def test_a_killed_run_resumes_to_the_uninterrupted_run_without_duplicated_rows(
        request, tmp_path, room_world, monkeypatch, killed_at, checkpoint, learner):
    finished = request.getfixturevalue(FINISHED[learner])
    cfg = LEARNERS[learner][0]
    real_chunk, calls = loop._chunk, []

    def killed(*args):  # 80 steps a chunk, checkpoints at 160 and 320: killed with killed_at - 1 chunks logged
        calls.append(1)
        if len(calls) == killed_at:
            raise KeyboardInterrupt
        return real_chunk(*args)

    monkeypatch.setattr(loop, "_chunk", killed)
    with pytest.raises(KeyboardInterrupt):
        _run(tmp_path / "cut", room_world, learner=learner)
    monkeypatch.setattr(loop, "_chunk", real_chunk)
    logged = [(steps, agent) for steps in range(80, 80 * killed_at, 80) for agent in (0, 1)]
    assert _csv_steps(tmp_path / "cut" / "train.csv") == logged
    assert (tmp_path / "cut" / "checkpoint.json").exists() == (checkpoint > 0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RunDirWarning)  # only a run without a checkpoint starts over
        if checkpoint:
            resumed = _run(tmp_path / "cut", room_world, resume=True, learner=learner)
        else:
            with pytest.warns(RunDirWarning, match="no checkpoint.*starting over"):
                resumed = _run(tmp_path / "cut", room_world, resume=True, learner=learner)
    assert resumed.eval_steps.tolist() == finished[1].eval_steps.tolist() == [160, 320]
    actors = [jax.vmap(lambda s: learners.actor(cfg, s))(r.state) for r in (finished[1], resumed)]
    for a, b in zip(*map(jax.tree.leaves, actors)):
        assert np.array_equal(np.asarray(a), np.asarray(b))
    assert _csv_steps(tmp_path / "cut" / "train.csv") == _csv_steps(finished[0] / "train.csv")  # each step once
    assert _csv_steps(tmp_path / "cut" / "eval.csv") == [(160, 0), (160, 1), (320, 0), (320, 1)]
    assert _tb_purge_steps(tmp_path / "cut") == [checkpoint + 1]  # TensorBoard hides the killed run's later events


def _tb_purge_steps(root):
    """The steps of the session-start (purge) events in root/tb/agent_0's TensorBoard event files."""
    from tensorboardX.proto.event_pb2 import Event, SessionLog

    steps = []
    for path in sorted((root / "tb" / "agent_0").glob("events.out.tfevents.*")):
        data, i = path.read_bytes(), 0
        while i < len(data):  # TFRecords: length (8 bytes), its crc (4), the record, its crc (4)
            n = int.from_bytes(data[i:i + 8], "little")
            event = Event.FromString(data[i + 12:i + 12 + n])
            i += 16 + n
            if event.HasField("session_log") and event.session_log.status == SessionLog.START:
                steps.append(event.step)
    return steps


def test_a_resume_cuts_the_curves_back_to_the_checkpoint_and_removes_stale_temp_files(finished, tmp_path, room_world):
    run = _copy(finished, tmp_path)
    rows = {name: (run / name).read_text() for name in ("train.csv", "eval.csv")}
    with (run / "train.csv").open("a") as f:  # a chunk logged after the last checkpoint, the last row half written
        f.write(rows["train.csv"].splitlines()[-1].replace("320,", "400,", 1) + "\n400,1,12")
    stale = [run / ".checkpoint.npz.k1ll3d.tmp", run / ".checkpoint.json.k1ll3d.tmp",
             run / "policies" / ".agent_0_best.npz.k1ll3d.tmp"]
    for path in stale:
        path.write_bytes(b"half a file")
    resumed = _run(run, room_world, resume=True)  # the checkpoint is at the end: nothing left to train
    assert resumed.eval_steps.tolist() == [160, 320]
    assert {name: (run / name).read_text() for name in rows} == rows
    assert not any(path.exists() for path in stale)


def test_a_file_is_refused_as_a_run_directory(tmp_path, room_world):
    (tmp_path / "run").write_text("not a directory")
    with pytest.raises(RunDirError, match="is a file"):
        _run(tmp_path / "run", room_world, resume=True)


def test_a_resume_of_a_new_or_empty_directory_starts_a_run(tmp_path, room_world):
    (tmp_path / "empty").mkdir()
    cfg = dataclasses.replace(CFG, total_steps=80, eval_every=80)
    for out in (tmp_path / "empty", tmp_path / "new"):
        res = loop.train(cfg, _hp(), jax.random.split(jax.random.key(0), 2), out_dir=out, world=room_world,
                         progress=False, resume=True)
        assert res.eval_steps.tolist() == [80] and (out / "checkpoint.json").exists()
        assert json.loads((out / "config.json").read_text())["train"]["total_steps"] == 80


def test_a_budget_that_never_reaches_learning_starts_is_warned_about():
    message = no_learning_warning(make_train_config("p2p", total_steps=3_000))
    assert "3000" in message and "5000" in message and "--learning-starts" in message
    assert no_learning_warning(make_train_config("p2p", total_steps=5_000)) is not None
    assert no_learning_warning(make_train_config("p2p", total_steps=6_000)) is None
    assert no_learning_warning(make_train_config("p2p", total_steps=3_000, learning_starts=1_000)) is None


def test_the_train_command_exposes_learning_starts_and_warns(tmp_path, capsys, monkeypatch):
    seen = []

    def no_training(cfg, *args, **kw):  # stands in for train(): the config the command built is what matters
        seen.append(cfg)
        raise ValueError("not training in this test")

    monkeypatch.setattr(loop, "train", no_training)
    assert main(["train", "--steps", "3000", "--out", str(tmp_path / "a")]) == 2
    assert "warning" in capsys.readouterr().err and seen[-1].learning_starts == 5_000
    assert main(["train", "--steps", "3000", "--learning-starts", "1000", "--out", str(tmp_path / "b")]) == 2
    assert "warning" not in capsys.readouterr().err and seen[-1].learning_starts == 1_000
    assert main(["train", "--steps", "3000", "--learning-starts", "-1", "--out", str(tmp_path / "c")]) == 2
    assert "learning_starts" in capsys.readouterr().err and len(seen) == 2
