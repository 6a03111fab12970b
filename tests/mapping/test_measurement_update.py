"""Measurement model and Bayes update: invariants and consistency with the simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fewbeam.mapping import (
    LOG_ODDS_LIMIT,
    MeasurementModel,
    bayes_update,
    grid_for_sonar,
)
from fewbeam.sonar import preset, simulator
from fewbeam.world import Environment, Obstacles, Pose

ORIGIN = Pose(0.0, 0.0, 0.0)
TS = -30.0


def model(name, env=None):
    env = env or Environment()
    grid = grid_for_sonar(preset(name), env, target_strength_db=TS, design_range_m=50.0)
    return grid, simulator(preset(name), env), MeasurementModel(
        grid, simulator(preset(name), env), target_strength_db=TS)


def obstacle_at(range_m, bearing_deg, radius_m=0.5):
    b = math.radians(bearing_deg)
    return Obstacles([range_m * math.cos(b)], [range_m * math.sin(b)], radius_m, TS)


def run_pings(sim, mm, grid, obstacles, n, seed=0):
    rng = np.random.default_rng(seed)
    belief = grid.initial_belief()
    for _ in range(n):
        ping = sim.ping(ORIGIN, obstacles, rng)
        belief = bayes_update(belief, mm.log_likelihood_ratio(ping.level_db))
    return belief


@pytest.mark.parametrize("name", ["single", "three"])
def test_repeated_pings_drive_the_obstacle_cell_up_and_empty_cells_down(name):
    grid, sim, mm = model(name)
    obstacles = obstacle_at(40.0, 0.0)
    belief = run_pings(sim, mm, grid, obstacles, 20)
    sector, ring = grid.locate(40.0 - 0.5, 0.0)
    # the cell of the echo's front, or its neighbour (the echo straddles two bins)
    assert belief[sector, ring - 1:ring + 2].max() > 0.99
    others = np.ones(grid.shape, bool)
    others[:, max(ring - 2, 0):ring + 3] = False
    others &= mm.informative[None, :]
    assert np.all(belief[others] < grid.prior_cells[others])    # each below its own prior


@pytest.mark.parametrize("name", ["single", "three"])
def test_empty_pings_drive_cells_toward_zero_but_never_to_zero(name):
    grid, sim, mm = model(name)
    belief = run_pings(sim, mm, grid, Obstacles.none(), 60)
    observed = belief[:, mm.informative]
    assert np.median(observed) < 1e-3
    assert np.all(belief > 0.0) and np.all(belief < 1.0)
    unobserved = belief[:, ~mm.informative]
    np.testing.assert_allclose(unobserved, grid.prior_cells[:, ~mm.informative])  # blanking:
    # no evidence, each cell's prior stays


@pytest.mark.parametrize("level_db", [-200.0, 200.0, 0.0])
def test_extreme_levels_keep_probabilities_finite_and_inside_the_unit_interval(level_db):
    grid, sim, mm = model("three")
    ping = np.full(sim.background.shape, level_db)
    llr = mm.log_likelihood_ratio(ping)
    assert np.all(np.isfinite(llr))
    belief = grid.initial_belief()
    for _ in range(200):
        belief = bayes_update(belief, llr)
    assert np.all(np.isfinite(belief))
    assert np.all((belief > 0.0) & (belief < 1.0))
    lo = 1.0 / (1.0 + math.exp(LOG_ODDS_LIMIT))
    assert np.all(belief >= lo * 0.999) and np.all(belief <= 1.0 - lo * 0.999)


def test_mixed_extreme_ping_is_finite():
    grid, sim, mm = model("three")
    rng = np.random.default_rng(5)
    ping = rng.choice([-200.0, 200.0], size=sim.background.shape)
    assert np.all(np.isfinite(mm.log_likelihood_ratio(ping)))


def test_wrong_ping_shape_is_refused():
    grid, sim, mm = model("three")
    with pytest.raises(ValueError, match="does not match"):
        mm.log_likelihood_ratio(np.zeros((1, 10)))


@pytest.mark.parametrize("name, bearing_deg, range_m", [
    ("single", 0.0, 35.0), ("single", 3.0, 60.0),
    ("three", 0.0, 45.0), ("three", 15.0, 40.0), ("three", -15.0, 55.0),
])
def test_obstacle_cell_is_the_most_probable_of_its_ring(name, bearing_deg, range_m):
    grid, sim, mm = model(name)
    obstacles = obstacle_at(range_m, bearing_deg)
    belief = run_pings(sim, mm, grid, obstacles, 30, seed=2)
    sector, ring = grid.locate(range_m - 0.5, math.radians(bearing_deg))
    assert sector >= 0
    # the ring holding the echo's front, or its neighbour by straddling
    best_ring = int(np.argmax(belief.max(axis=0)))
    assert abs(best_ring - ring) <= 1
    assert int(np.argmax(belief[:, best_ring])) == sector


@pytest.mark.parametrize("bearing_deg", [15.0, -15.0])
def test_side_obstacle_is_located_in_the_correct_side_sector(bearing_deg):
    grid, sim, mm = model("three")
    belief = run_pings(sim, mm, grid, obstacle_at(40.0, bearing_deg), 30, seed=4)
    j, _ = np.unravel_index(np.argmax(belief), belief.shape)
    centre = grid.sector_centres_rad[j]
    assert math.copysign(1.0, centre) == math.copysign(1.0, bearing_deg)
    assert abs(centre) > math.radians(8.0)


def test_vehicle_uses_its_estimated_environment():
    """The model's background is the estimate's, not the truth's."""
    truth = Environment(altitude_m=25.0)
    belief_env = Environment(altitude_m=8.0)
    grid = grid_for_sonar(preset("three"), belief_env, target_strength_db=TS, design_range_m=50.0)
    mm = MeasurementModel(grid, simulator(preset("three"), belief_env), target_strength_db=TS)
    np.testing.assert_array_equal(mm.estimate.background,
                                  simulator(preset("three"), belief_env).background)
    assert not np.array_equal(mm.estimate.background, simulator(preset("three"), truth).background)


