"""The quick preset itself, in the training building: the budget at which the search improves on its hand-tuned
trial. A module of its own, so that pytest-xdist runs it beside the other search tests (.ci/run sets
AUTORL_NAV_SLOW=1)."""

import json

import pytest

from tests.search_runs import job


@pytest.mark.slow  # 8.5-13 min on 2 cores
def test_the_quick_preset_beats_its_hand_tuned_trial_in_the_training_building(tmp_path):
    """The budget at which the quick preset improves on the hand-tuned trial: the quick preset itself (8 + 4
    trials of 40,000 steps, 8.5-13 min on 2 cores). Measured with seed 0 (bench/autorl_quick.py, 2-core AMD EPYC,
    2026-12-18, 3-step returns): the phase-2 winner reached 0.525 +- 0.035 held-out success on 200 fresh episodes,
    the hand-tuned trial 0.140 +- 0.025 (with one-step targets 0.185 and 0.00)."""
    job(tmp_path, "--quick", timeout=3600)  # the quick preset in train_gdc3_wing, default ranges
    summary = json.loads((tmp_path / "summary.json").read_text())
    best, hand = summary["phase2"]["reeval"], summary["phase1"]["seeded_reeval"]
    assert best["objective"] - 2 * best["objective_se"] > hand["objective"]
