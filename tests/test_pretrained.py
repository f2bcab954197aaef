"""The shipped pretrained policies `p2p` and `pf` (docs/pretrained.md): trained over a pool of buildings without
reverse, they carry their training command, and load, run and deploy by name like every saved policy."""

import json
import shlex

import numpy as np
import pytest

from autorl_nav.cli import _pool, build_parser
from autorl_nav.deploy.controller import Controller
from autorl_nav.policies.registry import REGISTRY, saved_file
from autorl_nav.policies.saved import load_policy
from autorl_nav.search.presets import scene_arguments
from autorl_nav.train.config import POOL_DEFAULTS, make_train_config


@pytest.mark.parametrize("name", ["p2p", "pf"])
def test_a_pretrained_policy_names_how_it_was_trained(name):
    actor = load_policy(saved_file(name))
    assert REGISTRY[name].task == actor.config["task"] == name
    assert actor.action_low[0] >= 0.0 and actor.config["v_min"] == 0.0  # no reverse: no twirling
    command = shlex.split(actor.meta["training_command"])
    assert command[:2] == ["autorl-nav", "train"]
    args = build_parser().parse_args(command[1:])  # the command is one the CLI takes
    assert args.no_reverse and (len(args.map) > 1 or args.scatter > 0 or args.procedural > 0)  # a pool
    trained = actor.meta["training_config"]["train"]
    again = make_train_config(args.task, **scene_arguments(_pool(args)))  # what the command trains over
    for key in ("map", "scatter", "procedural", "val_procedural"):
        assert trained.get(key, POOL_DEFAULTS.get(key)) == getattr(again, key), key
    assert trained["env"]["task"] == name and trained["env"]["v_min"] == again.env.v_min == 0.0
    assert json.dumps(actor.meta)  # plain JSON


@pytest.mark.parametrize("name", ["p2p", "pf"])
def test_a_pretrained_policy_drives_the_deploy_controller_by_name(name):
    """In an open scan with its target 3 m ahead, the NumPy controller drives forward, never backward."""
    ctl = Controller(name)
    if name == "p2p":
        ctl.set_goal([3.0, 0.0])
    else:
        ctl.set_path([[0.0, 0.0], [1.5, 0.0], [3.0, 0.0]])
    speeds = [ctl.command(np.full(64, 8.0, np.float32), np.array([0.1 * k, 0.0, 0.0]))[0] for k in range(5)]
    assert min(speeds) >= 0.0 and max(speeds) > 0.2, speeds
