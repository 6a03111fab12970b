"""The onboard system behaves as a vehicle's software (tests/test_episode_loop.py checks it
makes the loop's decisions)."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from fewbeam.episode import run_episode
from fewbeam.onboard import (
    OnboardSystem,
    kernels,
    new_state,
    onboard_model,
    onboard_update,
    update_belief,
)
from fewbeam.scenario import Scenario
from fewbeam.sonar import preset
from fewbeam.world import Obstacles, Pose


@pytest.fixture(scope="module", params=["single", "three"])
def scenario(request):
    return Scenario.build(preset(request.param))


def pings_approaching(sc, n=40, seed=0):
    """Pings of a vehicle driving straight at an obstacle 60 m ahead."""
    obstacles = Obstacles([60.0], [sc.world.start.y_m], 2.0, sc.target_strength_db)
    rng = np.random.default_rng(seed)
    step = sc.vehicle.surge_m_s * sc.sonar.ping_interval_s
    return [sc.simulator.ping(Pose(k * step, sc.world.start.y_m, 0.0), obstacles, rng).intensity
            for k in range(n)]


def test_the_step_turns_away_from_an_obstacle_ahead_and_reset_forgets(scenario):
    onboard = OnboardSystem(scenario, scenario.policy("auto"))
    actions = [onboard.step(ping, 0.0) for ping in pings_approaching(scenario)]
    assert actions[0] == 0 and any(a != 0 for a in actions)
    assert onboard.yaw_rate_command_rad_s is not None
    assert np.all((onboard.belief > 0.0) & (onboard.belief < 1.0))
    # (cells the echo straddles share it: explaining away gives each part of the evidence)
    assert onboard.belief.max() > 0.5
    cov = onboard.coverage()            # the obstacle's body behind its face
    assert np.all(cov >= onboard.belief) and np.all(cov <= 1.0)
    assert (cov > 0.5).sum() > (onboard.belief > 0.5).sum()
    onboard.reset()
    np.testing.assert_array_equal(onboard.belief, scenario.initial_belief())
    assert onboard.yaw_rate_command_rad_s is None


def test_a_read_only_or_other_typed_ping_is_taken_and_a_misshapen_one_refused(scenario):
    """A driver's buffer may be read-only or float32: the step copies it (same actions, same
    beliefs as a float64 copy); a ping of another shape is an error that says which."""
    pings = pings_approaching(scenario, n=12)
    plain, other = (OnboardSystem(scenario, scenario.policy("auto")) for _ in range(2))
    for ping in pings:
        frozen = ping.astype(np.float32).astype(float)
        frozen.setflags(write=False)
        assert plain.step(frozen.copy(), 0.0) == other.step(frozen, 0.0)
        np.testing.assert_array_equal(plain.belief, other.belief)
    assert plain.belief.max() > 0.5
    plain.update(pings[0].astype(np.float32).astype(float))
    other.update(pings[0].astype(np.float32))
    np.testing.assert_array_equal(plain.belief, other.belief)
    for bad in (pings[0][0], pings[0][:, :10], pings[0][None]):
        with pytest.raises(ValueError, match=r"this sonar's pings are \(\d+, \d+\)"):
            plain.step(bad, 0.0)


def test_policies_without_sonar_have_no_onboard_step(scenario):
    for name in ("oracle", "never-avoid"):
        with pytest.raises(ValueError, match="uses no sonar"):
            OnboardSystem(scenario, scenario.policy(name))


def test_each_onboard_system_has_a_state_of_its_own(scenario):
    policy = scenario.policy("auto")
    first, second = OnboardSystem(scenario, policy), OnboardSystem(scenario, policy)
    pings = pings_approaching(scenario, n=20)
    for ping in pings:
        first.step(ping, 0.0)
    np.testing.assert_array_equal(second.belief, scenario.initial_belief())
    held = first.belief.copy()
    run_episode(scenario, policy, scenario.obstacles(0), np.random.default_rng(0),
                np.random.default_rng(1))             # the loop has its own state too
    second.step(pings[0], 0.0)
    np.testing.assert_array_equal(first.belief, held)


@numba.njit
def _update_through(belief, predicted, llr, scratch, llr_scratch, level, motion, layout, limit,
                    intensity, predict, measure, explain):
    update_belief(belief, predicted, llr, scratch, llr_scratch, level, motion, layout, limit,
                  intensity, predict, measure, explain)


def test_the_update_through_kernels_is_the_update(scenario):
    """The episode loop and the jitclass call the predict and the LLR's two halves through
    their addresses (onboard.kernels); onboard_update calls them directly.  Same beliefs, bit
    for bit, ping after ping, turning (a predict) or not."""
    policy = scenario.policy("auto")
    model, direct, through = (onboard_model(scenario, policy), new_state(scenario, policy),
                              new_state(scenario, policy))
    pings = pings_approaching(scenario, n=12)
    predict, measure, explain = kernels(model, through, pings[0])
    for k, ping in enumerate(pings):
        level = -1 if k == 0 else k % model.motion.rotation.shape[0]
        direct.level[0] = level
        onboard_update(model, direct, ping)
        _update_through(through.belief, through.predicted, through.llr, through.scratch,
                        through.llr_scratch, level, model.motion, model.llr,
                        model.log_odds_limit, ping, predict, measure, explain)
        np.testing.assert_array_equal(through.belief, direct.belief)
    assert direct.belief.max() > 0.5            # (an obstacle was seen: the test has teeth)
