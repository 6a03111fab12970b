"""The coverage marginal (docs/model.md §4.5): its body table against a Monte Carlo of
discs on the polar grid, and its invariants."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fewbeam.campaign.calibration import cell_distance_m
from fewbeam.mapping.coverage import body_extent_table, coverage, coverage_table
from fewbeam.mapping.grid import PolarGrid
from fewbeam.scenario import Scenario
from fewbeam.sonar import preset

RADIUS_M = 2.0


@pytest.fixture(scope="module")
def fan_grid():
    """three-fan's default grid: a 7.4° centre sector between two 27.7° sides."""
    return Scenario.build(preset("three-fan")).grid


def _body_monte_carlo(grid, sector, ring, depth, rng, n=60000):
    """P(ring + depth of ``sector`` meets a disc | the disc's nearest ring there is ``ring``),
    for discs of RADIUS_M with centres uniform around the cell: the reference of h."""
    r0 = grid.ring_centres_m[ring]
    low, high = grid.sector_edges_rad[sector]
    span = (high - low) * r0 / 2.0 + RADIUS_M + 1.0
    centre = 0.5 * (low + high)
    along = rng.uniform(r0 - RADIUS_M - 1.0, r0 + RADIUS_M + 1.0, n)
    across = rng.uniform(-span, span, n)
    x = along * math.cos(centre) - across * math.sin(centre)
    y = along * math.sin(centre) + across * math.cos(centre)
    rings = slice(ring - 2, ring + depth + 1)
    dist = cell_distance_m(np.hypot(x, y), np.arctan2(y, x), grid.ring_edges_m[ring - 2:
                                                                             ring + depth + 2],
                           grid.sector_edges_rad[sector:sector + 1])[:, 0]
    meets = dist <= RADIUS_M
    first = np.where(meets.any(axis=1), meets.argmax(axis=1), -1)
    faced = first == 2                                  # the nearest ring met is ``ring``
    assert rings.stop - rings.start == meets.shape[1]
    return float(meets[faced, 2 + depth].mean()), int(faced.sum())


# reference: the Monte Carlo above (60 000 discs, ~3 000 of them faced: ±0.027 binomial
# at 3σ where h ~ 0.5, ±0.01 where h > 0.95).  Measured on these fixed seeds, at 15, 25
# and 40 m and d = 1, 3, 5, 7, 9, 10, 11, strip approximation and Monte Carlo noise
# together differ by 0.025 at most, at d = 10-11 where h ~ 0.4-0.9.
@pytest.mark.parametrize("sector, range_m", [(1, 15.0), (1, 40.0), (2, 15.0), (2, 40.0)])
@pytest.mark.parametrize("depth", [1, 5, 9, 11])
def test_body_table_matches_a_monte_carlo_of_discs(fan_grid, sector, range_m, depth):
    ring = int(range_m / fan_grid.cell_length_m)
    table = body_extent_table(fan_grid, RADIUS_M)
    expected, faced = _body_monte_carlo(fan_grid, sector, ring, depth, np.random.default_rng(ring))
    assert faced > 1000
    assert table[depth, sector, ring + depth] == pytest.approx(expected, abs=0.04)


def test_body_table_is_one_at_the_face_and_reaches_no_farther_than_the_diameter(fan_grid):
    table = body_extent_table(fan_grid, RADIUS_M)
    assert table.shape == (math.ceil(2 * RADIUS_M / fan_grid.cell_length_m) + 1,) + fan_grid.shape
    assert np.all(table[0] == 1.0)
    assert np.all((table >= 0.0) & (table <= 1.0))
    assert np.all(np.diff(table, axis=0) <= 1e-12)          # farther behind: less likely
    # wider sectors (farther out) hold the whole disc more often
    assert np.all(np.diff(table[-2, 2, 20:]) >= -1e-12)
    assert body_extent_table(fan_grid, 0.0).shape == (1,) + fan_grid.shape


@pytest.mark.parametrize("seed", range(5))
def test_coverage_is_a_probability_never_below_the_belief(fan_grid, seed):
    rng = np.random.default_rng(seed)
    belief = rng.uniform(0.0, 1.0, (4,) + fan_grid.shape) ** 8
    table = body_extent_table(fan_grid, RADIUS_M)
    cov = coverage(belief, table)
    assert cov.shape == belief.shape
    assert np.all(cov >= belief) and np.all(cov <= 1.0)
    # no body: the belief and the ring in front of each face (the grown disc reaches it)
    front = belief.copy()
    front[..., :-1] = np.maximum(belief[..., :-1], belief[..., 1:])
    np.testing.assert_array_equal(coverage(belief, body_extent_table(fan_grid, 0.0)), front)


def test_one_face_extends_over_its_body_only():
    grid = PolarGrid(np.array([[-0.3, 0.3]]), 0.5, 40)
    belief = np.full(grid.shape, 1e-6)
    belief[0, 10] = 0.98
    table = body_extent_table(grid, 1.0)                        # a body of 4 rings
    cov = coverage(belief, table)
    np.testing.assert_allclose(cov[0, 11:15],
                               0.98 * (1 - 1e-6) * table[1:5, 0, 11:15].diagonal(), rtol=1e-12)
    assert cov[0, 9] == 0.98                                    # the ring in front
    np.testing.assert_array_equal(cov[0, :9], belief[0, :9])
    np.testing.assert_array_equal(cov[0, 15:], belief[0, 15:])  # a body never extends a body


def test_a_run_of_believed_rings_is_one_face_measured_from_its_first_ring():
    grid = PolarGrid(np.array([[-0.3, 0.3]]), 0.5, 40)
    belief = np.full(grid.shape, 1e-6)
    belief[0, 10:13] = 0.999                                    # one face, three rings deep
    table = body_extent_table(grid, 1.0)
    cov = coverage(belief, table)
    assert np.all(cov[0, 13:15] > 0.5)                          # the body, from ring 10
    assert np.all(cov[0, 15:] < 2e-3)                           # not from ring 12 (w = p·0.001)


def test_the_coverage_table_is_the_grown_disc(fan_grid):
    np.testing.assert_array_equal(coverage_table(fan_grid, RADIUS_M),
                                  body_extent_table(fan_grid, RADIUS_M + fan_grid.cell_length_m))


def test_wrong_grid_is_refused(fan_grid):
    with pytest.raises(ValueError, match="not the same grid"):
        coverage(np.zeros((1, 10)), body_extent_table(fan_grid, RADIUS_M))
