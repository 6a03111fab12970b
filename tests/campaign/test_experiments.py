"""The paper's experiments run one beam and both three-beam layouts, and a failure is what the
episode loop calls one."""

from __future__ import annotations

import pytest

from fewbeam.campaign.experiments import DEFAULT_SONARS, builtin_names, load_experiment
from fewbeam.campaign.store import FAILURES, OUTCOMES
from fewbeam.episode import Outcome
from fewbeam.sonar import PRESETS

THREE_PRESETS = ("single", "three", "three-fan")


def test_an_experiment_that_names_no_sonars_runs_the_three_presets():
    assert DEFAULT_SONARS == THREE_PRESETS and set(DEFAULT_SONARS) <= set(PRESETS)
    experiment = load_experiment({"name": "plain"})
    assert tuple(s.name for s in experiment.sonars) == THREE_PRESETS
    assert experiment.combos == (("single", "auto"), ("three", "auto"), ("three-fan", "auto"),
                                 ("-", "never-avoid"), ("-", "oracle"))


@pytest.mark.parametrize("name", builtin_names())
def test_every_paper_experiment_runs_one_beam_and_both_three_beam_layouts(name):
    experiment = load_experiment(name)
    assert tuple(s.name for s in experiment.sonars) == THREE_PRESETS
    assert experiment.source["sonars"] == list(THREE_PRESETS)     # named in the file itself


def test_the_stored_outcomes_are_the_episode_outcomes_and_leaving_the_area_is_a_failure():
    assert OUTCOMES == tuple(o.value for o in Outcome)
    assert set(FAILURES) == {Outcome.COLLISION.value, Outcome.LEFT_AREA.value}
