"""A run's buildings (train/buildings.py): the training pool and validation buildings kept apart, a pool that does
not fit refused, and training over a pool validated on other buildings."""

import csv
import json
from importlib import resources

import jax
import numpy as np
import pytest

from autorl_nav.env.config import make_params
from autorl_nav.sim import floorplans
from autorl_nav.sim.grid import building_at
from autorl_nav.sim.pool import PoolError
from autorl_nav.train import buildings
from autorl_nav.train.config import make_train_config, stack_hparams
from autorl_nav.train.curriculum import learnability_weights
from autorl_nav.train.ppo import make_ppo_hparams


@pytest.fixture(autouse=True)
def small_plans(monkeypatch):
    """Floor plans of 12-16 m: quick to build."""
    monkeypatch.setattr(buildings, "random_floorplan", lambda seed: floorplans.random_floorplan(seed, size_m=(12, 16)))
    buildings.building.cache_clear()
    yield
    buildings.building.cache_clear()


def test_validation_never_uses_a_training_building(tmp_path):
    cfg = make_train_config("p2p", maps=("radish_intel",), procedural=200, val_procedural=200)
    train, val = buildings.training_names(cfg), buildings.validation_names(cfg)
    assert len(train) == 202 and len(val) == 200 and not set(train) & set(val)
    with pytest.raises(PoolError, match="radish_intel: is a training building and a validation building"):
        buildings.check_apart(train, ["radish_intel"])
    copy = tmp_path / "copy.yaml"
    copy.symlink_to(resources.files("autorl_nav.maps") / "radish_intel.yaml")
    with pytest.raises(PoolError, match="copy.yaml"):
        buildings.check_apart(train, [str(copy)])
    with pytest.raises(PoolError, match="is a training building"):
        buildings.run_worlds(make_train_config("p2p", val_maps=("train_gdc3_wing",)))


def test_a_pool_that_does_not_fit_is_refused(monkeypatch):
    monkeypatch.setattr(buildings, "available_bytes", lambda: 2**20)
    with pytest.raises(PoolError, match=r"a pool of 3 buildings needs .* GiB .* floorplan:0 \d+ MiB"):
        buildings.run_worlds(make_train_config("p2p", procedural=2))


@pytest.mark.parametrize("task", ["p2p", "pf"])
def test_pool_and_validation_worlds(task):
    cfg = make_train_config(task, procedural=2, val_procedural=2)
    train, val = buildings.run_worlds(cfg)
    assert train.n_free.shape == (3,) and val.n_free.shape == (2,)
    one, again = buildings.run_worlds(make_train_config(task))
    assert one.n_free.shape == (1,) and (again is one) == (task == "p2p")  # PF: evaluation paths of their own
    scattered, _ = buildings.run_worlds(make_train_config(task, scatter=1, val_procedural=1))
    assert scattered.n_free.shape == (2,) and 0 < int(scattered.n_free[1]) < int(scattered.n_free[0])  # fewer starts


def test_a_pool_run_records_its_buildings_and_its_twirling(tmp_path):
    from autorl_nav.train.loop import train

    cfg = make_train_config("p2p", algo="ppo", procedural=2, val_procedural=1, n_envs=16, rollout_steps=8,
                            minibatches=2, iters_per_chunk=2, total_steps=512, eval_every=256, eval_episodes=8,
                            eval_max_steps=40, curriculum=True, curriculum_episodes=4)
    hp = stack_hparams([make_ppo_hparams(make_params("p2p"))])
    result = train(cfg, hp, jax.vmap(jax.random.key)(np.arange(1)), out_dir=tmp_path, progress=False)
    doc = json.loads((tmp_path / "config.json").read_text())["train"]
    assert doc["procedural"] == 2 and doc["val_procedural"] == 1 and "maps" not in doc and doc["curriculum"]
    rows = list(csv.DictReader((tmp_path / "curriculum.csv").open()))
    assert [int(r["env_steps"]) for r in rows] == [256] * 3 + [512] * 3
    assert [r["name"] for r in rows[:3]] == ["train_gdc3_wing", "floorplan:0", "floorplan:1"]
    assert abs(sum(float(r["weight"]) for r in rows[3:]) - 1) < 1e-6
    saved = json.loads((tmp_path / "checkpoint.json").read_text())["meta"]["building_weights"]
    np.testing.assert_allclose(saved, [float(r["weight"]) for r in rows[3:]], rtol=1e-6)
    header = (tmp_path / "eval.csv").read_text().splitlines()[0].split(",")
    assert "reversals" in header
    assert np.all(result.curves["reversals"] >= 0)
    pool_world, _ = buildings.run_worlds(cfg)
    starts = building_at(pool_world, result.state.env.pose[0, :, :2])
    assert set(np.asarray(starts).tolist()) == {0, 1, 2}


