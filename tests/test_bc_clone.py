"""`autorl-nav bc` end to end on a small room: the CLI parses, policies/bc.py's clone_apf runs the pipeline and saves
the actor with its report; policies/ stays below train/."""

import json
import subprocess
import sys

import numpy as np

from autorl_nav.policies.saved import load_policy
from autorl_nav.sim.maps import save_map
from autorl_nav.sim.procedural import empty_room


def test_bc_command_saves_the_cloned_actor_and_prints_its_report(tmp_path, capsys):
    from autorl_nav.cli import main

    yaml = save_map(empty_room(12.0, 12.0), tmp_path / "room.yaml")
    out = tmp_path / "bc_room"
    assert main(["bc", "--map", str(yaml), "--transitions", "200", "--test", "50", "--epochs", "2", "--seed", "3",
                 "--out", str(out)]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["policy"] == str(out.with_suffix(".npz")) and (line["train"], line["test"]) == (200, 50)
    assert 0.0 < line["teacher_success"] <= 1.0 and line["episodes"] >= 512 and np.isfinite(line["test_mse"])
    actor = load_policy(out)
    assert actor.meta["policy"] == "bc" and actor.meta["teacher"] == "apf"
    assert (actor.meta["map"], actor.meta["seed"], actor.meta["test_mse"]) == (str(yaml), 3, line["test_mse"])
    assert [w.shape[1] for w, _ in actor.layers] == [50, 20, 10, 2]  # the paper's P2P actor, 2 actions out
    assert actor.act(np.zeros(actor.obs_dim, np.float32)).shape == (2,)


def test_policies_bc_does_not_import_train_or_search():
    code = ("import sys, autorl_nav.policies.bc; "
            "print([m for m in sys.modules if m.startswith(('autorl_nav.train', 'autorl_nav.search'))])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
