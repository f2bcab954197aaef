"""NetworkWidths: the one checked value that carries --widths to the networks, and its two spellings (the command
line's text, the search's phase-2 parameters)."""

import dataclasses
import random

import pytest

from autorl_nav.cli import main
from autorl_nav.search.presets import get_preset, trial_setup
from autorl_nav.search.spaces import search_spaces, seeded_point
from autorl_nav.train.config import TrainConfig, make_train_config
from autorl_nav.train.widths import PAPER_WIDTHS, NetworkWidths, parse_widths

ODD = NetworkWidths((24, 12, 8), (), (8, 4, 3))  # no embedding (the action joins at the input), 3 joint layers


@pytest.mark.parametrize("widths", [PAPER_WIDTHS["p2p"], PAPER_WIDTHS["pf"], ODD])
def test_the_text_and_the_search_parameters_give_back_the_same_widths(widths):
    assert NetworkWidths.parse(widths.text()) == widths
    params = widths.params()
    shuffled = dict(random.Random(0).sample(sorted(params.items()), len(params)))
    assert NetworkWidths.from_params(shuffled) == widths  # layers ordered by their index, not by the dict
    assert make_train_config("pf", widths=widths).widths == widths


def test_the_empty_text_means_the_paper_widths_and_the_odd_one_parses():
    assert parse_widths(None) is None and parse_widths("") is None
    assert parse_widths("24,12,8//8,4,3") == ODD
    assert make_train_config("pf", widths=parse_widths("")) == make_train_config("pf")


@pytest.mark.parametrize("fields, name", [
    (dict(actor_widths=(50, 20)), "actor_widths"),
    (dict(critic_embed=(50,)), "critic_embed"),
    (dict(critic_joint=()), "critic_joint"),
    (dict(critic_joint=(10, 0)), "critic_joint"),
    (dict(actor_widths=(50, 20.5, 10)), "actor_widths"),  # not a whole number of units
    (dict(actor_widths=(50, True, 10)), "actor_widths"),
    (dict(critic_embed=[50, 20]), "critic_embed"),  # a list: TrainConfig would not hash (a static jit argument)
    (dict(critic_joint=10), "critic_joint"),  # not a tuple at all
])
def test_widths_a_network_cannot_have_are_refused_naming_the_field(fields, name):
    with pytest.raises(ValueError, match=rf"TrainConfig\.{name} out of range"):
        dataclasses.replace(PAPER_WIDTHS["p2p"], **fields)
    with pytest.raises(ValueError, match=rf"TrainConfig\.{name} out of range"):
        TrainConfig(**fields)  # the same check


def test_the_seeded_phase_2_trial_trains_the_given_networks():
    spaces = search_spaces("pf", widths=ODD)
    assert [p.name for p in spaces[2]] == list(ODD.params())
    cfg, _ = trial_setup("pf", "train_gdc3_wing", get_preset("quick"), seeded_point(spaces[1]),
                         NetworkWidths.from_params(seeded_point(spaces[2])))
    assert cfg.widths == ODD


@pytest.mark.parametrize("command", ["train", "search"])
@pytest.mark.parametrize("text, words", [("50,20,10/50/10,10", "critic_embed"), ("50,x,10/50,20/10,10", "must read")])
def test_bad_widths_name_the_option_and_exit_2(command, text, words, tmp_path, capsys):
    assert main([command, "--widths", text, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "--widths" in err and words in err and not (tmp_path / "out").exists()
