"""The one compiled loop: its faces agree, it reads each policy's own settings, and its
caches belong to their scenario."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fewbeam.avoidance import (
    Action,
    AvoidanceConfig,
    ExpectedLossPolicy,
    NeverAvoidPolicy,
    OraclePolicy,
    SingleBeamReactionPolicy,
)
from fewbeam.episode import Outcome, run_episode
from fewbeam.onboard import OnboardSystem
from fewbeam.scenario import POLICIES, Scenario
from fewbeam.sonar import preset
from fewbeam.vehicle import VehicleConfig
from fewbeam.world import Obstacles, WorldConfig

NOISY = VehicleConfig(surge_bias_m_s=0.3, surge_noise_m_s=0.2, yaw_rate_bias_rad_s=0.005,
                      yaw_rate_noise_rad_s=0.01)


@pytest.fixture(scope="module")
def scenarios():
    return {"single": Scenario.build(preset("single")),
            "three": Scenario.build(preset("three")),
            "noisy": Scenario.build(preset("three"), vehicle=NOISY,
                                    world=WorldConfig(n_obstacles=20))}


def run(sc, policy, obstacles, seed, **kw):
    return run_episode(sc, policy, obstacles, np.random.default_rng([seed, 1]),
                       np.random.default_rng([seed, 2]), **kw)


def same(a, b):
    return ((a.outcome, a.pings, a.interventions, a.time_s, a.path_length_m,
             a.closest_approach_m) == (b.outcome, b.pings, b.interventions, b.time_s,
                                       b.path_length_m, b.closest_approach_m)
            and np.array_equal(a.first_detection_range_m, b.first_detection_range_m,
                               equal_nan=True))


@pytest.mark.parametrize("key", ["single", "three", "noisy"])
@pytest.mark.parametrize("policy", POLICIES)
def test_recording_does_not_change_the_episode(scenarios, key, policy):
    sc = scenarios[key]
    p = sc.policy(policy)
    for seed in range(2):
        plain = run(sc, p, sc.obstacles(seed), seed)
        recorded = run(sc, p, sc.obstacles(seed), seed, record=True)
        assert same(plain, recorded)
        assert isinstance(plain.outcome, Outcome)
        history = recorded.history
        assert len(history["time_s"]) == len(history["positions"]) == recorded.pings
        assert np.isclose(history["time_s"][-1] + sc.sonar.ping_interval_s, recorded.time_s)


@pytest.mark.parametrize("key", ["single", "three", "noisy"])
def test_the_onboard_system_makes_the_loops_decisions_on_its_pings(scenarios, key):
    """Fed the pings and headings the loop recorded, OnboardSystem chooses the same actions
    and holds the same beliefs, to the bit: both call the same compiled functions."""
    sc = scenarios[key]
    policy = sc.policy("auto")
    onboard = OnboardSystem(sc, policy)
    names = [a.name for a in policy.actions]
    for seed in range(3):
        history = run(sc, policy, sc.obstacles(seed), seed, record=True).history
        onboard.reset()
        for pose, ping, belief, action in zip(history["pose"], history["ping"],
                                              history["belief"], history["action"], strict=True):
            chosen = onboard.step(ping.intensity, pose.heading_rad, pose.x_m, pose.y_m)
            assert names[chosen] == action
            np.testing.assert_array_equal(onboard.belief, belief)


def test_policies_are_run_with_their_own_settings(scenarios):
    sc = scenarios["three"]
    v = sc.vehicle
    ahead = Obstacles([70.0], [sc.world.start.y_m + 1.0], 2.0, sc.target_strength_db)
    cheap = AvoidanceConfig(collision_cost=1e-3, correct_intervention_cost=0.0)
    reckless = ExpectedLossPolicy(cheap, sc.trajectories, surge_m_s=v.surge_m_s)
    assert run(sc, reckless, ahead, 0).interventions == 0
    assert run(sc, sc.policy("expected-loss"), ahead, 0).interventions > 0
    carefree = SingleBeamReactionPolicy(AvoidanceConfig(false_alarm_cost=1e6), sc.trajectories,
                                        sc.grid, surge_m_s=v.surge_m_s,
                                        max_turn_rate_rad_s=v.max_turn_rate_rad_s,
                                        vehicle_radius_m=v.radius_m)
    default = run(sc, sc.policy("single-beam-reaction"), ahead, 0)
    assert run(sc, carefree, ahead, 0).closest_approach_m < default.closest_approach_m - 0.5
    wide = OraclePolicy(sc.avoidance, surge_m_s=v.surge_m_s,
                        max_turn_rate_rad_s=v.max_turn_rate_rad_s, vehicle_radius_m=6.0)
    narrow = run(sc, sc.policy("oracle"), ahead, 0)
    assert run(sc, wide, ahead, 0).closest_approach_m > narrow.closest_approach_m + 2.0


def test_an_action_set_with_two_straight_actions(scenarios):
    sc = scenarios["three"]
    v = sc.vehicle
    config = AvoidanceConfig(actions=(Action("straight", 0.0), Action("port", 1.0),
                                      Action("also straight", 0.0), Action("starboard", -1.0)))
    oracle = OraclePolicy(config, surge_m_s=v.surge_m_s, max_turn_rate_rad_s=v.max_turn_rate_rad_s,
                          vehicle_radius_m=v.radius_m)
    for seed in range(3):
        assert run(sc, oracle, sc.obstacles(seed), seed).outcome == Outcome.GOAL


def test_a_subclassed_policy_runs_as_its_kind(scenarios):
    sc = scenarios["single"]

    class Stubborn(NeverAvoidPolicy):
        name = "stubborn"

    ahead = Obstacles([70.0], [sc.world.start.y_m], 2.0, sc.target_strength_db)
    result = run(sc, Stubborn(sc.avoidance.actions), ahead, 0)
    assert same(result, run(sc, sc.policy("never-avoid"), ahead, 0))
    assert result.outcome == Outcome.COLLISION


def test_a_replaced_scenario_builds_its_own_motion_tables(scenarios):
    sc = scenarios["single"]
    run(sc, sc.policy("auto"), sc.obstacles(0), 0)             # fills sc's caches
    wider = dataclasses.replace(sc, vehicle=dataclasses.replace(
        sc.vehicle, assumed_yaw_rate_std_rad_s=0.05))
    assert wider.motion_tables() is not sc.motion_tables()
    assert not np.array_equal(wider.motion_tables().rotation, sc.motion_tables().rotation)


def test_outcome_codes_round_trip():
    assert [Outcome.from_code(o.code) for o in Outcome] == list(Outcome)
    assert Outcome.COLLISION == "collision" and str(Outcome.LEFT_AREA) == "left_area"
