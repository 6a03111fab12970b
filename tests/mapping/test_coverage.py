"""The coverage marginal (docs/model.md §4.5): its body and lateral tables against Monte
Carlos of discs on the polar grid, and its invariants."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fewbeam.campaign.calibration import cell_distance_m
from fewbeam.mapping import coverage as coverage_module
from fewbeam.mapping.coverage import (
    body_extent_table,
    coverage,
    coverage_lateral_table,
    coverage_table,
    coverage_tables,
    coverage_terms,
    lateral_evidence,
    lateral_extent_table,
)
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


def _random_beliefs(grid, seed):
    """Four beliefs of ``grid``, mostly near 0 with a few believed cells."""
    return np.random.default_rng(seed).uniform(0.0, 1.0, (4,) + grid.shape) ** 8


@pytest.mark.parametrize("seed", range(5))
def test_coverage_is_a_probability_never_below_the_belief(fan_grid, seed):
    belief = _random_beliefs(fan_grid, seed)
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


def test_the_coverage_tables_are_the_grown_disc(fan_grid):
    grown = RADIUS_M + fan_grid.cell_length_m
    body, lateral, evidence = coverage_tables(fan_grid, RADIUS_M)
    np.testing.assert_array_equal(coverage_table(fan_grid, RADIUS_M), body)
    np.testing.assert_array_equal(body, body_extent_table(fan_grid, grown))
    np.testing.assert_array_equal(coverage_lateral_table(fan_grid, RADIUS_M), lateral)
    np.testing.assert_array_equal(lateral, lateral_extent_table(fan_grid, grown))
    for mine, theirs in zip(evidence, lateral_evidence(fan_grid, RADIUS_M), strict=True):
        np.testing.assert_array_equal(mine, theirs)


def test_wrong_grid_is_refused(fan_grid):
    with pytest.raises(ValueError, match="not the same grid"):
        coverage(np.zeros((1, 10)), body_extent_table(fan_grid, RADIUS_M))


def _lateral_monte_carlo(grid, source, target, ring, depth, rng, n=20000):
    """P(cell (target, ring + depth) meets a disc of RADIUS_M | the disc's nearest point lies in
    sector ``source``, in ring ``ring``): the centre's bearing uniform across ``source``, its
    nearest point uniform in the ring.  The exact polar distance decides: the reference of
    the lateral table."""
    low, high = grid.sector_edges_rad[source]
    bearing = rng.uniform(low, high, n)
    centre = (ring + rng.uniform(0.0, 1.0, n)) * grid.cell_length_m + RADIUS_M
    i = ring + depth
    dist = cell_distance_m(centre, bearing, grid.ring_edges_m[i:i + 2],
                           grid.sector_edges_rad[target:target + 1])[:, 0, 0]
    return float((dist <= RADIUS_M).mean())


# reference: the Monte Carlo above (20 000 discs: ±0.011 binomial at 3σ where h⊥ ~ 0.5).
# Measured on fixed seeds for three-fan and three, sources centre and side, at 8, 15, 25
# and 40 m and d = 0, 2, 5, 8, 10: within 0.008 everywhere.
@pytest.mark.parametrize("source, target, side", [(1, 0, 1), (1, 2, 0), (0, 1, 0), (2, 1, 1)])
@pytest.mark.parametrize("range_m, depth", [(8.0, 0), (8.0, 10), (15.0, 2), (40.0, 5),
                                            (40.0, 10)])
def test_lateral_table_matches_a_monte_carlo_of_discs(fan_grid, source, target, side,
                                                      range_m, depth):
    ring = int(range_m / fan_grid.cell_length_m)
    table = lateral_extent_table(fan_grid, RADIUS_M)
    expected = _lateral_monte_carlo(fan_grid, source, target, ring, depth,
                                    np.random.default_rng(ring + 7 * source))
    assert table[depth, target, side, ring + depth] == pytest.approx(expected, abs=0.02)


def test_lateral_table_has_no_neighbour_beyond_the_fan_and_no_reach_without_a_radius(fan_grid):
    table = lateral_extent_table(fan_grid, RADIUS_M)
    assert table.shape == (math.ceil(2 * RADIUS_M / fan_grid.cell_length_m) + 1,
                           fan_grid.shape[0], 2, fan_grid.shape[1])
    assert np.all((table >= 0.0) & (table <= 1.0))
    assert np.all(table[:, 0, 0] == 0.0) and np.all(table[:, -1, 1] == 0.0)
    assert np.all(lateral_extent_table(fan_grid, 0.0) == 0.0)
    # a disc reaches a neighbour only across a gap narrower than its radius
    apart = PolarGrid(np.array([[-0.5, -0.3], [0.3, 0.5]]), 0.5, 200)
    far = lateral_extent_table(apart, 1.0)
    assert np.all(far[:, :, :, 10:] == 0.0)                      # beyond 5 m the gap > 1.7 m
    assert far[:, 1, 0, :4].max() > 0.0                          # near the vehicle it does not


@pytest.mark.parametrize("seed", range(3))
def test_lateral_coverage_only_adds_and_stays_a_probability(fan_grid, seed):
    belief = _random_beliefs(fan_grid, seed)
    body, lateral, _ = coverage_tables(fan_grid, RADIUS_M)
    with_sides = coverage(belief, body, lateral)
    assert np.all(with_sides >= coverage(belief, body)) and np.all(with_sides <= 1.0)


def test_a_centre_face_covers_the_side_cells_beside_it(fan_grid):
    belief = np.full(fan_grid.shape, 1e-6)
    ring = int(40.0 / fan_grid.cell_length_m)
    belief[1, ring] = 0.99                                      # a face in the centre sector
    body, lateral, _ = coverage_tables(fan_grid, RADIUS_M)
    cov = coverage(belief, body, lateral)
    for side, k in ((0, 1), (2, 0)):
        np.testing.assert_allclose(cov[side, ring:ring + 5],
                                   0.99 * (1 - 1e-6) * lateral[:5, side, k, ring:ring + 5]
                                   .diagonal(), rtol=1e-12)
        assert cov[side, ring + 3] > 0.3                        # a 5 m centre sector at 40 m
    np.testing.assert_array_equal(coverage(belief, body)[1], cov[1])   # the centre: unchanged
    with pytest.raises(ValueError, match="not the same grid"):
        coverage(belief, body, lateral[:, :2])


def test_the_evidence_share_is_the_grown_disc_across_the_arc_of_the_narrower(fan_grid):
    """κ: the grown disc's share of the cell's arc, where the cell's sector is narrower than
    the neighbour the disc comes from; 0 (the table alone) into the wider sides."""
    evidence = lateral_evidence(fan_grid, RADIUS_M)
    grown = RADIUS_M + fan_grid.cell_length_m
    arc = fan_grid.ring_centres_m * fan_grid.sector_widths_rad[1]
    for k in (0, 1):
        np.testing.assert_allclose(evidence.share[1, k], np.minimum(1.0, grown / arc),
                                   rtol=1e-12)
    assert np.all(evidence.share[0] == 0.0) and np.all(evidence.share[2] == 0.0)
    assert evidence.share[1, 0, int(15.0 / fan_grid.cell_length_m)] == 1.0   # 1.9 m of arc
    assert evidence.share[1, 1, int(40.0 / fan_grid.cell_length_m)] == pytest.approx(
        grown / (40.0 * 0.1292), rel=0.01)                                  # 5.2 m of arc
    prior = fan_grid.prior_cells
    np.testing.assert_allclose(evidence.log_prior_odds, np.log(prior / (1.0 - prior)),
                               rtol=1e-12)
    equal = PolarGrid(np.array([[-0.3, -0.1], [-0.1, 0.1], [0.1, 0.3]]), 0.5, 40)
    assert np.all(lateral_evidence(equal, 1.0).share == 0.0)               # no finer side


def _side_face_at(grid, ring, receiving):
    """A believed side face at ``ring`` of sector 0, the centre at ``receiving`` elsewhere."""
    belief = np.broadcast_to(np.asarray(receiving, dtype=float), grid.shape).copy()
    belief[0, :] = 1e-9
    belief[0, ring] = 0.999
    return belief


def test_a_receiving_cell_at_its_prior_keeps_the_table_and_its_evidence_moves_it(fan_grid):
    """Bayes' rule with the cell's odds over its prior: at the prior nothing changes; a quiet
    cell (below its prior) lowers the side face's reach into it, a loud one raises it."""
    body, lateral, evidence = coverage_tables(fan_grid, RADIUS_M)
    ring = int(15.0 / fan_grid.cell_length_m)
    window = slice(ring, ring + 5)
    prior = fan_grid.prior_cells
    at_prior = _side_face_at(fan_grid, ring, prior)
    np.testing.assert_allclose(coverage(at_prior, body, lateral, evidence)[1, window],
                               coverage(at_prior, body, lateral)[1, window], rtol=1e-9)
    table_only = coverage(at_prior, body, lateral)[1, window]
    assert np.all(table_only > 2.0 * prior[1, window])         # the table reaches across
    quiet = _side_face_at(fan_grid, ring, prior / 100.0)
    loud = _side_face_at(fan_grid, ring, np.minimum(prior * 30.0, 0.5))
    low = coverage(quiet, body, lateral, evidence)[1, window]
    high = coverage(loud, body, lateral, evidence)[1, window]
    assert np.all(low < table_only) and np.all(high > table_only)
    # the centre at 15 m has share 1: L's odds are multiplied by the cell's odds over its prior
    def odds(p):
        return p / (1.0 - p)
    np.testing.assert_allclose(odds(low), odds(table_only) * odds(quiet[1, window])
                               / odds(prior[1, window]), rtol=1e-6)
    assert np.all(low >= quiet[1, window])                      # never below the cell itself