def mirrored_beams(sonar) -> list[int]:
    """For each beam, the index of its mirror image about the bow (same widths, −azimuth)."""
    beams = sonar.beams
    return [next(j for j, c in enumerate(beams)
                 if math.isclose(c.azimuth_rad, -b.azimuth_rad, abs_tol=1e-12)
                 and math.isclose(c.horizontal_width_rad, b.horizontal_width_rad))
            for b in beams]


@pytest.mark.parametrize("name", ["single", "three", "three-fan"])
def test_the_measurement_model_of_a_symmetric_sonar_is_its_own_mirror_image(name):
    """Every preset is symmetric about the bow, so each cell's hypothesis (its quadrature
    points' SNR in every beam) must equal its mirror cell's in the mirror beam, guards
    included: a model that is not favours one side."""
    grid, sim, mm = model(name)
    n_sectors, n_p, n_u = mm.quadrature_shape
    n_beams = len(sim.sonar.beams)
    g = mm.g.reshape(n_sectors, n_p, n_u, n_beams, -1, grid.n_rings)
    sector = [grid.n_sectors - 1 - s for s in range(grid.n_sectors)]
    n_guards = n_sectors - grid.n_sectors
    sector += [grid.n_sectors + n_guards - 1 - k for k in range(n_guards)]
    beam = mirrored_beams(sim.sonar)
    for s in range(n_sectors):
        mirror = g[sector[s]][:, :, beam]
        if s < grid.n_sectors:          # a mapped sector's bearing points run across it
            mirror = mirror[::-1]       # (a guard's from its fan edge outward)
        np.testing.assert_allclose(g[s], mirror, rtol=1e-12, atol=0.0)
    derived = mm.variant(obstacle_density_per_m2=0.002)     # each guard ring's own prior
    assert np.ptp(derived.guard_log_odds) > 1.0
    np.testing.assert_array_equal(derived.guard_log_odds, derived.guard_log_odds[::-1])


@pytest.mark.parametrize("name", ["three", "three-fan"])
@pytest.mark.parametrize("bearing_deg", [24.0, 26.0, 29.0])
def test_a_mirrored_ping_gives_the_mirrored_evidence(name, bearing_deg):
    """An obstacle at 20 m near the fan's edge, inside or just outside it, where a side
    sector and a guard compete for its echo: the LLR of the mirror image of a ping (beams
    exchanged) is the mirror image of its LLR, compiled kernel and NumPy reference alike.
    (With the guards' points ordered from the starboard edge in both guards, five pings at
    these bearings gave LLRs 51 nats apart.)"""
    grid, sim, mm = model(name)
    b = math.radians(bearing_deg)
    obstacles = Obstacles([20.0 * math.cos(b)], [20.0 * math.sin(b)], 1.0, TS)
    beam = mirrored_beams(sim.sonar)
    rng = np.random.default_rng(3)
    for _ in range(5):
        intensity = sim.ping(ORIGIN, obstacles, rng).intensity
        for llr in (mm.llr_from_intensity, mm.llr_reference):
            direct = llr(intensity)
            mirrored = llr(intensity[beam])[::-1]
            assert np.abs(direct).max() > 5.0            # the ping says something
            np.testing.assert_allclose(mirrored, direct, atol=1e-3)
