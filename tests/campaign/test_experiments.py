"""The paper's experiments run one beam and both three-beam layouts."""

from __future__ import annotations

import pytest

from fewbeam.campaign.experiments import DEFAULT_SONARS, builtin_names, load_experiment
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

