"""load_policy refuses what a robot must not run: non-finite weights, action bounds inverted or past the robot's
limits, a config the weights contradict, a meta that is not a mapping; and it takes the bundled names."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from autorl_nav.policies.saved import BUNDLED, BUNDLED_FILES, PolicyFileError, load_policy, save_policy


def _copy(tmp_path, arrays=None, low=None, high=None):
    """(npz path, json path) of a copy of ddpg-hand, with some arrays, or its action bounds, replaced."""
    src = load_policy(BUNDLED / BUNDLED_FILES["ddpg-hand"])
    layers = [{"w": w.copy(), "b": b.copy()} for w, b in src.layers]
    scale = src.obs_scale.copy()
    for name, edit in (arrays or {}).items():
        target = scale if name == "obs_scale" else layers[int(name.split("_")[1])][name[-1]]
        edit(target)
    low = src.action_low if low is None else low
    high = src.action_high if high is None else high
    npz = save_policy(tmp_path / "p", layers, scale, low, high, src.config, src.meta)
    return npz, npz.with_suffix(".json")


def _edit_json(js, **fields) -> None:
    """Change top-level fields of a policy's json sidecar (the npz, and so its sha256, stay as they are)."""
    doc = json.loads(js.read_text())
    for key, value in fields.items():
        doc[key] = value(doc[key]) if callable(value) else value
    js.write_text(json.dumps(doc))


def _raises(path, *words):
    """pytest.raises(PolicyFileError) whose message names the file, then the words in order."""
    return pytest.raises(PolicyFileError, match=re.escape(str(path)) + ".*" + ".*".join(map(re.escape, words)))


@pytest.mark.parametrize("name", sorted(BUNDLED_FILES))
def test_bundled_names_load(name):
    by_name, by_path = load_policy(name), load_policy(BUNDLED / BUNDLED_FILES[name])
    assert by_name.config == by_path.config
    assert all(np.array_equal(a, b) for (a, _), (b, _) in zip(by_name.layers, by_path.layers))


def _set(index, value):
    """An edit writing value at index of an array, in place."""
    def edit(a):
        a[index] = value
    return edit


@pytest.mark.parametrize("array,edit", [("layer_0_w", _set((5, 3), np.nan)), ("layer_3_b", _set(1, np.inf)),
                                        ("obs_scale", _set(0, -np.inf))])
def test_non_finite_weights_are_refused(tmp_path, array, edit):
    npz, _ = _copy(tmp_path, {array: edit})
    with _raises(npz, array, "NaN or inf"):
        load_policy(npz)


@pytest.mark.parametrize("low,high,words", [
    ([1.0, 1.0], [-0.2, -1.0], ("action_low", "above action_high")),  # inverted: drove at -2.33 m/s
    ([-0.2, -1.0], [2.0, 1.0], ("action_high", "v_max")),
    ([-0.5, -1.0], [1.0, 1.0], ("action_low", "v_min")),
    ([-0.2, -1.5], [1.0, 1.0], ("action_low", "w_max")),
    ([-0.2, np.nan], [1.0, 1.0], ("action_low", "NaN or inf")),
])
def test_action_bounds_inverted_or_past_the_robot_limits_are_refused(tmp_path, low, high, words):
    npz, _ = _copy(tmp_path, low=np.array(low, np.float32), high=np.array(high, np.float32))
    with _raises(npz, *words):
        load_policy(npz)


def _with(**fields):
    """An edit of the config dict: fields set, a field given as None removed."""
    return lambda cfg: {**{k: v for k, v in cfg.items() if k not in fields}, **{k: v for k, v in fields.items()
                                                                               if v is not None}}


@pytest.mark.parametrize("edit,field", [
    (_with(n_beams=32), "n_beams"),  # the weights take 64 beams
    (_with(task="pf"), "task"),  # the other task: 2 waypoints, 204 inputs
    (_with(history=2), "history"),
    (_with(max_range=-1), "max_range"),
    (_with(max_range=float("nan")), "max_range"),
    (_with(n_beams="64"), "n_beams"),
    (_with(n_beams=True), "n_beams"),
    (_with(task="nav"), "task"),
    (_with(fov=0.0), "fov"),
    (_with(v_max=-0.5), "v_max"),
    (_with(w_max=None), "w_max"),
    (_with(history=None), "history"),
])
def test_a_config_the_weights_contradict_is_refused(tmp_path, edit, field):
    npz, js = _copy(tmp_path)
    _edit_json(js, config=edit)
    with _raises(js, f"config.{field}"):
        load_policy(npz)


def test_a_narrower_robot_refuses_the_bounds(tmp_path):
    """The robot's limits come from the file's own config: bounds past a slower robot's v_max are refused."""
    npz, js = _copy(tmp_path)
    _edit_json(js, config=_with(v_max=0.5))
    with _raises(npz, "action_high", "v_max"):
        load_policy(npz)


@pytest.mark.parametrize("meta,words", [([1, 2], ("meta", "list")), ("text", ("meta", "str")),
                                        ({"env_params": [0.5]}, ("meta.env_params", "list")),
                                        ({"env_params": {"wp_radius": -1}}, ("meta.env_params.wp_radius",)),
                                        ({"env_params": {"eval_goal_radius": "0.25"}},
                                         ("meta.env_params.eval_goal_radius",))])
def test_a_meta_that_is_not_a_mapping_is_refused_naming_the_file(tmp_path, meta, words):
    npz, js = _copy(tmp_path)
    _edit_json(js, meta=meta)
    with _raises(js, *words):
        load_policy(npz)


def test_sound_files_still_load(tmp_path):
    npz, js = _copy(tmp_path)
    _edit_json(js, meta=None)  # an absent or null meta is an empty one
    assert load_policy(npz).meta == {}
    doc = json.loads(js.read_text())
    del doc["meta"]
    js.write_text(json.dumps(doc))
    actor = load_policy(npz)
    assert actor.meta == {} and actor.obs_dim == 198
