"""The command line: help for every subcommand, the demo's outputs, clear errors for bad input."""

import json
import subprocess
import sys

import pytest

from autorl_nav.cli import build_parser, main

SUBCOMMANDS = ["bc", "demo", "evaluate", "export", "maps", "policies", "render", "report", "search", "train"]


def test_help_lists_every_subcommand(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert all(cmd in out for cmd in SUBCOMMANDS)


@pytest.mark.parametrize("cmd", SUBCOMMANDS)
def test_each_subcommand_has_help(cmd, capsys):
    with pytest.raises(SystemExit) as exit_:
        main([cmd, "--help"])
    assert exit_.value.code == 0 and "usage" in capsys.readouterr().out


def test_parser_knows_exactly_these_subcommands():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert sorted(sub.choices) == sorted(SUBCOMMANDS)


def test_demo_writes_trajectories_and_summary(tmp_path):
    from autorl_nav.sim.procedural import generate_office
    import numpy as np
    from PIL import Image

    office = generate_office(20, 14, seed=1)
    img = np.where(office.occupied[::-1], 0, 254).astype(np.uint8)
    Image.fromarray(img).save(tmp_path / "office.pgm")
    (tmp_path / "office.yaml").write_text("image: office.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n"
                                          "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    out = tmp_path / "out"
    assert main(["demo", "--map", str(tmp_path / "office.yaml"), "--episodes", "2", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["policies"]) == {"random", "straight-to-goal"}
    assert (out / "trajectories.png").stat().st_size > 10_000 and (out / "trajectories.svg").exists()


def test_bad_map_exits_nonzero_with_the_file_named(tmp_path):
    bad = tmp_path / "broken.yaml"
    bad.write_text("image: nowhere.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
                   "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    proc = subprocess.run([sys.executable, "-m", "autorl_nav.cli", "render", "--map", str(bad), "--out",
                           str(tmp_path / "f.png")], capture_output=True, text=True)
    assert proc.returncode == 2 and "nowhere.pgm" in proc.stderr
    assert not (tmp_path / "f.png").exists()


def test_maps_lists_the_bundled_maps(capsys):
    assert main(["maps"]) == 0
    out = capsys.readouterr().out
    assert "train_gdc3_wing" in out and "willow_garage" in out


def test_train_with_the_torch_backend_writes_a_run_directory(tmp_path):
    from autorl_nav.sim.procedural import generate_office
    import numpy as np
    from PIL import Image

    office = generate_office(16, 12, seed=2)
    Image.fromarray(np.where(office.occupied[::-1], 0, 254).astype(np.uint8)).save(tmp_path / "office.pgm")
    (tmp_path / "office.yaml").write_text("image: office.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n"
                                          "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    out = tmp_path / "run"
    args = ["train", "--map", str(tmp_path / "office.yaml"), "--steps", "6000", "--seeds", "2", "--backend", "torch",
            "--eval-every", "6000", "--eval-episodes", "4", "--buffer-size", "8000", "--widths", "24,12,8/20,10/8,4",
            "--n-step", "2", "--replay-dtype", "float16", "--out", str(out)]
    assert main(args) == 0  # 3 chunks of 2,000 steps; updates start at 5,000 steps
    summary = json.loads((out / "summary.json").read_text())
    assert summary["env_steps_per_agent"] == 6000 and summary["failed"] == [False, False]
    train_cfg = json.loads((out / "config.json").read_text())["train"]
    assert train_cfg["update_backend"] == "torch" and train_cfg["n_step"] == 2 and train_cfg["replay_dtype"] == "float16"
    assert (train_cfg["actor_widths"], train_cfg["critic_embed"], train_cfg["critic_joint"]) == ([24, 12, 8], [20, 10], [8, 4])
    assert (out / "policies" / "agent_1_best.npz").exists()
    from autorl_nav.train.checkpoint import read_meta

    assert read_meta(out / "checkpoint")["steps"] == 6000


def test_train_refuses_a_negative_checkpoint_period_before_training(tmp_path, capsys):
    assert main(["train", "--checkpoint-minutes", "-1", "--steps", "1000", "--out", str(tmp_path / "run")]) == 2
    assert "--checkpoint-minutes" in capsys.readouterr().err and not (tmp_path / "run").exists()


@pytest.mark.parametrize("widths", ["50,20,10/50,20", "50,x,10/50,20/10,10", "50,20/50,20/10,10"])
def test_train_refuses_malformed_widths_before_training(widths, tmp_path, capsys):
    assert main(["train", "--widths", widths, "--steps", "1000", "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert "widths" in err and not (tmp_path / "run").exists()


def test_a_one_unit_critic_layer_is_warned_about_with_widths_that_drop_it(tmp_path, capsys):
    from autorl_nav.train.config import make_train_config
    from autorl_nav.train.widths import one_unit_warning, parse_widths

    message = one_unit_warning(make_train_config("pf").widths)  # the paper's PF critic: [522, 41] + [62, 1]
    fix = message.split("--widths ")[1].split()[0]
    assert fix == "323,47,560/522,41/62" and one_unit_warning(parse_widths(fix)) is None
    assert one_unit_warning(make_train_config("p2p").widths) is None
    # the search warns too, before it refuses an inverted range without training
    assert main(["search", "--task", "pf", "--range", "reward.goal=5:1", "--out", str(tmp_path / "s")]) == 2
    assert "one ReLU unit" in capsys.readouterr().err and not (tmp_path / "s").exists()
