"""The compiled episode loop returns the Python loop's episode, draw for draw."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fewbeam import _engine
from fewbeam.episode import POLICIES, Scenario, run_episode
from fewbeam.sonar import preset
from fewbeam.vehicle import VehicleConfig
from fewbeam.world import Obstacles, WorldConfig

pytestmark = pytest.mark.skipif(not _engine.AVAILABLE, reason="numba not installed "
                                "(or FEWBEAM_PURE_NUMPY set): only the Python loop exists")

NOISY = VehicleConfig(surge_bias_m_s=0.3, surge_noise_m_s=0.2, yaw_rate_bias_rad_s=0.005,
                      yaw_rate_noise_rad_s=0.01)


@pytest.fixture(scope="module")
def scenarios():
    out = {(name, "exact"): Scenario.build(preset(name)) for name in ("single", "three")}
    out[("three", "noisy")] = Scenario.build(preset("three"), vehicle=NOISY,
                                             world=WorldConfig(n_obstacles=20))
    gaussian = dataclasses.replace(preset("three-fan"), target_fluctuation="steady")
    out[("three-fan", "steady")] = Scenario.build(gaussian)
    return out


def both(sc, policy, obstacles, seed):
    return [run_episode(sc, policy, obstacles, np.random.default_rng([seed, 1]),
                        np.random.default_rng([seed, 2]), compiled=compiled)
            for compiled in (False, True)]


@pytest.mark.parametrize("key", [("single", "exact"), ("three", "exact"), ("three", "noisy"),
                                 ("three-fan", "steady")])
@pytest.mark.parametrize("policy", POLICIES)
def test_compiled_loop_gives_the_python_episode(scenarios, key, policy):
    sc = scenarios[key]
    p = sc.policy(policy)
    outcomes = set()
    for seed in range(4):
        a, b = both(sc, p, sc.obstacles(seed), seed)
        outcomes.add(a.outcome)
        assert (b.outcome, b.pings, b.interventions) == (a.outcome, a.pings, a.interventions)
        assert b.time_s == pytest.approx(a.time_s, rel=1e-12)
        assert b.path_length_m == pytest.approx(a.path_length_m, rel=1e-12)
        assert b.closest_approach_m == pytest.approx(a.closest_approach_m, rel=1e-9, abs=1e-9)
        np.testing.assert_allclose(b.first_detection_range_m, a.first_detection_range_m,
                                   rtol=1e-12)
    assert outcomes <= {"goal", "collision", "left_area", "timeout"}


def test_compiled_loop_on_an_empty_map_and_a_head_on_obstacle(scenarios):
    sc = scenarios[("three", "exact")]
    empty = Obstacles([], [], 2.0, sc.target_strength_db)
    ahead = Obstacles([70.0], [sc.world.start.y_m], 2.0, sc.target_strength_db)
    for obstacles in (empty, ahead):
        for policy in ("auto", "oracle", "never-avoid"):
            a, b = both(sc, sc.policy(policy), obstacles, 3)
            assert (b.outcome, b.pings, b.interventions) == (a.outcome, a.pings, a.interventions)
            assert b.path_length_m == pytest.approx(a.path_length_m, rel=1e-12)
    assert both(sc, sc.policy("never-avoid"), ahead, 0)[1].outcome == "collision"


def test_recording_needs_the_python_loop(scenarios):
    sc = scenarios[("single", "exact")]
    with pytest.raises(ValueError, match="compiled=False"):
        run_episode(sc, sc.policy("auto"), sc.obstacles(0), np.random.default_rng(0),
                    np.random.default_rng(1), record=True, compiled=True)
    recorded = run_episode(sc, sc.policy("auto"), sc.obstacles(0), np.random.default_rng(0),
                           np.random.default_rng(1), record=True)
    assert recorded.history is not None and len(recorded.history["time_s"]) == recorded.pings