@pytest.mark.parametrize("seed", range(3))
def test_weighed_lateral_coverage_stays_a_probability_between_none_and_the_table(fan_grid,
                                                                                 seed):
    belief = _random_beliefs(fan_grid, seed)
    body, lateral, evidence = coverage_tables(fan_grid, RADIUS_M)
    weighed = coverage(belief, body, lateral, evidence)
    assert np.all(np.isfinite(weighed)) and np.all((weighed >= 0.0) & (weighed <= 1.0))
    assert np.all(weighed >= coverage(belief, body))
    at_or_below_prior = belief <= fan_grid.prior_cells
    assert np.all(weighed[at_or_below_prior]
                  <= coverage(belief, body, lateral)[at_or_below_prior] + 1e-15)


def test_a_certain_reach_stays_certain_and_a_wrong_grid_is_refused(fan_grid):
    reach = np.array([[0.0, 1.0, 0.5]])
    weighed = coverage_module._weigh_by_evidence(reach, np.full((1, 3), 1e-300),
                                                 np.full((1, 3), -4.0), np.ones((1, 3)))
    assert weighed[0, :2].tolist() == [0.0, 1.0] and 0.0 <= weighed[0, 2] < 1e-100
    body, lateral, evidence = coverage_tables(fan_grid, RADIUS_M)
    small = PolarGrid(np.array([[-0.1, 0.0], [0.0, 0.3]]), 1.0, fan_grid.n_rings)
    with pytest.raises(ValueError, match="not the same grid"):
        coverage(np.zeros(fan_grid.shape), body, lateral, lateral_evidence(small, RADIUS_M))


@pytest.mark.parametrize("seed", range(3))
def test_the_coverage_is_the_largest_of_its_terms_each_a_probability(fan_grid, seed):
    belief = _random_beliefs(fan_grid, seed)
    tables = coverage_tables(fan_grid, RADIUS_M)
    for args in (tables, tables[:2], tables[:1]):
        terms = coverage_terms(belief, *args)
        stacked = np.stack([terms.own, terms.behind, terms.body, *terms.lateral])
        assert np.all((stacked >= 0.0) & (stacked <= 1.0))
        np.testing.assert_array_equal(stacked.max(axis=0), coverage(belief, *args))
        np.testing.assert_array_equal(terms.own, belief)
        np.testing.assert_array_equal(terms.behind[..., :-1], belief[..., 1:])
    alone = coverage_terms(belief, tables[0])
    assert not alone.lateral.any()                              # not counted: zero
    sides = coverage_terms(belief, *tables[:2]).lateral
    assert not sides[0][..., 0, :].any() and not sides[1][..., -1, :].any()   # none beyond
    assert sides[0][..., 1:, :].any() and sides[1][..., :-1, :].any()        # the fan's edge
