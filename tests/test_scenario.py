"""Scenarios: what they build once, and what they share with each other."""

from __future__ import annotations

import numpy as np

from fewbeam.scenario import Scenario, clear_shared_tables
from fewbeam.sonar import preset
from fewbeam.vehicle import VehicleConfig
from fewbeam.world import WorldConfig


def test_scenarios_share_motion_tables_only_where_their_inputs_agree():
    clear_shared_tables()
    base = Scenario.build(preset("three"))
    denser = Scenario.build(preset("three"), world=WorldConfig(n_obstacles=20))
    assert denser.trajectories is base.trajectories            # the world does not enter
    assert denser.translation is base.translation
    faster = Scenario.build(preset("three"), vehicle=VehicleConfig(surge_m_s=3.0))
    assert faster.trajectories is not base.trajectories
    other_seed = Scenario.build(preset("three"), seed=1)
    assert other_seed.trajectories is not base.trajectories
    clear_shared_tables()
    fresh = Scenario.build(preset("three"), world=WorldConfig(n_obstacles=20))
    assert fresh.trajectories is not base.trajectories
    np.testing.assert_array_equal(fresh.trajectories.q, base.trajectories.q)
    assert (fresh.translation != base.translation).nnz == 0
    assert not base.trajectories.q.flags.writeable              # shared: read-only


def test_sonars_of_other_beams_share_the_sampled_paths_and_get_their_own_occupancies():
    from fewbeam.avoidance import AvoidanceConfig, TrajectoryTable

    clear_shared_tables()
    three = Scenario.build(preset("three"))
    fan = Scenario.build(preset("three-fan"))
    assert fan.trajectories is not three.trajectories          # another grid: its own q
    assert fan.trajectories.reach_m is three.trajectories.reach_m   # one draw of the paths
    assert fan.trajectories.q.shape[-1] == fan.grid.size
    # the shared draw gives the table a scenario of its own would have drawn
    v, a = VehicleConfig(), AvoidanceConfig()
    alone = TrajectoryTable.build(
        fan.grid, a, surge_m_s=v.surge_m_s, surge_std_m_s=v.assumed_surge_std_m_s,
        max_turn_rate_rad_s=v.max_turn_rate_rad_s,
        yaw_rate_std_rad_s=v.assumed_yaw_rate_std_rad_s,
        disc_radius_m=v.radius_m + a.safety_margin_m, reaction_s=fan.sonar.ping_interval_s,
        rng=np.random.default_rng(np.random.SeedSequence([0, 0x7A11])))
    assert alone.commit_s == fan.trajectories.commit_s
    for name in ("q", "weighted_q", "outside_area_m2", "progress_m", "reach_m"):
        np.testing.assert_array_equal(getattr(alone, name), getattr(fan.trajectories, name))
