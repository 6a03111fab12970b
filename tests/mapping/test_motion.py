"""Tests for fewbeam.mapping.motion: the transition operator of paper eq. 2.

The translation overlaps are checked entry by entry against an independent
brute-force estimate (uniform-by-area sample points in each new cell, shifted
by Δ, located with ``PolarGrid.locate``, histogrammed); the rotation weights
against direct numerical integration of the overlap over the turn's density.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, sparse, stats
from scipy.special import ndtri

from fewbeam.mapping.grid import PolarGrid
from fewbeam.mapping.motion import (
    MotionDistribution,
    TransitionOperator,
    rotation_operator,
    sector_rotation,
    transition_operator,
    translation_bands,
    translation_operator,
    width_ratio,
)

THREE_SECTORS = np.radians([[-25.0, -5.0], [-5.0, 5.0], [5.0, 25.0]])
FINE = PolarGrid(THREE_SECTORS, 0.373, 268)  # the paper's three beams, 100 m
COARSE = PolarGrid(THREE_SECTORS, 2.0, 50)
ONE_SECTOR = PolarGrid(np.radians([[-10.0, 10.0]]), 1.0, 60)
GAPPED = PolarGrid(np.radians([[-30.0, -12.0], [-8.0, 8.0], [12.0, 30.0]]), 1.5, 40)
EQUAL_SECTORS = PolarGrid(np.radians([[-30.0, -10.0], [-10.0, 10.0], [10.0, 30.0]]), 1.0, 20)

TOLERANCE = 0.01  # acceptance criterion: every entry within 1 % of the new cell's area
MC_POINTS = 2 ** 14


def monte_carlo_rows(grid, cells, shift_mean_m, shift_std_m, seed):
    """Brute-force overlap fractions: rows (len(cells), n_cells + 1), last column entering.

    Points are uniform by area in each new cell (r² and θ uniform), the shift
    Δ ~ N(mean, std²) is drawn per point, and the old-frame point
    (r cos θ + Δ, r sin θ) is located in the grid.  The uniform variates are a
    scrambled Sobol sequence: independent 20 000-point samples have noise up
    to 0.35 % of a cell per entry, which over ~10³ entries reaches 0.7 %, too
    close to the 1 % criterion; randomised quasi-Monte Carlo points are still
    uniform samples but bring the noise to ~0.1 %.
    """
    rng = np.random.default_rng(seed)
    u = stats.qmc.Sobol(3, scramble=True, seed=rng).random(MC_POINTS)
    u = np.clip(u, 1e-12, 1.0 - 1e-12)
    rows = np.zeros((len(cells), grid.size + 1))
    for row, cell in enumerate(cells):
        sector, ring = divmod(int(cell), grid.n_rings)
        r1, r2 = grid.ring_edges_m[ring], grid.ring_edges_m[ring + 1]
        low, high = grid.sector_edges_rad[sector]
        r = np.sqrt(r1 ** 2 + u[:, 0] * (r2 ** 2 - r1 ** 2))
        theta = low + u[:, 1] * (high - low)
        shift = shift_mean_m + shift_std_m * ndtri(u[:, 2])
        x, y = r * np.cos(theta) + shift, r * np.sin(theta)
        old_sector, old_ring = grid.locate(np.hypot(x, y), np.arctan2(y, x))
        index = np.where(old_sector >= 0, old_sector * grid.n_rings + old_ring, grid.size)
        rows[row] = np.bincount(index, minlength=grid.size + 1) / MC_POINTS
    return rows


def operator_rows(matrix, cells):
    rows = matrix[cells].toarray()
    return np.hstack([rows, 1.0 - rows.sum(axis=1, keepdims=True)])


def fine_cells():
    """All near cells (strongest distortion) plus a random subset: 120 cells."""
    rng = np.random.default_rng(7)
    near = np.concatenate([s * FINE.n_rings + np.arange(10) for s in range(3)])
    rest = np.setdiff1d(np.arange(FINE.size), near)
    return np.sort(np.concatenate([near, rng.choice(rest, 90, replace=False)]))


# (grid, cells, surge m/s, surge std m/s, interval s, why)
MC_CASES = [
    (COARSE, None, 2.57, 0.0, 0.5, "paper's 5 kn, exact surge, every cell"),
    (COARSE, None, 2.57, 0.25, 0.5, "uncertain surge, every cell"),
    (COARSE, None, 2.57, 0.3, 2.0, "shift of 2.6 cells"),
    (COARSE, None, -1.0, 0.2, 0.5, "astern: the old origin lies inside ring 0"),
    (FINE, "subset", 2.57, 0.0, 0.5, "fine grid, exact surge"),
    (FINE, "subset", 2.57, 0.25, 0.5, "fine grid, uncertain surge"),
    (ONE_SECTOR, None, 2.57, 0.25, 0.5, "one sector"),
    (GAPPED, None, 2.57, 0.25, 1.0, "gaps between sectors"),
]


@pytest.mark.parametrize("grid, cells, surge, surge_std, tau, why", MC_CASES)
def test_translation_matches_monte_carlo(grid, cells, surge, surge_std, tau, why):
    cells = np.arange(grid.size) if cells is None else fine_cells()
    matrix = translation_operator(grid, tau, surge, surge_std)
    expected = monte_carlo_rows(grid, cells, surge * tau, surge_std * tau, seed=11)
    error = np.abs(operator_rows(matrix, cells) - expected)
    assert error.max() < TOLERANCE, (why, error.max())


def test_translation_is_mirror_symmetric():
    # The three-sector grid is symmetric port/starboard, so is a forward move.
    t = translation_operator(FINE, 0.5, 2.57, 0.25).toarray()
    n = FINE.n_rings
    assert np.allclose(t[:n, :n], t[2 * n:, 2 * n:], rtol=0, atol=1e-12)
    assert np.allclose(t[:n, n:2 * n], t[2 * n:, n:2 * n], rtol=0, atol=1e-12)


MOTIONS = [
    MotionDistribution(2.57),
    MotionDistribution(2.57, 0.25),
    MotionDistribution(2.57, 0.25, math.radians(10), math.radians(3)),
    MotionDistribution(-1.0, 0.1, -0.3, 0.1),
    MotionDistribution(0.0, 0.0, 0.0, math.radians(5)),
]


@pytest.mark.parametrize("grid", [FINE, ONE_SECTOR, GAPPED], ids=["fine", "one", "gapped"])
@pytest.mark.parametrize("motion", MOTIONS, ids=repr)
def test_rows_and_entering_sum_to_one(grid, motion):
    op = TransitionOperator.build(grid, 0.5, motion)
    row_sums = np.asarray(op.matrix.sum(axis=1)).ravel()
    assert op.matrix.min() >= 0.0
    assert row_sums.max() <= 1.0 + 1e-12
    assert np.all((op.entering >= 0.0) & (op.entering <= 1.0))
    assert np.allclose(row_sums + op.entering, 1.0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("grid", [FINE, GAPPED], ids=["fine", "gapped"])
@pytest.mark.parametrize("motion", MOTIONS, ids=repr)
def test_prior_is_conserved(grid, motion):
    op = transition_operator(grid, 0.5, motion)
    assert np.allclose(op.predict(grid.initial_belief()), grid.prior, rtol=0, atol=1e-12)


def test_decoupled_translation_then_rotation():
    motion = MotionDistribution(2.57, 0.25, math.radians(10), math.radians(3))
    op = TransitionOperator.build(COARSE, 0.5, motion)
    t = translation_operator(COARSE, 0.5, 2.57, 0.25)
    r = rotation_operator(COARSE, 0.5, math.radians(10), math.radians(3))
    assert abs(op.matrix - r @ t).max() < 1e-15
    belief = np.random.default_rng(3).random(COARSE.shape)
    translated = (t @ belief.ravel()
                  + COARSE.prior * (1.0 - np.asarray(t.sum(axis=1)).ravel()))
    both = r @ translated + COARSE.prior * (1.0 - np.asarray(r.sum(axis=1)).ravel())
    assert np.allclose(op.predict(belief).ravel(), both, rtol=0, atol=1e-14)


@pytest.mark.parametrize("surge_std", [0.0, 0.25])
def test_belief_ahead_approaches_by_v_tau_per_step(surge_std):
    surge, tau = 2.57, 0.5
    op = TransitionOperator.build(FINE, tau, MotionDistribution(surge, surge_std))
    areas = FINE.cell_areas_m2()
    r1, r2 = FINE.ring_edges_m[:-1], FINE.ring_edges_m[1:]
    centroid = (2.0 / 3.0) * (r2 ** 3 - r1 ** 3) / (r2 ** 2 - r1 ** 2)  # area-weighted range
    mass = np.zeros(FINE.shape)
    mass[1, int(60.0 / FINE.cell_length_m)] = 1.0
    mean_range = []
    for _ in range(8):
        weight = areas * mass  # expected occupied area: what the operator conserves
        mean_range.append(float((weight * centroid).sum() / weight.sum()))
        # Belief above the prior moves linearly: M·(b − p) = predict(b) − predict(p).
        mass = (op.matrix @ mass.ravel()).reshape(FINE.shape)
    steps = np.diff(mean_range)
    assert np.allclose(steps, -surge * tau, rtol=0, atol=0.1 * FINE.cell_length_m)
    assert mean_range[0] - mean_range[-1] == pytest.approx(7 * surge * tau,
                                                           abs=0.1 * FINE.cell_length_m)


@pytest.mark.parametrize("turn_sign", [1.0, -1.0])
def test_turn_by_a_sector_width_moves_belief_one_sector(turn_sign):
    tau = 0.5
    width = EQUAL_SECTORS.sector_widths_rad[0]
    op = TransitionOperator.build(EQUAL_SECTORS, tau,
                                  MotionDistribution(0.0, 0.0, turn_sign * width / tau))
    belief = np.random.default_rng(5).random(EQUAL_SECTORS.shape)
    new = op.predict(belief)
    prior = EQUAL_SECTORS.prior
    if turn_sign > 0:  # turning to port: objects appear to move to starboard
        assert np.allclose(new[:2], belief[1:], rtol=0, atol=1e-12)
        assert np.allclose(new[2], prior, rtol=0, atol=1e-12)
    else:
        assert np.allclose(new[1:], belief[:2], rtol=0, atol=1e-12)
        assert np.allclose(new[0], prior, rtol=0, atol=1e-12)


def test_turn_wraps_round_a_full_circle():
    edges = np.radians(np.stack([np.arange(-180, 180, 60), np.arange(-120, 181, 60)], axis=1))
    grid = PolarGrid(edges, 1.0, 4)
    op = TransitionOperator.build(grid, 1.0, MotionDistribution(0.0, 0.0, math.radians(60)))
    belief = np.random.default_rng(6).random(grid.shape)
    assert np.allclose(op.predict(belief), np.roll(belief, -1, axis=0), rtol=0, atol=1e-12)


@pytest.mark.parametrize("mean_deg, std_deg", [(7.0, 6.0), (-3.0, 1.0), (20.0, 25.0)])
def test_rotation_weights_are_gaussian_expectation_of_overlap(mean_deg, std_deg):
    tau = 0.5
    mean, std = math.radians(mean_deg) * tau, math.radians(std_deg) * tau
    r = rotation_operator(EQUAL_SECTORS, tau, math.radians(mean_deg),
                          math.radians(std_deg)).toarray()
    edges = EQUAL_SECTORS.sector_edges_rad
    n = EQUAL_SECTORS.n_rings
    for jn, (a, b) in enumerate(edges):
        for jo, (c, d) in enumerate(edges):
            def overlap(delta, a=a, b=b, c=c, d=d):
                return max(0.0, min(b + delta, d) - max(a + delta, c)) / (b - a)
            kinks = sorted({c - b, c - a, d - b, d - a})
            expected, _ = integrate.quad(
                lambda x, f=overlap: f(x) * stats.norm.pdf(x, mean, std),
                mean - 12 * std, mean + 12 * std, points=kinks, limit=200, epsabs=1e-12)
            assert r[jn * n, jo * n] == pytest.approx(expected, abs=1e-9)
            assert r[jn * n + 3, jo * n + 3] == r[jn * n, jo * n]  # same in every ring
            assert r[jn * n, jo * n + 1] == 0.0  # never across rings


def test_zero_motion_is_identity():
    identity = sparse.identity(FINE.size)
    assert abs(translation_operator(FINE, 0.5, 0.0) - identity).max() == 0.0
    assert abs(rotation_operator(FINE, 0.5, 0.0) - identity).max() == 0.0
    assert abs(translation_operator(FINE, 0.0, 2.57, 0.25) - identity).max() == 0.0
    belief = np.random.default_rng(8).random(FINE.shape)
    for tau, motion in [(0.5, MotionDistribution(0.0)),
                        (0.0, MotionDistribution(2.57, 0.25, 0.3, 0.1))]:
        op = TransitionOperator.build(FINE, tau, motion)
        assert np.array_equal(op.predict(belief), belief)
        assert np.all(op.entering == 0.0)


def test_operator_is_cached_per_grid_interval_and_motion():
    motion = MotionDistribution(2.57, 0.1)
    op = transition_operator(COARSE, 0.5, motion)
    assert transition_operator(COARSE, 0.5, MotionDistribution(2.57, 0.1)) is op
    assert transition_operator(COARSE, 0.6, motion) is not op
    assert transition_operator(PolarGrid(THREE_SECTORS, 2.0, 50), 0.5, motion) is not op


def test_predict_rejects_wrong_shape():
    op = transition_operator(COARSE, 0.5, MotionDistribution(2.57))
    with pytest.raises(ValueError, match="shape"):
        op.predict(np.zeros(COARSE.size))


@pytest.mark.parametrize("call, name", [
    (lambda: translation_operator(COARSE, -0.5, 2.57), "interval_s"),
    (lambda: rotation_operator(COARSE, -0.5, 0.1), "interval_s"),
    (lambda: translation_operator(COARSE, 0.5, math.nan), "surge_m_s"),
    (lambda: translation_operator(COARSE, 0.5, math.inf), "surge_m_s"),
    (lambda: translation_operator(COARSE, 0.5, 2.57, -0.1), "surge_std_m_s"),
    (lambda: rotation_operator(COARSE, 0.5, math.nan), "yaw_rate_rad_s"),
    (lambda: rotation_operator(COARSE, 0.5, 0.1, -0.01), "yaw_rate_std_rad_s"),
    (lambda: MotionDistribution(math.nan), "surge_m_s"),
    (lambda: MotionDistribution(2.57, -0.1), "surge_std_m_s"),
    (lambda: MotionDistribution(2.57, 0.0, math.nan), "yaw_rate_rad_s"),
    (lambda: MotionDistribution(2.57, 0.0, 0.0, -1.0), "yaw_rate_std_rad_s"),
    (lambda: TransitionOperator.build(COARSE, math.nan, MotionDistribution(2.57)),
     "interval_s"),
])
def test_invalid_input_names_the_argument(call, name):
    with pytest.raises(ValueError, match=name):
        call()


@pytest.mark.parametrize("grid", [FINE, COARSE, ONE_SECTOR, GAPPED], ids=lambda g: repr(g.shape))
@pytest.mark.parametrize("surge", [2.57, 12.0, -3.0])
def test_translation_bands_hold_every_entry_of_the_operator(grid, surge):
    translation = translation_operator(grid, 0.5, surge, 0.3)
    bands, dst, src, offset = translation_bands(translation, grid.shape)
    n_sectors, n_rings = grid.shape
    rebuilt = np.zeros((n_sectors, n_rings, n_sectors, n_rings))
    for p in range(dst.size):
        for w in range(bands.shape[1]):
            for i in range(n_rings):
                j = i + offset[p] + w
                if 0 <= j < n_rings:
                    rebuilt[dst[p], i, src[p], j] += bands[p, w, i]
    np.testing.assert_array_equal(rebuilt.reshape(grid.size, grid.size), translation.toarray())


@pytest.mark.parametrize("grid", [FINE, GAPPED, ONE_SECTOR], ids=lambda g: repr(g.shape))
@pytest.mark.parametrize("surge", [2.57, -3.0, 0.0])
def test_factored_operator_is_the_product(grid, surge):
    motion = MotionDistribution(surge, 0.1, 0.12, 0.01)
    op = transition_operator(grid, 0.5, motion)
    rotation = sector_rotation(grid, 0.5, 0.12, 0.01)
    np.testing.assert_array_equal(op.factors[0],
                                  np.repeat(rotation[:, :, None], grid.n_rings, axis=2))
    product = sparse.kron(sparse.csr_matrix(rotation), sparse.identity(grid.n_rings)) @ (
        translation_operator(grid, 0.5, surge, 0.1))
    np.testing.assert_allclose(op.matrix.toarray(), product.toarray(), rtol=0, atol=1e-15)
    belief = np.random.default_rng(3).random(grid.shape)
    np.testing.assert_allclose(op.predict(belief), op.predict_reference(belief), rtol=1e-12,
                               atol=1e-15)


def test_translation_bands_sum_duplicate_entries():
    translation = translation_operator(COARSE, 0.5, 2.57, 0.1).tocoo()
    half = translation.data / 2.0            # every entry stored twice, halves
    doubled = sparse.coo_matrix((np.concatenate([half, half]),
                                 (np.concatenate([translation.row, translation.row]),
                                  np.concatenate([translation.col, translation.col]))),
                                shape=translation.shape)
    bands = translation_bands(doubled, COARSE.shape)
    np.testing.assert_allclose(bands[0], translation_bands(translation, COARSE.shape)[0],
                               rtol=1e-15, atol=1e-17)


# -- transfers into narrower sectors (width_ratio) ------------------------------------


def test_width_ratio_is_the_grown_width_ratio_into_narrower_sectors():
    """ρ[j′, j, i] = min(1, (w_j′ R + 2a)/(w_j R + 2a)), R the ring's mid-range."""
    grid = PolarGrid(np.radians([[-30.0, -5.0], [-5.0, 5.0], [5.0, 30.0]]), 1.0, 60)
    ratio = width_ratio(grid, 2.0)
    assert ratio.shape == (3, 3, 60)
    r = 40.5                                         # ring 40
    side, centre = math.radians(25.0) * r + 4.0, math.radians(10.0) * r + 4.0
    assert ratio[1, 0, 40] == pytest.approx(centre / side, rel=1e-12)
    assert ratio[1, 2, 40] == pytest.approx(centre / side, rel=1e-12)
    assert ratio[0, 1, 40] == 1.0 and ratio[1, 1, 40] == 1.0 and ratio[0, 2, 40] == 1.0
    assert np.all((ratio > 0.0) & (ratio <= 1.0))
    # nearer, the obstacle's size dominates the cell's width: the ratio goes to 1
    assert ratio[1, 0, 0] > ratio[1, 0, 10] > ratio[1, 0, 59] > math.radians(10) / math.radians(25)
    # a point obstacle: the ratio of the widths; no radius: the paper's area-weighted model
    np.testing.assert_allclose(width_ratio(grid, 0.0)[1, 0], 10.0 / 25.0, rtol=1e-12)
    np.testing.assert_array_equal(width_ratio(grid, None), np.ones((3, 3, 60)))


