"""Sensitivity specs: refusals that name the key, how a point is applied, the noise floor of
Morris's μ*, and a tiny run end to end (resumable, refused on another seed)."""

from __future__ import annotations

import numpy as np
import pytest
from SALib.analyze import morris as morris_analyze
from SALib.sample import morris as morris_sample

from fewbeam._config import ConfigError
from fewbeam.campaign.experiments import build_settings
from fewbeam.design.sensitivity import load_sensitivity, noise_mu_star, run_sensitivity
from fewbeam.sonar import load_sonar, preset

BASE = {"name": "s", "parameters": {"environment.depth_m": [20.0, 80.0],
                                    "sonar.ping_interval_s": [0.3, 1.0]}}


def spec(**changes):
    return load_sensitivity({**BASE, **changes})


@pytest.mark.parametrize("changes, words", [
    ({"parameters": {}}, ["[parameters]", "empty"]),
    ({"parameters": {"environment.depth_m": [20.0, 80.0]}}, ["at least two"]),
    ({"parameters": {"colour.red": [0, 1], "environment.depth_m": [1, 2]}},
     ["'colour.red'", "unknown parameter"]),
    ({"parameters": {"sonar.colour": [0, 1], "environment.depth_m": [1, 2]}},
     ["'sonar.colour'"]),
    ({"parameters": {"environment.depth_m": [80.0, 20.0], "sonar.ping_interval_s": [0.3, 1]}},
     ["environment.depth_m", "inverted"]),
    ({"parameters": {"environment.depth_m": [20.0], "sonar.ping_interval_s": [0.3, 1]}},
     ["environment.depth_m", "[low, high]"]),
    ({"parameters": {"environment.depth_m": [20.0, 5000.0], "sonar.ping_interval_s": [0.3, 1]}},
     ["high bounds", "depth_m"]),
    ({"parameters": {"environment.colour": [0.0, 1.0], "sonar.ping_interval_s": [0.3, 1]}},
     ["colour"]),
    ({"levels": 3}, ["levels = 3"]),
    ({"sobol_samples": 12}, ["sobol_samples = 12", "power of 2"]),
    ({"top": 3}, ["top = 3"]),
    ({"sonars": ["single"]}, ["sonars", "at least two"]),
    ({"maps": 0}, ["maps = 0"]),
    ({"colour": 1}, ["unknown key 'colour'"]),
])
def test_bad_specs_are_refused_naming_the_key(changes, words):
    with pytest.raises(ConfigError) as err:
        spec(**changes)
    for word in words:
        assert word in str(err.value)


def test_a_point_sets_the_sea_both_ways_the_shared_settings_and_only_the_beams_named():
    s = spec(parameters={"environment.depth_m": [20.0, 80.0],
                         "sonar.ping_interval_s": [0.3, 1.0],
                         "beams.side_vertical_width_deg": [5.0, 30.0]},
             estimate={"altitude_m": 30.0})
    sections, tables = s.point({})
    assert [load_sonar(t) for t in tables] == [preset("single"), preset("three")]
    sections, tables = s.point({"environment.depth_m": 33.0, "sonar.ping_interval_s": 0.4,
                                "beams.side_vertical_width_deg": 7.0})
    setting = build_settings(sections, where="t")[0]
    assert setting.truth.depth_m == setting.estimate.depth_m == 33.0
    assert setting.estimate.altitude_m == 30.0                # [estimate] keeps its own
    single, three = (load_sonar(t) for t in tables)
    assert single.ping_interval_s == three.ping_interval_s == 0.4
    assert np.degrees(single.beams[0].vertical_width_rad) == pytest.approx(10.0)   # on axis
    widths = sorted(round(float(np.degrees(b.vertical_width_rad)), 6) for b in three.beams)
    assert widths == [7.0, 7.0, 10.0]