def test_learnability_weights_favour_the_half_solved():
    w = learnability_weights(np.array([0.0, 0.5, 1.0, 0.9]))
    assert abs(w.sum() - 1) < 1e-12 and w.argmax() == 1
    assert w[0] == w[2] == pytest.approx(0.1 * w[1]) and w[1] > w[3] > w[0]
    np.testing.assert_allclose(learnability_weights(np.zeros(3)), [1 / 3] * 3)


def test_episodes_draw_buildings_by_their_weights():
    from autorl_nav.env.config import make_config
    from autorl_nav.env.env import NavEnv

    cfg = make_train_config("p2p", procedural=2)
    world, _ = buildings.run_worlds(cfg)
    env, params = NavEnv(make_config("p2p")), make_params("p2p")
    keys = jax.random.split(jax.random.key(0), 800)
    for weights, share in (([0.0, 1.0, 0.0], [0, 1, 0]), ([1.0, 3.0, 0.0], [0.25, 0.75, 0])):
        w = world._replace(building_weights=jax.numpy.asarray(weights))
        scn = jax.vmap(lambda k: env.sample_scenario(k, params, w))(keys)
        counts = np.bincount(np.asarray(building_at(w, scn.pose[:, :2])), minlength=3) / 800
        np.testing.assert_allclose(counts, share, atol=0.05)


def test_the_cli_names_the_pool_the_crowd_and_the_action_space():
    from autorl_nav.cli import _pool, build_parser
    from autorl_nav.search.presets import scene_arguments

    args = build_parser().parse_args(["train", "--map", "train_gdc3_wing", "radish_intel", "--procedural", "3",
                                      "--scatter", "2", "--pedestrians", "0:20", "--no-reverse", "--curriculum"])
    cfg = make_train_config("p2p", **scene_arguments(_pool(args)))
    assert (cfg.map, cfg.maps, cfg.scatter, cfg.procedural, cfg.val_procedural, cfg.curriculum) == \
        ("train_gdc3_wing", ("radish_intel",), 2, 3, 4, True)  # a pool validates on 4 floor plans by default
    assert buildings.training_names(cfg) == ["train_gdc3_wing", "radish_intel", "scatter:0:train_gdc3_wing",
                                             "scatter:1:train_gdc3_wing", "scatter:0:radish_intel",
                                             "scatter:1:radish_intel", "floorplan:0", "floorplan:1", "floorplan:2"]
    assert (cfg.env.n_pedestrians, cfg.env.ped_count_min, cfg.env.v_min) == (20, 0, 0.0)
    copies = make_train_config("p2p", **scene_arguments(_pool(build_parser().parse_args(["train", "--scatter", "2"]))))
    assert (copies.scatter, copies.val_procedural) == (2, 0)  # copies of one building: validated on its own episodes
    one = make_train_config("p2p", **scene_arguments(_pool(build_parser().parse_args(["train"]))))
    assert (one.maps, one.procedural, one.val_procedural, one.env.n_pedestrians, one.env.v_min) == ((), 0, 0, 0, -0.2)
    for bad in (["--pedestrians", "5:2"], ["--procedural", "-1"], ["--scatter", "-1"], ["--curriculum"]):
        with pytest.raises((SystemExit, ValueError)):
            make_train_config("p2p", **scene_arguments(_pool(build_parser().parse_args(["train", *bad]))))


def test_a_search_trains_its_trials_over_its_pool_and_stores_it(tmp_path):
    from autorl_nav.search.autorl import Search, SearchSettings
    from autorl_nav.search.presets import get_preset
    from autorl_nav.search.spaces import seeded_point

    pool = {"procedural": 1, "val_procedural": 1, "pedestrians": (0, 5), "no_reverse": True}
    search = Search(SearchSettings(task="p2p", map="train_gdc3_wing", preset=get_preset("quick", "ppo"),
                                   out_dir=str(tmp_path), pool=pool), progress=False)
    cfg, _ = search.setup(1, seeded_point(search.spaces[1]), None)
    assert (cfg.procedural, cfg.val_procedural, cfg.env.n_pedestrians, cfg.env.ped_count_min, cfg.env.v_min) == \
        (1, 1, 5, 0, 0.0)
    assert search.identity(1, None)["pool"] == {"procedural": 1, "val_procedural": 1, "pedestrians": [0, 5],
                                                 "no_reverse": True}
    alone = Search(SearchSettings(task="p2p", map="train_gdc3_wing", preset=get_preset("quick", "ppo"),
                                  out_dir=str(tmp_path / "alone")), progress=False)
    assert "pool" not in alone.identity(1, None)  # a study of one building reads as before pools came