def test_width_aware_operator_keeps_the_prior_and_scales_only_narrowing_transfers():
    grid = PolarGrid(np.radians([[-30.0, -5.0], [-5.0, 5.0], [5.0, 30.0]]), 1.0, 60, prior=0.02)
    motion = MotionDistribution(2.57, 0.1, 0.15, 0.02)
    plain = TransitionOperator.build(grid, 0.5, motion)
    aware = TransitionOperator.build(grid, 0.5, motion, obstacle_radius_m=2.0)
    ratio = width_ratio(grid, 2.0)
    n = grid.n_rings
    m_plain, m_aware = plain.matrix.toarray(), aware.matrix.toarray()
    # the prior everywhere stays the prior: what a transfer loses, the entering prior makes up
    np.testing.assert_allclose(aware.predict(np.full(grid.shape, 0.02)), 0.02, rtol=0,
                               atol=1e-14)
    assert np.all((aware.entering >= plain.entering - 1e-15) & (aware.entering <= 1.0))
    # into the centre from a side sector: scaled (twice where translation and rotation both
    # cross, once where rotation alone does); within a sector and outwards: unchanged
    for new in range(3):
        for old in range(3):
            block_p = m_plain[new * n:(new + 1) * n, old * n:(old + 1) * n]
            block_a = m_aware[new * n:(new + 1) * n, old * n:(old + 1) * n]
            if ratio[new, old].min() == 1.0 and new != 1:
                np.testing.assert_allclose(block_a[block_p > 1e-9] / block_p[block_p > 1e-9],
                                           1.0, rtol=1e-9)
            assert np.all(block_a <= block_p + 1e-15)
    side_to_centre = m_aware[n:2 * n, :n].sum(axis=1) / np.maximum(m_plain[n:2 * n, :n].sum(axis=1),
                                                                   1e-300)
    rows = m_plain[n:2 * n, :n].sum(axis=1) > 1e-6
    np.testing.assert_allclose(side_to_centre[rows], ratio[1, 0][rows], rtol=1e-6)
    # a side cell certain of an obstacle gives the centre cell it turns into no more than
    # the grown-width share
    belief = np.full(grid.shape, 0.02)
    belief[0, 30:40] = 1.0 - 1e-9
    turned = TransitionOperator.build(grid, 1.0, MotionDistribution(0.0, 0.0, -math.radians(10)),
                                      obstacle_radius_m=2.0).predict(belief)
    assert turned[1, 35] == pytest.approx(ratio[1, 0, 35] * 1.0 + (1 - ratio[1, 0, 35]) * 0.02,
                                          rel=1e-9)
