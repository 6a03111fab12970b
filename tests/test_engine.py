"""The compiled episode loop returns the Python loop's episode, draw for draw."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fewbeam import _engine
from fewbeam.avoidance import (
    Action,
    AvoidanceConfig,
    ExpectedLossPolicy,
    NeverAvoidPolicy,
    OraclePolicy,
    SingleBeamReactionPolicy,
)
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


def assert_same_episode(a, b):
    """Every field equal, exactly: same draws, same arithmetic."""
    assert (b.outcome, b.pings, b.interventions) == (a.outcome, a.pings, a.interventions)
    assert (b.time_s, b.path_length_m, b.closest_approach_m) == (
        a.time_s, a.path_length_m, a.closest_approach_m)
    np.testing.assert_array_equal(b.first_detection_range_m, a.first_detection_range_m)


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
        assert_same_episode(a, b)
    assert outcomes <= {"goal", "collision", "left_area", "timeout"}


def test_compiled_loop_on_an_empty_map_and_a_head_on_obstacle(scenarios):
    sc = scenarios[("three", "exact")]
    empty = Obstacles([], [], 2.0, sc.target_strength_db)
    ahead = Obstacles([70.0], [sc.world.start.y_m], 2.0, sc.target_strength_db)
    for obstacles in (empty, ahead):
        for policy in ("auto", "oracle", "never-avoid"):
            assert_same_episode(*both(sc, sc.policy(policy), obstacles, 3))
    assert both(sc, sc.policy("never-avoid"), ahead, 0)[1].outcome == "collision"


def test_recording_needs_the_python_loop(scenarios):
    sc = scenarios[("single", "exact")]
    with pytest.raises(ValueError, match="compiled=False"):
        run_episode(sc, sc.policy("auto"), sc.obstacles(0), np.random.default_rng(0),
                    np.random.default_rng(1), record=True, compiled=True)
    recorded = run_episode(sc, sc.policy("auto"), sc.obstacles(0), np.random.default_rng(0),
                           np.random.default_rng(1), record=True)
    assert recorded.history is not None and len(recorded.history["time_s"]) == recorded.pings


def test_policies_with_settings_of_their_own(scenarios):
    """The compiled loop takes a policy's config, table and radius from the policy itself."""
    sc = scenarios[("three", "exact")]
    v = sc.vehicle
    cheap = AvoidanceConfig(collision_cost=20.0, reversal_cost=5.0, clear_probability=0.2)
    timid = AvoidanceConfig(false_alarm_cost=1.0)
    second_straight = AvoidanceConfig(actions=(Action("straight", 0.0), Action("port", 1.0),
                                               Action("also straight", 0.0),
                                               Action("starboard", -1.0)))
    policies = [
        ExpectedLossPolicy(cheap, sc.trajectories, surge_m_s=v.surge_m_s),
        SingleBeamReactionPolicy(timid, sc.trajectories, sc.grid, surge_m_s=v.surge_m_s,
                                 max_turn_rate_rad_s=v.max_turn_rate_rad_s, vehicle_radius_m=2.0),
        OraclePolicy(sc.avoidance, surge_m_s=v.surge_m_s,
                     max_turn_rate_rad_s=v.max_turn_rate_rad_s, vehicle_radius_m=3.0),
        OraclePolicy(second_straight, surge_m_s=v.surge_m_s,
                     max_turn_rate_rad_s=v.max_turn_rate_rad_s, vehicle_radius_m=v.radius_m),
    ]
    for policy in policies:
        for seed in range(3):
            assert_same_episode(*both(sc, policy, sc.obstacles(seed), seed))


def test_unknown_policy_classes_fall_back_to_the_python_loop(scenarios):
    sc = scenarios[("single", "exact")]

    class Stubborn(NeverAvoidPolicy):
        name = "stubborn"

    policy = Stubborn(sc.avoidance.actions)
    result = run_episode(sc, policy, sc.obstacles(0), np.random.default_rng(0),
                         np.random.default_rng(1))
    assert result.outcome in {"goal", "collision", "left_area", "timeout"}
    with pytest.raises(TypeError, match="compiled=False"):
        run_episode(sc, policy, sc.obstacles(0), np.random.default_rng(0),
                    np.random.default_rng(1), compiled=True)


def test_a_replaced_scenario_does_not_share_the_compiled_constants(scenarios):
    sc = scenarios[("single", "exact")]
    run_episode(sc, sc.policy("auto"), sc.obstacles(0), np.random.default_rng(0),
                np.random.default_rng(1))            # fills sc's caches
    turning = dataclasses.replace(sc, vehicle=dataclasses.replace(sc.vehicle,
                                                                  yaw_rate_bias_rad_s=0.05))
    assert_same_episode(*both(turning, turning.policy("never-avoid"), turning.obstacles(1), 1))
