"""Avoidance: trajectory occupancy invariants and the decision rules on synthetic beliefs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fewbeam.avoidance import (
    AvoidanceConfig,
    ExpectedLossPolicy,
    TrajectoryOccupancy,
    commitment_time_s,
    contact_weight,
    heading_error,
    nominal_path,
    return_time_s,
    sample_paths,
    sample_reach,
    steering_yaw_rate,
    unavoidable_range_m,
)
from fewbeam.mapping import PolarGrid
from fewbeam.scenario import Scenario
from fewbeam.sonar import preset
from fewbeam.world import Pose

GRID = PolarGrid(np.radians([[-30, -10], [-10, 10], [10, 30]]), 0.5, 100)


def paths(turn, error=None, samples=64):
    return sample_paths(surge_m_s=2.5, surge_std_m_s=0.1, turn_rate_rad_s=turn,
                        yaw_rate_std_rad_s=0.01, heading_error_rad=error,
                        steering_gain_per_s=0.5, max_turn_rate_rad_s=0.15, horizon_s=8.0,
                        step_s=0.1, samples=samples, rng=np.random.default_rng(0))


def test_nominal_path_is_an_exact_arc():
    x, y, h = nominal_path(2.0, 0.1, np.array([5.0]))
    radius = 20.0
    assert x[0] == pytest.approx(radius * math.sin(0.5))
    assert y[0] == pytest.approx(radius * (1 - math.cos(0.5)))
    assert h[0] == pytest.approx(0.5)
    x0, y0, _ = nominal_path(2.0, 0.0, np.array([5.0]))
    assert (x0[0], y0[0]) == (10.0, 0.0)


@pytest.mark.parametrize("model", ["entry", "hit-fraction"])
@pytest.mark.parametrize("turn", [0.0, 0.15, -0.15])
def test_occupancy_is_a_probability_and_follows_the_turn(model, turn):
    occ = TrajectoryOccupancy.from_paths(GRID, *paths(turn), disc_radius_m=1.5, surge_m_s=2.5,
                                         horizon_s=8.0, model=model, obstacle_radius_m=2.0)
    assert np.all((occ.q >= 0.0) & (occ.q <= 1.0))
    assert occ.outside_area_m2 >= 0.0
    side = {0.0: 1, 0.15: 2, -0.15: 0}[turn]    # a port turn sweeps the port (+) sector
    far = GRID.ring_centres_m > 12.0
    assert occ.q[side, far].sum() == pytest.approx(occ.q[:, far].sum(axis=1).max())


def test_straight_path_enters_the_centre_cells_ahead_with_certainty():
    occ = TrajectoryOccupancy.from_paths(GRID, *paths(0.0), disc_radius_m=1.5, surge_m_s=2.5,
                                         horizon_s=8.0)
    ahead = (GRID.ring_centres_m > 1.0) & (GRID.ring_centres_m < 18.0)
    assert np.all(occ.q[1, ahead] == 1.0)
    assert np.all(occ.q[1, GRID.ring_centres_m > 23.0] == 0.0)


def test_hit_fraction_counts_wide_cells_partly():
    entry = TrajectoryOccupancy.from_paths(GRID, *paths(0.0), disc_radius_m=1.5, surge_m_s=2.5,
                                           horizon_s=8.0)
    frac = TrajectoryOccupancy.from_paths(GRID, *paths(0.0), disc_radius_m=1.5, surge_m_s=2.5,
                                          horizon_s=8.0, model="hit-fraction",
                                          obstacle_radius_m=2.0)
    far = (GRID.ring_centres_m > 14.0) & (GRID.ring_centres_m < 18.0)
    # the centre sector is 20° wide: at 15 m it is 5.2 m across, the band 7 m
    assert np.all(frac.q[1, far] > 0.9)
    # side-sector cells are touched (entry) but only a sliver is swept
    assert np.all(frac.q[[0, 2]][:, far] < 0.5 * np.maximum(entry.q[[0, 2]][:, far], 1e-9) + 0.5)


def test_contact_weight_is_one_until_the_commitment_time_then_decays():
    t = np.array([0.1, 2.0, 4.0, 5.0, 7.0])
    np.testing.assert_array_equal(contact_weight(t, 4.0, math.inf), 1.0)
    np.testing.assert_array_equal(contact_weight(t, 4.0, 0.0), [1, 1, 1, 0, 0])
    np.testing.assert_allclose(contact_weight(t, 4.0, 2.0),
                               [1, 1, 1, math.exp(-0.5), math.exp(-1.5)], rtol=1e-15)


def test_a_full_rate_turn_from_the_unavoidable_range_just_clears_the_obstacle():
    # a turn of radius R from the origin (heading +x) runs on the circle about (0, R); an
    # obstacle dead ahead at d_u is clearance + R from its centre
    surge, rate, clearance = 2.57, 0.15, 3.5
    d = unavoidable_range_m(clearance_m=clearance, surge_m_s=surge, max_turn_rate_rad_s=rate)
    radius = surge / rate
    assert math.hypot(d, radius) - radius == pytest.approx(clearance, rel=1e-12)
    config = AvoidanceConfig()
    t = commitment_time_s(config, surge_m_s=surge, max_turn_rate_rad_s=rate,
                          disc_radius_m=clearance - config.assumed_obstacle_radius_m,
                          reaction_s=0.5)
    assert t == pytest.approx(0.5 + d / surge, rel=1e-12)


@pytest.mark.parametrize("model", ["entry", "hit-fraction"])
def test_weighted_occupancy_discounts_only_contacts_after_the_commitment_time(model):
    kw = dict(disc_radius_m=1.5, surge_m_s=2.5, horizon_s=8.0, model=model,
              obstacle_radius_m=2.0, commit_s=3.0)
    full = TrajectoryOccupancy.from_paths(GRID, *paths(0.0), **kw, decay_s=math.inf)
    occ = TrajectoryOccupancy.from_paths(GRID, *paths(0.0), **kw, decay_s=2.0)
    np.testing.assert_array_equal(full.weighted_q, full.q)       # no discount: the paper's q
    np.testing.assert_array_equal(occ.q, full.q)
    assert occ.outside_area_m2 == full.outside_area_m2
    assert np.all((occ.weighted_q >= 0.0) & (occ.weighted_q <= occ.q + 1e-15))
    near = GRID.ring_centres_m < 2.5 * 3.0 * 0.8                 # reached well before 3 s
    np.testing.assert_allclose(occ.weighted_q[:, near], occ.q[:, near], rtol=1e-12)
    if model == "entry":
        # the swept disc is a lateral segment through the vehicle, so every path enters the
        # centre cells straight ahead (q = 1) when the vehicle reaches their inner edge,
        # r₁/V after the start, within a step (0.1 s) and the surge spread (4 %)
        ring = np.flatnonzero((GRID.ring_centres_m > 12.0) & (GRID.ring_centres_m < 17.0))
        t = (GRID.ring_centres_m[ring] - 0.25) / 2.5
        assert np.all(occ.q[1, ring] == 1.0)
        np.testing.assert_allclose(occ.weighted_q[1, ring], np.exp(-(t - 3.0) / 2.0), rtol=0.05)
    else:
        # the centre cells ahead are swept nearly whole (capped at 1) while the vehicle crosses
        # them, r₁/V to r₂/V after the start: the discount is the weight over that crossing,
        # not lost in the cap
        ring = np.flatnonzero((GRID.ring_centres_m > 12.0) & (GRID.ring_centres_m < 17.0))
        t = GRID.ring_centres_m[ring] / 2.5
        assert np.all(occ.q[1, ring] > 0.9)
        np.testing.assert_allclose(occ.weighted_q[1, ring] / occ.q[1, ring],
                                   np.exp(-(t - 3.0) / 2.0), rtol=0.05)


def test_the_expected_loss_rule_reads_the_weighted_occupancy():
    sc = Scenario.build(preset("three"))
    c = sc.policy("auto").constants()
    np.testing.assert_array_equal(c.q_by_error, sc.trajectories.weighted_q.transpose(1, 0, 2))
    assert np.any(sc.trajectories.weighted_q < sc.trajectories.q)
    assert sc.trajectories.commit_s == pytest.approx(4.97, abs=0.01)   # 0.5 s + 11.5 m / 5 kn
    # the paper's sum: every contact within the horizon counts fully
    paper = Scenario.build(preset("three"), avoidance=AvoidanceConfig(contact_decay_s=math.inf))
    np.testing.assert_array_equal(paper.trajectories.weighted_q, paper.trajectories.q)
    single = Scenario.build(preset("single")).policy("auto")   # the reaction rule: unweighted
    zone = single.zone_occupancy > 0.0
    np.testing.assert_array_equal(single.zone_occupancy[zone], single.table.q[0][zone])
    assert np.any(single.table.weighted_q[0][zone] < single.table.q[0][zone])


def test_steering_returns_to_the_goal_heading():
    def steering_command(heading, gain, limit):
        return steering_yaw_rate(heading_error(heading), gain, limit)

    assert steering_command(0.0, 0.5, 0.15) == 0.0
    assert steering_command(1.0, 0.5, 0.15) == -0.15
    assert steering_command(-0.1, 0.5, 0.15) == pytest.approx(0.05)
    assert steering_command(2 * math.pi + 0.1, 0.5, 0.15) == pytest.approx(-0.05)
    x, y, h = paths(0.0, error=math.radians(40.0), samples=8)
    assert np.all(np.abs(h[:, -1] + math.radians(40.0)) < math.radians(12.0))


def test_reaction_threshold_is_the_papers_cost_ratio():
    cfg = AvoidanceConfig(collision_cost=500.0, false_alarm_cost=20.0,
                          correct_intervention_cost=5.0)
    assert cfg.reaction_threshold == pytest.approx(20.0 / 495.0)
    with pytest.raises(ValueError, match="straight"):
        AvoidanceConfig(actions=AvoidanceConfig().actions[1:])
    with pytest.raises(ValueError, match="occupancy_model"):
        AvoidanceConfig(occupancy_model="maybe")


@pytest.fixture(scope="module")
def three():
    return Scenario.build(preset("three"))


def clear_belief(sc):
    return np.full(sc.grid.shape, 1e-6)


def test_expected_loss_goes_straight_in_clear_water_and_dodges_to_the_clear_side(three):
    sc = three
    policy = sc.policy("expected-loss")
    pose = Pose(0.0, 50.0, 0.0)
    assert policy.decide(belief=clear_belief(sc), pose=pose, obstacles=None).name == "straight"
    belief = clear_belief(sc)
    ring = int(15.0 / sc.grid.cell_length_m)
    belief[1, ring] = 0.99                       # dead ahead
    belief[2, ring - 10:ring + 10] = 0.99        # and the port side blocked
    policy.reset()
    assert policy.decide(belief=belief, pose=pose, obstacles=None).name == "starboard"
    belief[2] = 1e-6
    belief[0, ring - 10:ring + 10] = 0.99        # now the starboard side blocked
    policy.reset()
    assert policy.decide(belief=belief, pose=pose, obstacles=None).name == "port"


def test_reach_holds_each_path_and_its_return_to_the_goal_heading():
    common = dict(surge_m_s=2.5, surge_std_m_s=0.0, yaw_rate_std_rad_s=0.0,
                  steering_gain_per_s=0.5, max_turn_rate_rad_s=0.15, horizon_s=8.0,
                  return_s=return_time_s(horizon_s=8.0, max_turn_rate_rad_s=0.15,
                                         steering_gain_per_s=0.5),
                  step_s=0.1, samples=4, rng=np.random.default_rng(0))
    headings = np.radians([-90.0, 0.0, 90.0])
    straight = sample_reach(turn_rate_rad_s=None, headings_rad=headings, **common)
    port = sample_reach(turn_rate_rad_s=0.15, headings_rad=headings, **common)
    assert straight.shape == port.shape == (3, 4, 3)
    assert np.all(straight[..., 0] <= 0.0) and np.all(straight[..., 1] >= 0.0)
    assert np.all(straight[..., 2] <= 0.0)
    np.testing.assert_allclose(straight[1], 0.0, atol=1e-9)   # on course: stays on the line
    # a port turn from the goal heading: 8 s at 0.15 rad/s, then the way back, all to port
    assert np.all(port[1, :, 0] > -1e-9) and np.all(port[1, :, 1] > 5.0)
    # heading 90° to port: steering back still gains ground to port, the turn more so
    assert np.all(port[2, :, 1] > straight[2, :, 1]) and np.all(straight[2, :, 1] > 10.0)
    # heading 90° to starboard mirrors heading 90° to port for the straight action
    np.testing.assert_allclose(straight[0, :, 0], -straight[2, :, 1], atol=1e-9)
    # the return is long enough to turn back from the largest heading error and settle
    assert common["return_s"] > (math.radians(120.0) + 0.15 * 8.0) / 0.15


def test_expected_loss_keeps_the_vehicle_in_the_area(three):
    """An obstacle dead ahead, both sides clear: near the port edge of the area the rule
    dodges to starboard, near the starboard edge to port; with the position unknown (NaN)
    the area is not weighed."""
    sc = three
    policy = sc.policy("expected-loss")
    belief = clear_belief(sc)
    belief[1, int(12.0 / sc.grid.cell_length_m)] = 0.99
    width = sc.world.width_m
    policy.reset()
    assert policy.decide(belief=belief, pose=Pose(50.0, width - 2.0, 0.0)).name == "starboard"
    policy.reset()
    assert policy.decide(belief=belief, pose=Pose(50.0, 2.0, 0.0)).name == "port"
    policy.reset()
    unknown = policy.decide(belief=belief, pose=Pose(50.0, math.nan, 0.0))
    policy.reset()
    middle = policy.decide(belief=belief, pose=Pose(50.0, width / 2, 0.0))
    assert unknown.name == middle.name != "straight"
    assert unknown.risk == middle.risk
    # a policy built without an area (width inf) weighs no edge, not even y = 0 or x = 0
    boundless = ExpectedLossPolicy(sc.avoidance, sc.trajectories, surge_m_s=sc.vehicle.surge_m_s)
    for pose in (Pose(0.0, 0.0, 0.0), Pose(50.0, width - 2.0, 0.0), Pose(50.0, 2.0, 0.0)):
        boundless.reset()
        assert boundless.decide(belief=belief, pose=pose).risk == middle.risk


def test_a_straight_action_that_never_steers_back_is_refused():
    with pytest.raises(ValueError, match="steering_gain_per_s"):
        AvoidanceConfig(steering_gain_per_s=0.0)


def test_single_beam_rule_intervenes_only_inside_the_unavoidable_zone(three):
    sc = Scenario.build(preset("single"))
    policy = sc.policy("single-beam-reaction")
    pose = Pose(0.0, 50.0, 0.0)
    belief = clear_belief(sc)
    far = int(45.0 / sc.grid.cell_length_m)
    belief[0, far] = 0.99
    assert not policy.decide(belief=belief, pose=pose, obstacles=None).intervened
    near = int((policy.unavoidable_range_m + 2.0) / sc.grid.cell_length_m)
    belief[0, near] = 0.99
    decision = policy.decide(belief=belief, pose=pose, obstacles=None)
    assert decision.intervened and decision.name == "starboard"