def test_the_noise_floor_is_what_morris_gives_an_output_of_pure_map_noise():
    problem = {"num_vars": 4, "names": list("abcd"), "bounds": [[0.0, 1.0]] * 4}
    x = morris_sample.sample(problem, 200, num_levels=4, seed=3)
    rng = np.random.default_rng(4)
    maps, p = 100, 0.04
    y = 1000.0 * rng.binomial(maps, p, size=len(x)) / maps      # no parameter has an effect
    mu_star = morris_analyze.analyze(problem, x, y, num_levels=4, seed=5)["mu_star"]
    floor = noise_mu_star(y, maps, 4)
    assert np.mean(mu_star) == pytest.approx(floor, rel=0.15)


TINY = {"name": "tiny-sensitivity", "maps": 2, "trajectories": 2, "top": 2, "sobol_samples": 2,
        "parameters": {"environment.depth_m": [30.0, 70.0],
                       "avoidance.horizon_s": [6.0, 10.0],
                       "vehicle.assumed_yaw_rate_std_rad_s": [0.005, 0.02]},
        "world": {"n_obstacles": 6}}


def test_a_tiny_run_ranks_every_parameter_and_resumes(tmp_path):
    out = tmp_path / "s"
    r = run_sensitivity(load_sensitivity(TINY), out, workers=1, progress=False)
    assert r.points == (2 * 4, 2 * (2 + 2))
    benefit = "benefit single - three"
    assert sorted(r.morris[benefit]["names"]) == sorted(TINY["parameters"])
    assert len(r.top) == 2 and set(r.top) <= set(TINY["parameters"])
    assert set(r.sobol[benefit]["ST"].shape) == {2}
    text = (out / "report.md").read_text()
    assert "Morris screening" in text and "Sobol indices" in text
    ranking = (out / "ranking.csv").read_text().splitlines()
    assert len(ranking) == 1 + 3
    for figure in ("morris.png", "sobol.png"):
        assert (out / figure).stat().st_size > 0
    again = run_sensitivity(load_sensitivity(TINY), out, workers=1, progress=False)
    assert again.top == r.top
    np.testing.assert_array_equal(again.morris[benefit]["mu_star"], r.morris[benefit]["mu_star"])
    with pytest.raises(ConfigError, match="another seed"):
        run_sensitivity(load_sensitivity(TINY), out, seed=1, progress=False)


def test_a_point_that_blinds_the_sonar_runs_the_vehicle_without_avoidance():
    from fewbeam.campaign.runner import streams
    from fewbeam.design.sensitivity import evaluate_point
    from fewbeam.episode import run_episode
    from fewbeam.scenario import Scenario

    s = load_sensitivity({**TINY, "parameters": {
        "environment.depth_m": [10.0, 70.0], "beams.centre_vertical_width_deg": [5.0, 20.0]}})
    sections, tables = s.point({"environment.depth_m": 10.0, "sonar.design_pfa": 1e-4,
                                "beams.centre_vertical_width_deg": 20.0})
    setting = build_settings(sections, where="t")[0]
    with pytest.raises(ValueError, match="no beam can detect"):
        Scenario.build(load_sonar(tables[0]), world=setting.world, truth=setting.truth,
                       estimate=setting.estimate)
    [(_, _, name, rows)] = evaluate_point("morris", 0, sections, tables[0], s.name, 3, 0)
    assert name == "single" and all(blind == 1 for _, _, blind in rows)
    sc = Scenario.build(load_sonar("single"), world=setting.world)
    for map_id, outcome, _ in rows:
        map_rng, sensor, motion = streams(0, f"{s.name}-sensitivity", map_id)
        r = run_episode(sc, sc.policy("never-avoid"), sc.obstacles(map_rng), sensor, motion)
        assert r.outcome.value == outcome


def test_the_command_refuses_a_bad_spec_with_status_2_naming_the_key(tmp_path, capsys):
    from fewbeam.cli import main

    spec = tmp_path / "bad.toml"
    spec.write_text('name = "x"\n[parameters]\n"environment.depth_m" = [80.0, 20.0]\n'
                    '"sonar.ping_interval_s" = [0.3, 1.0]\n')
    assert main(["sensitivity", str(spec), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "environment.depth_m" in err and "inverted" in err
    assert not (tmp_path / "o").exists()
