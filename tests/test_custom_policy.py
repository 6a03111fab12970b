"""examples/custom_policy.py: a policy with a rule of its own runs through the same loop."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from fewbeam.episode import Outcome, run_episode
from fewbeam.onboard import OnboardSystem
from fewbeam.scenario import Scenario
from fewbeam.sonar import preset
from fewbeam.world import Obstacles

_spec = importlib.util.spec_from_file_location(
    "custom_policy", Path(__file__).parents[1] / "examples" / "custom_policy.py")
example = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(example)


@pytest.mark.compile_heavy
def test_a_custom_rule_avoids_an_obstacle_ahead_and_its_faces_agree():
    sc = Scenario.build(preset("three-fan"))
    policy = example.ThresholdReactorPolicy(sc.avoidance, sc.grid,
                                            vehicle_radius_m=sc.vehicle.radius_m)
    ahead = Obstacles([70.0], [sc.world.start.y_m + 0.5], 2.0, sc.target_strength_db)
    rngs = (np.random.default_rng(1), np.random.default_rng(2))
    assert run_episode(sc, sc.policy("never-avoid"), ahead, *rngs).outcome == Outcome.COLLISION
    result = run_episode(sc, policy, ahead, np.random.default_rng(1), np.random.default_rng(2),
                         record=True)
    assert result.outcome == Outcome.GOAL and result.interventions > 0
    # the onboard system runs the same rule on the recorded pings and makes the same choices
    onboard = OnboardSystem(sc, policy)
    names = [a.name for a in policy.actions]
    history = result.history
    for pose, ping, action in zip(history["pose"], history["ping"], history["action"],
                                  strict=True):
        assert names[onboard.step(ping.intensity, pose.heading_rad, pose.x_m, pose.y_m)] == action
