"""PPO through train(), as DDPG runs there: run directory, learning curves, TensorBoard, best and final policies
that load and drive in NumPy alone, the wall-clock budget, divergence, and the train command (kill and resume:
tests/test_train_outdir.py, for both learners)."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from autorl_nav.cli import main
from autorl_nav.env.config import make_config, make_params
from autorl_nav.policies.networks import actor_apply
from autorl_nav.policies.saved import load_policy
from autorl_nav.train import learners, loop
from autorl_nav.train.config import PPO_FIELDS, TrainConfig, stack_hparams
from autorl_nav.train.ppo import make_ppo_hparams
from autorl_nav.train.run_dir import config_dict

CFG = TrainConfig(env=make_config("p2p"), algo="ppo", actor_widths=(8, 8, 8), critic_embed=(8, 8), critic_joint=(8,),
                  n_envs=8, rollout_steps=10, epochs=1, minibatches=2, iters_per_chunk=1, total_steps=320,
                  eval_every=160, eval_episodes=4, eval_max_steps=60)  # 80 env steps a chunk, evaluations at 160, 320


def _hp(lr=3e-4):
    return stack_hparams([make_ppo_hparams(make_params("p2p")), make_ppo_hparams(make_params("p2p"), lr=lr)])


def _run(out, world, **kw):
    """The run directory tests' runner (tests/test_train_outdir.py), for PPO."""
    from tests.test_train_outdir import _run as run_either

    return run_either(out, world, learner="ppo", **kw)


@pytest.fixture(scope="module")
def finished(tmp_path_factory, room_world):
    out = tmp_path_factory.mktemp("ppo")
    return out, _run(out, room_world)


def test_a_ppo_run_writes_its_curves_and_policies(finished):
    out, result = finished
    assert result.eval_steps.tolist() == [160, 320] and not result.failed.any()
    header = (out / "train.csv").read_text().splitlines()[0].split(",")
    assert header[-3:] == ["policy_loss", "value_loss", "entropy"]
    assert [r.split(",")[0] for r in (out / "eval.csv").read_text().splitlines()[1:]] == ["160", "160", "320", "320"]
    assert list((out / "tb" / "agent_1").glob("events.out.tfevents.*"))
    doc = json.loads((out / "config.json").read_text())
    assert doc["train"]["algo"] == "ppo" and doc["train"]["rollout_steps"] == 10
    summary = json.loads((out / "summary.json").read_text())
    assert summary["env_steps_per_agent"] == 320 and len(summary["best_eval"]["policies"]) == 2


def test_a_saved_ppo_policy_is_its_deterministic_actor_in_numpy(finished, room_world):
    out, result = finished
    saved = load_policy(out / "policies" / "agent_1")
    assert saved.meta["algo"] == "ppo"
    layers, scale = learners.actor(CFG, jax.tree.map(lambda a: a[1], result.state))
    obs = jax.random.uniform(jax.random.key(3), (5, CFG.env.obs_dim), maxval=3.0)
    want = actor_apply(layers, obs, scale)
    np.testing.assert_allclose(saved.normalized(np.asarray(obs)), want, atol=1e-5)
    # the folded normalization equals the trained network on standardized observations
    st = jax.tree.map(lambda a: a[1], result.state)
    from autorl_nav.policies.networks import mlp
    from autorl_nav.train.ppo import normalize

    np.testing.assert_allclose(want, jnp.tanh(mlp(st.net.actor, normalize(st.obs_stats, obs))), atol=1e-5)


def test_the_search_rejudges_a_ppo_policy_with_its_own_input_scale(finished):
    """run_reeval (a search winner's judging) rolls a saved PPO actor out with its saved input scale, which holds
    the observation normalization; with the DDPG actors' fixed scale the same layers drive otherwise."""
    from dataclasses import replace

    from autorl_nav.policies.networks import obs_scale, params_of
    from autorl_nav.search.trials import REEVAL_SEED, ReevalJob, run_reeval
    from autorl_nav.train.evaluate import eval_scenarios, evaluate

    out, _ = finished
    cfg, params = replace(CFG, eval_episodes=8), make_params("p2p")
    path = out / "policies" / "agent_1.npz"
    got = run_reeval(ReevalJob(cfg, {k: np.asarray(v) for k, v in params._asdict().items()}, str(path), 0))
    saved = load_policy(path)
    world = loop.worlds(cfg)[1]
    scenarios = eval_scenarios(cfg, params, world, REEVAL_SEED)
    judge = jax.jit(evaluate, static_argnums=(0, 5))
    own, fixed = (judge(cfg.for_eval(), params_of(saved.layers), params, world, scenarios, REEVAL_SEED,
                        jnp.asarray(scale)) for scale in (saved.obs_scale, obs_scale(cfg.env)))
    assert got["shaped_return"] == pytest.approx(float(own.shaped_return), rel=1e-5)
    assert float(fixed.shaped_return) != pytest.approx(float(own.shaped_return), rel=1e-5)


def test_a_wall_clock_budget_stops_a_ppo_run_after_an_evaluation(tmp_path, room_world):
    result = _run(tmp_path / "short", room_world, max_wall_s=0.0)
    assert result.eval_steps.tolist() == [80]  # the first chunk, then its evaluation, then stop


def test_a_diverging_ppo_agent_stops_and_the_other_goes_on(room_world):
    good = make_ppo_hparams(make_params("p2p"))
    bad = good._replace(lr=jnp.float32(1e38))
    result = loop.train(CFG, stack_hparams([good, bad]), jax.random.split(jax.random.key(1), 2), world=room_world,
                        progress=False)
    assert result.failed.tolist() == [False, True]
    assert all(np.isfinite(np.asarray(x)[1]).all() for x in jax.tree.leaves(result.state.net))  # kept, not NaN


def test_a_ddpg_config_is_stored_without_ppos_fields():
    doc = config_dict(TrainConfig())
    assert not set(PPO_FIELDS) & set(doc) and "n_envs" in doc
    assert set(PPO_FIELDS) <= set(config_dict(CFG))


def test_the_train_command_trains_ppo(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--algo", "ppo", "--steps", "640", "--seeds", "1", "--n-envs", "8", "--rollout-steps", "10",
                 "--minibatches", "2", "--epochs", "1", "--eval-every", "640", "--eval-episodes", "2",
                 "--widths", "8,8,8/8,8/8", "--out", str(out)]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["failed"] == [False] and (out / "policies" / "agent_0_best.npz").exists()
    assert json.loads((out / "config.json").read_text())["train"]["algo"] == "ppo"
    assert main(["train", "--algo", "ppo", "--n-envs", "10", "--minibatches", "3", "--out", str(tmp_path / "b")]) == 2
    assert "TrainConfig.minibatches" in capsys.readouterr().err and not (tmp_path / "b").exists()


def test_a_saved_ppo_policy_exports_to_onnx_as_its_numpy_actor(finished, tmp_path):
    import onnxruntime as ort

    from autorl_nav.deploy.onnx_export import export_onnx

    saved = load_policy(finished[0] / "policies" / "agent_0_best")
    path = export_onnx(finished[0] / "policies" / "agent_0_best", tmp_path / "ppo.onnx")
    obs = np.random.default_rng(0).uniform(0.0, 10.0, (64, saved.obs_dim)).astype(np.float32)
    (action,) = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).run(["action"], {"obs": obs})
    assert np.abs(action - saved.act(obs)).max() < 1e-5
