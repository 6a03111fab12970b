"""Episodes: decisions, baselines and determinism on the paper's scenario."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fewbeam.design.spec import load_design
from fewbeam.episode import (
    _cores,
    _inputs,
    _LLRHelper,
    _other_llr_kinds,
    _warm_up_scenario,
    run_episode,
)
from fewbeam.mapping.llr import llr_kernel
from fewbeam.scenario import Scenario
from fewbeam.sonar import load_sonar, preset
from fewbeam.world import Obstacles, WorldConfig


@pytest.fixture(scope="module")
def scenarios():
    return {name: Scenario.build(preset(name)) for name in ("single", "three")}


def one_obstacle(sc, x, y, radius=2.0):
    return Obstacles([x], [y], radius, sc.target_strength_db)


def run(sc, policy, obstacles, seed=0, **kw):
    return run_episode(sc, sc.policy(policy), obstacles, np.random.default_rng([seed, 1]),
                       np.random.default_rng([seed, 2]), **kw)


@pytest.mark.parametrize("name", ["single", "three"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_obstacle_dead_ahead_at_70_m_is_avoided(scenarios, name, seed):
    sc = scenarios[name]
    obstacles = one_obstacle(sc, 70.0, sc.world.start.y_m)
    assert run(sc, "never-avoid", obstacles).outcome == "collision"
    result = run(sc, "auto", obstacles, seed)
    assert result.outcome == "goal"
    assert result.interventions > 0
    assert result.closest_approach_m > 0.0
    assert np.isfinite(result.first_detection_range_m[0])


@pytest.mark.parametrize("name", ["single", "three"])
def test_obstacle_well_off_the_path_causes_no_intervention(scenarios, name):
    sc = scenarios[name]
    obstacles = one_obstacle(sc, 75.0, sc.world.start.y_m + 30.0)
    result = run(sc, "auto", obstacles)
    assert result.outcome == "goal"
    assert result.interventions == 0


def test_oracle_never_collides_on_feasible_maps(scenarios):
    sc = scenarios["single"]
    oracle = sc.policy("oracle")
    for m in range(60):
        obstacles = sc.obstacles(m)
        result = run_episode(sc, oracle, obstacles, np.random.default_rng(m),
                             np.random.default_rng(m + 1))
        assert result.outcome == "goal", m


def test_never_avoid_collides_exactly_when_an_obstacle_is_on_the_straight_path(scenarios):
    sc = scenarios["single"]
    never = sc.policy("never-avoid")
    contact = sc.vehicle.radius_m
    for m in range(60):
        obstacles = sc.obstacles(m)
        on_path = np.abs(obstacles.y_m - sc.world.start.y_m) < obstacles.radius_m + contact
        result = run_episode(sc, never, obstacles, np.random.default_rng(m),
                             np.random.default_rng(m))
        assert result.collided == bool(on_path.any()), m


def test_same_map_seed_gives_the_same_obstacles_for_every_sonar(scenarios):
    a = scenarios["single"].obstacles(123)
    b = scenarios["three"].obstacles(123)
    np.testing.assert_array_equal(a.x_m, b.x_m)
    np.testing.assert_array_equal(a.y_m, b.y_m)
    np.testing.assert_array_equal(a.target_strength_db, b.target_strength_db)


@pytest.mark.parametrize("name", ["single", "three"])
def test_same_seeds_give_the_same_episode(scenarios, name):
    sc = scenarios[name]
    obstacles = sc.obstacles(5)
    a = run(sc, "auto", obstacles, 9, record=True)
    b = run(sc, "auto", obstacles, 9, record=True)
    assert (a.outcome, a.time_s, a.path_length_m, a.interventions) == \
           (b.outcome, b.time_s, b.path_length_m, b.interventions)
    assert a.history["action"] == b.history["action"]
    np.testing.assert_array_equal(np.array(a.history["pose"]), np.array(b.history["pose"]))


def test_records_are_consistent(scenarios):
    sc = scenarios["three"]
    result = run(sc, "auto", sc.obstacles(2), record=True)
    assert result.outcome in ("goal", "collision", "left_area", "timeout")
    assert result.pings == len(result.history["pose"])
    assert result.time_s == pytest.approx(result.pings * sc.sonar.ping_interval_s)
    assert result.path_length_m == pytest.approx(result.time_s * sc.vehicle.surge_m_s, rel=1e-9)
    for belief in result.history["belief"]:
        assert np.all((belief > 0.0) & (belief < 1.0))


def test_empty_world_has_no_false_alarms():
    for name in ("single", "three"):
        sc = Scenario.build(preset(name), world=WorldConfig(n_obstacles=0))
        for m in range(3):
            result = run(sc, "auto", sc.obstacles(m), m)
            assert result.outcome == "goal" and result.interventions == 0


def test_unknown_policy_is_refused(scenarios):
    with pytest.raises(ValueError, match="expected-loss"):
        scenarios["three"].policy("brave")


def test_time_limit_is_a_multiple_of_transit_time(scenarios):
    sc = scenarios["single"]
    assert sc.time_limit_s == pytest.approx(3.0 * 100.0 / sc.vehicle.surge_m_s)
    assert math.isfinite(sc.time_limit_s)


def test_the_warm_up_helpers_compile_or_load_the_llr_halves_in_processes_of_their_own():
    """The helper processes that ``warm_up`` starts on a first run, one per half of the LLR:
    they must import fewbeam from where this process did, and end cleanly (here they load
    the kernels the session compiled)."""
    helper = _LLRHelper()
    helper.start()
    processes = list(helper._processes)
    if _cores() < 2:
        assert processes == []
        return
    assert len(processes) == 2
    helper.start()                      # started once only
    assert helper._processes == processes
    helper.wait()
    assert [p.returncode for p in processes] == [0, 0]
    helper.start()                      # after wait nothing starts them again
    assert helper._processes == processes


def test_a_warm_up_helper_that_was_waited_for_never_starts():
    helper = _LLRHelper()
    helper.wait()
    helper.start()
    assert helper._processes == []


def test_a_killed_warm_up_helper_ends_at_once():
    helper = _LLRHelper()
    helper.start()
    processes = list(helper._processes)
    if not processes:                   # one core: no helper
        return
    helper.wait(kill=True)
    assert all(p.returncode is not None and p.returncode != 0 for p in processes)


def test_warm_up_compiles_beside_its_helper_only_the_llr_kinds_the_default_one_is_not():
    """``warm_up(also=…)`` compiles one kernel per LLR kind its extra scenarios need beyond
    the warm-up scenario's (whose two halves the helpers compile): a design space's 4- and
    5-beam layouts share the blocked kind of the cell stage, its 1- and 3-beam ones and the
    presets the fused one, and all share the joint explanation."""
    spec = load_design({"name": "kinds", "space": {
        "beams": [1, 5], "azimuth_deg": [3.0, 45.0], "horizontal_width_deg": 5.0,
        "vertical_width_deg": 5.0}})
    pairs = {1: {}, 3: {"pair1_azimuth_deg": 24.0},
             4: {"pair1_azimuth_deg": 17.0, "pair2_azimuth_deg": 31.0},
             5: {"pair1_azimuth_deg": 17.0, "pair2_azimuth_deg": 31.0}}
    designed = {n: Scenario.build(load_sonar(spec.layout({"beams": n, **p})),
                                  world=WorldConfig(n_obstacles=0)) for n, p in pairs.items()}
    default = _warm_up_scenario()
    own = _inputs(default, default.policy("auto"))[-1][-2:]

    def kind(sc):
        return llr_kernel(_inputs(sc, sc.policy("auto"))[2].llr)

    assert kind(designed[4]) is kind(designed[5]) is not own[0].dispatcher   # (the premise)
    assert kind(designed[1]) is kind(designed[3]) is own[0].dispatcher
    also = [designed[1], Scenario.build(preset("three")), designed[4], designed[3], designed[5]]
    assert [k.dispatcher for k in _other_llr_kinds(also, own)] == [kind(designed[4])]
    assert _other_llr_kinds([designed[3], Scenario.build(preset("three-fan"))], own) == []
