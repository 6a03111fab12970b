"""The beam-matched polar grid: sectors from cut-offs, cell geometry, point location."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fewbeam.mapping import PolarGrid, grid_for_sonar, sectors_from_cutoffs
from fewbeam.sonar import preset, simulator
from fewbeam.world import Environment


def test_three_beam_grid_has_three_sectors_in_azimuth_order():
    env = Environment()
    grid = grid_for_sonar(preset("three"), env, target_strength_db=-30.0, design_range_m=50.0)
    assert grid.n_sectors == 3
    centres = grid.sector_centres_rad
    assert centres[0] < 0.0 < centres[2] and abs(centres[1]) < 1e-12
    sim = simulator(preset("three"), env)
    assert grid.cell_length_m == pytest.approx(sim.resolution_m)
    assert grid.max_range_m >= preset("three").max_range_m


def test_a_beam_masked_at_the_design_range_keeps_its_footprint_as_its_sector():
    # 10 m above the seafloor the conical side beams of `three` cannot detect the design
    # target at 50 m (the seafloor masks them), but do nearer: they keep a sector each,
    # their 5-dB footprint (5°-25°) split in the middle of its overlap with the centre
    # beam's cut-off interval.
    env = Environment(altitude_m=10.0)
    sim = simulator(preset("three"), env)
    cut = sim.cutoff_angles(-30.0, 50.0)
    assert np.isnan(cut[0]).all() and np.isnan(cut[2]).all() and np.isfinite(cut[1]).all()
    assert np.isfinite(sim.cutoff_angles(-30.0, 30.0)).all()          # heard nearer
    grid = grid_for_sonar(preset("three"), env, target_strength_db=-30.0, design_range_m=50.0)
    edges = np.degrees(grid.sector_edges_rad)
    centre_high = math.degrees(cut[1, 1])
    middle = 0.5 * (5.0 + centre_high)
    np.testing.assert_allclose(edges, [[-25.0, -middle], [-middle, middle], [middle, 25.0]],
                               atol=1e-9)


def test_a_grid_needs_one_beam_that_detects_at_the_design_range():
    with pytest.raises(ValueError, match="no beam can detect"):
        grid_for_sonar(preset("three"), Environment(), target_strength_db=-80.0,
                       design_range_m=50.0)


def test_single_beam_grid_is_one_sector_and_cell_multiple_scales_rings():
    env = Environment()
    one = grid_for_sonar(preset("single"), env, target_strength_db=-30.0, design_range_m=50.0)
    two = grid_for_sonar(preset("single"), env, target_strength_db=-30.0, design_range_m=50.0,
                         cell_multiple=2)
    assert one.n_sectors == 1
    assert two.cell_length_m == pytest.approx(2 * one.cell_length_m)
    assert two.n_rings == math.ceil(one.n_rings / 2) or two.n_rings == one.n_rings // 2 + 1


def test_overlapping_cutoffs_are_split_in_the_middle_and_gaps_stay_gaps():
    sectors = sectors_from_cutoffs(np.radians([[-30, -10], [-12, 12], [20, 40]]))
    deg = np.degrees(sectors)
    np.testing.assert_allclose(deg, [[-30, -11], [-11, 12], [20, 40]])
    with pytest.raises(ValueError, match="no beam"):
        sectors_from_cutoffs(np.full((2, 2), np.nan))


def test_cell_areas_tile_the_sectors():
    grid = PolarGrid(np.radians([[-20, -5], [-5, 5], [5, 20]]), 0.5, 200)
    total = grid.cell_areas_m2().sum()
    assert total == pytest.approx(0.5 * math.radians(40) * 100.0 ** 2)


def test_locate_puts_points_in_their_cells_and_outside_points_nowhere():
    grid = PolarGrid(np.radians([[-20, -5], [-5, 5], [10, 20]]), 1.0, 50)
    sector, ring = grid.locate([10.5, 10.5, 10.5, 60.0, 3.2], np.radians([0, 15, 7, 0, -19]))
    assert sector.tolist() == [1, 2, -1, -1, 0]
    assert ring.tolist() == [10, 10, -1, -1, 3]


@pytest.mark.parametrize("edges, message", [
    ([[0.1, 0.0]], "high > low"),
    ([[-0.2, 0.1], [0.0, 0.3]], "overlap"),
])
def test_bad_sectors_are_refused(edges, message):
    with pytest.raises(ValueError, match=message):
        PolarGrid(np.array(edges), 1.0, 10)


def test_prior_must_be_a_probability():
    with pytest.raises(ValueError, match="prior"):
        PolarGrid(np.radians([[-5, 5]]), 1.0, 10, prior=1.0)
