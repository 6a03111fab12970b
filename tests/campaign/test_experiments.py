"""The paper's experiments run one beam and both three-beam layouts, and a failure is what the
episode loop calls one."""

from __future__ import annotations

from pathlib import Path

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


def test_the_known_speed_example_runs_the_surge_experiments_maps_at_its_true_speeds():
    """examples/surge-known-speed.toml: the same maps (the name keys them), the same 0-kn
    setting, and a 10 kn setting that moves as the +5 kn error does but knows it."""
    path = Path(__file__).parents[2] / "examples" / "surge-known-speed.toml"
    known, surge = load_experiment(path), load_experiment("surge")
    assert known.name == surge.name
    by_label = {s.label: s for s in surge.settings}
    at_zero = by_label["vehicle.surge_bias_kn = 0.0"]
    at_five = by_label["vehicle.surge_bias_kn = 5.0"]
    five_kn, ten_kn = known.settings
    assert five_kn.world == at_zero.world and five_kn.vehicle == at_zero.vehicle
    assert ten_kn.world == at_five.world
    assert ten_kn.vehicle.motion() == pytest.approx(at_five.vehicle.motion())
    assert ten_kn.vehicle.surge_bias_m_s == 0.0
    assert ten_kn.vehicle.surge_m_s == pytest.approx(2.0 * at_five.vehicle.surge_m_s)
    assert ten_kn.vehicle.assumed_surge_std_m_s == at_five.vehicle.assumed_surge_std_m_s
