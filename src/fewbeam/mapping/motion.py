"""The motion model (paper §II-C, eqs. 1–2): propagating belief between pings.

Between two pings the vehicle moves, so the grid, which is fixed to the
vehicle, moves through the world.  The belief of a new cell c′ at time t + τ is
the area-weighted belief of the old cells it came from, averaged over the
distribution of the vehicle's motion; the part of c′ that came from no old
cell (from beyond the maximum range, from outside the sectors or from a gap
between them) gets the prior:

.. math::

    p(c'^{\\,t+\\tau}) = \\sum_c p(c^t)\\, T[c', c] + p_0\\, e[c'],
    \\qquad
    T[c', c] = \\frac{\\mathbb E_v\\, A\\big(c' \\text{ moved back by the motion} \\cap c\\big)}
                    {A(c')},
    \\qquad
    e[c'] = 1 - \\sum_c T[c', c].

As in the paper, translation and rotation are decoupled: the belief is first
translated by the surge Δ = v·τ (exact polar overlap areas, averaged over a
Gaussian surge), then rotated by the turn δ = ω·τ (angular overlap within the
same ring, averaged over a Gaussian yaw rate in closed form).  The product of
the two is one sparse matrix over the flattened belief (C order of the
(n_sectors, n_rings) array), built once per grid, ping interval and motion
distribution and applied every ping by :meth:`TransitionOperator.predict`.

Frames: vehicle frame, x forward, y to port, azimuth positive to port
(counter-clockwise), as in :mod:`fewbeam.mapping.grid`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from scipy import sparse, special

from .._validate import check_range
from ..jit import jit
from .grid import PolarGrid

__all__ = [
    "MotionDistribution",
    "TransitionOperator",
    "rotation_operator",
    "transition_operator",
    "translation_operator",
    "width_ratio",
]

MAX_SURGE_M_S = 50.0
"""Largest |surge| accepted, m/s: far beyond any AUV, it only rejects nonsense."""
MAX_YAW_RATE_RAD_S = 10.0
"""Largest |yaw rate| accepted, rad/s (≈ 570 °/s)."""
MAX_INTERVAL_S = 3600.0
"""Longest ping interval accepted, s."""

_AZIMUTH_PANEL_RAD = math.radians(1.5)
"""Widest azimuth panel of the translation's quadrature (see `_azimuth_nodes`)."""
_AZIMUTH_GAUSS_POINTS = 3
"""Gauss–Legendre points per azimuth panel."""
_NODES_PER_CHUNK = 1 << 16
"""Azimuth nodes processed at once by `translation_operator` (bounds its memory)."""
# Surge-shift quadrature (see `_shift_nodes`): spacing set so a kink costs at most
# _SHIFT_KINK_ERROR of a cell's area, never more than σ/2 at the centre nor l_c/2
# anywhere; nodes over the mean ± 4σ (the 6e-5 of mass beyond is lumped into the ends).
_SHIFT_KINK_ERROR = 0.002
_SHIFT_SPACING_STD = 0.5
_SHIFT_MAX_SPACING_CELLS = 0.5
_SHIFT_SPAN_STD = 4.0
_ROTATION_DROP = 1e-14
"""Rotation weights below this (rounding residue of the closed form) are dropped."""


# -- the motion distribution ---------------------------------------------------------


@dataclass(frozen=True)
class MotionDistribution:
    """The vehicle's motion relative to the world over one ping interval.

    Surge and yaw rate are independent Gaussians, constant over the interval.
    A standard deviation of 0 means the value is known exactly.

    Parameters
    ----------
    surge_m_s : mean surge speed v (forward, along the vehicle's x axis), m/s.
    surge_std_m_s : standard deviation of the surge speed, m/s, ≥ 0.
    yaw_rate_rad_s : mean yaw rate ω, rad/s, counter-clockwise (to port) positive.
    yaw_rate_std_rad_s : standard deviation of the yaw rate, rad/s, ≥ 0.

    >>> motion = MotionDistribution(2.57, 0.1)
    >>> motion.surge_m_s, motion.surge_std_m_s, motion.yaw_rate_rad_s
    (2.57, 0.1, 0.0)
    """

    surge_m_s: float
    surge_std_m_s: float = 0.0
    yaw_rate_rad_s: float = 0.0
    yaw_rate_std_rad_s: float = 0.0

    def __post_init__(self):
        _check_surge(self.surge_m_s, self.surge_std_m_s)
        _check_yaw_rate(self.yaw_rate_rad_s, self.yaw_rate_std_rad_s)
        for name in ("surge_m_s", "surge_std_m_s", "yaw_rate_rad_s", "yaw_rate_std_rad_s"):
            object.__setattr__(self, name, float(getattr(self, name)))


def _check_interval(interval_s) -> float:
    return float(check_range("interval_s", interval_s, 0.0, MAX_INTERVAL_S, unit=" s"))


def _check_surge(surge_m_s, surge_std_m_s) -> tuple[float, float]:
    v = check_range("surge_m_s", surge_m_s, -MAX_SURGE_M_S, MAX_SURGE_M_S, unit=" m/s")
    s = check_range("surge_std_m_s", surge_std_m_s, 0.0, MAX_SURGE_M_S, unit=" m/s")
    return float(v), float(s)


def _check_yaw_rate(yaw_rate_rad_s, yaw_rate_std_rad_s) -> tuple[float, float]:
    w = check_range("yaw_rate_rad_s", yaw_rate_rad_s, -MAX_YAW_RATE_RAD_S, MAX_YAW_RATE_RAD_S,
                    unit=" rad/s")
    s = check_range("yaw_rate_std_rad_s", yaw_rate_std_rad_s, 0.0, MAX_YAW_RATE_RAD_S,
                    unit=" rad/s")
    return float(w), float(s)


def _expected_ramp(mean, std, c):
    """E[(δ − c)+] for δ ~ N(mean, std²), elementwise over c; exact for std = 0."""
    d = mean - c
    if std == 0.0:
        return np.maximum(d, 0.0)
    z = d / std
    return d * special.ndtr(z) + std * np.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi)


# -- translation ---------------------------------------------------------------------


def _shift_nodes(mean_m: float, std_m: float, cell_length_m: float):
    """Nodes and weights for E[f(Δ)], Δ ~ N(mean, std²), f continuous, piecewise smooth.

    The overlap fractions are piecewise smooth in Δ with kinks wherever an old
    cell edge passes a new one, so Gauss–Hermite (which assumes smoothness) is
    a poor rule: on a ramp of unit slope its error is ≈ 0.036·σ at 9 nodes and
    still 0.008·σ at 41.  Instead f is
    replaced by its piecewise-linear interpolant on nodes x₀ < … < x_M, whose
    Gaussian expectation is exact in closed form (the end pieces are extended
    as constants, so the tails are lumped into the end nodes):

    .. math::

        \\mathbb E \\tilde f = f_0 + \\sum_{k<M} (f_{k+1} - f_k)\\,
            \\frac{\\mathbb E(\\Delta - x_k)_+ - \\mathbb E(\\Delta - x_{k+1})_+}{x_{k+1} - x_k}.

    A kink of slope jump s between nodes h apart costs at most s·h²·p(Δ)/8,
    and s ≤ 2/l_c (a cell edge sweeping a cell), so for an error ε of a cell's
    area the spacing may be h(z) = √(4ε·l_c·σ/φ(z)), growing as exp(z²/4) away
    from the mean (z in standard deviations, φ the standard normal density).
    Here ε = 0.2 %, the spacing is at most σ/2 at the centre and l_c/2
    anywhere (so an interval holds about one kink), and the nodes cover
    mean ± 4σ.
    Returns (nodes in m, weights summing to 1).
    """
    if std_m == 0.0:
        return np.array([mean_m]), np.array([1.0])
    h0 = min(_SHIFT_SPACING_STD * std_m,
             math.sqrt(4.0 * _SHIFT_KINK_ERROR * cell_length_m * std_m * math.sqrt(2.0 * math.pi)))
    h_max = _SHIFT_MAX_SPACING_CELLS * cell_length_m
    z = [0.0]
    while z[-1] < _SHIFT_SPAN_STD:
        z.append(z[-1] + min(h0 * math.exp(0.25 * z[-1] ** 2), h_max) / std_m)
    z = np.array(z)
    nodes = mean_m + std_m * np.concatenate([-z[:0:-1], z])
    ramp = _expected_ramp(mean_m, std_m, nodes)
    slope = (ramp[:-1] - ramp[1:]) / np.diff(nodes)
    weights = np.concatenate([[1.0 - slope[0]], slope[:-1] - slope[1:], [slope[-1]]])
    return nodes, weights


def _edge_image_azimuths(alphas_rad, radius_m, shift_m):
    """New-frame azimuths where old sector-edge rays cross circles of the new frame.

    After a forward move Δ the old origin is at (−Δ, 0) in the new frame, so
    the old edge at azimuth α is the half-line (−Δ + t cos α, t sin α), t ≥ 0.
    It meets the circle of radius r where t = Δ cos α ± √(r² − Δ² sin² α).
    Shapes: ``alphas_rad`` (n_alpha,), ``radius_m`` (n, 1) → (n, 2·n_alpha),
    NaN where there is no crossing.
    """
    cos_a, sin_a = np.cos(alphas_rad), np.sin(alphas_rad)
    with np.errstate(invalid="ignore"):
        root = np.sqrt(radius_m ** 2 - (shift_m * sin_a) ** 2)
    out = []
    for t in (shift_m * cos_a + root, shift_m * cos_a - root):
        t = np.where(t >= 0.0, t, np.nan)
        out.append(np.arctan2(t * sin_a, t * cos_a - shift_m))
    return np.concatenate(out, axis=1)


def _azimuth_nodes(grid: PolarGrid, shift_m: float):
    """Quadrature nodes in azimuth across every new cell, split where old edges enter it.

    The image of an old sector edge is nearly radial far from the vehicle: it
    cuts a new cell along a thin sliver, across which the fraction of a ray
    that came from one old sector jumps from 0 to 1.  A rule blind to it would
    make an O(spacing) error there, so each cell's sector is first split at
    the azimuths where the edge images cross the cell's inner and outer arcs
    (and at the old origin's azimuth, where the images start).  Inside each
    piece the ray fractions are continuous; each piece is divided into equal
    panels at most `_AZIMUTH_PANEL_RAD` wide, each integrated by
    `_AZIMUTH_GAUSS_POINTS`-point Gauss–Legendre.

    Returns flat cell index, azimuth (rad) and weight (dθ / sector width) per node.
    """
    n_rings = grid.n_rings
    cell_sector = np.repeat(np.arange(grid.n_sectors), n_rings)
    low = grid.sector_edges_rad[cell_sector, 0][:, None]
    high = grid.sector_edges_rad[cell_sector, 1][:, None]
    inner = np.tile(grid.ring_edges_m[:-1], grid.n_sectors)[:, None]
    alphas = np.unique(grid.sector_edges_rad)
    cuts = np.concatenate(
        [_edge_image_azimuths(alphas, inner, shift_m),
         _edge_image_azimuths(alphas, inner + grid.cell_length_m, shift_m)], axis=1)
    # The edge images start at the old origin, (−Δ, 0): inside the first rings
    # when moving astern, where its azimuth (0) is where the sectors' images meet.
    origin = np.full_like(low, 0.0 if shift_m < 0.0 else math.pi)
    cuts = np.where(np.isfinite(cuts), cuts, low)
    cuts = np.sort(np.concatenate([low, np.clip(cuts, low, high), np.clip(origin, low, high),
                                   high], axis=1), axis=1)

    start = cuts[:, :-1].ravel()
    width = np.diff(cuts, axis=1).ravel()
    count = np.ceil(width / _AZIMUTH_PANEL_RAD).astype(np.intp)
    piece_cell = np.repeat(np.arange(grid.size), cuts.shape[1] - 1)
    first = np.cumsum(count) - count
    k = np.arange(count.sum()) - np.repeat(first, count)
    step = np.repeat(width / np.maximum(count, 1), count)
    panel_cell = np.repeat(piece_cell, count)
    panel_start = np.repeat(start, count) + k * step
    x, w = np.polynomial.legendre.leggauss(_AZIMUTH_GAUSS_POINTS)
    theta = (panel_start[:, None] + 0.5 * (x + 1.0) * step[:, None]).ravel()
    weight = (0.5 * w * step[:, None]).ravel()
    cell = np.repeat(panel_cell, _AZIMUTH_GAUSS_POINTS)
    weight = weight / grid.sector_widths_rad[cell // n_rings]
    return cell, theta, weight


def _translation_pieces(grid: PolarGrid, shift_m: float, cell, theta, node_weight):
    """Exact ray-piece decomposition of new cells along azimuth nodes, for one shift Δ.

    Along the ray at new azimuth θ through new cell ring [r₁, r₂), the point at
    range r was at (r cos θ + Δ, r sin θ) in the old frame.  The segment is cut
    where its old-frame point crosses an old ring circle R_k
    (r = −Δ cos θ ± √(R_k² − Δ² sin² θ), both roots, so no monotonicity is
    assumed; since |dρ/dr| ≤ 1 only the four circles nearest ρ(r₁) can be
    crossed) and where it crosses the line of an old sector edge α
    (r = Δ sin α / sin(θ − α)).  Between cuts the old cell is constant; it is
    found by locating the piece's midpoint.  Spurious cuts (on the far half of
    an edge's line, say) only split a piece in two.

    ``cell, theta, node_weight`` are nodes from `_azimuth_nodes`.  Returns
    (new flat index, old flat index or −1, weight) per piece, weight =
    node weight × ∫ r dr over the piece / ∫ r dr over the segment.
    """
    l_c = grid.cell_length_m
    n_rings = grid.n_rings
    r1 = (cell % n_rings) * l_c
    r2 = r1 + l_c
    cos_t, sin_t = np.cos(theta)[:, None], np.sin(theta)[:, None]

    rho1 = np.hypot(r1 * cos_t[:, 0] + shift_m, r1 * sin_t[:, 0])
    k = np.floor(rho1 / l_c)[:, None] + np.arange(-1, 3)[None, :]
    radius = np.where((k >= 1) & (k <= n_rings), k * l_c, np.nan)
    alphas = np.unique(grid.sector_edges_rad)
    with np.errstate(invalid="ignore", divide="ignore"):
        root = np.sqrt(radius ** 2 - (shift_m * sin_t) ** 2)
        edge_cuts = (shift_m * np.sin(alphas)
                     / (sin_t * np.cos(alphas) - cos_t * np.sin(alphas)))
    cuts = np.concatenate(
        [r1[:, None], r2[:, None], -shift_m * cos_t + root, -shift_m * cos_t - root,
         edge_cuts], axis=1)
    cuts = np.where(np.isfinite(cuts), cuts, r1[:, None])
    cuts = np.sort(np.clip(cuts, r1[:, None], r2[:, None]), axis=1)

    a, b = cuts[:, :-1], cuts[:, 1:]
    keep = b > a
    node = np.broadcast_to(np.arange(theta.size)[:, None], a.shape)[keep]
    a, b = a[keep], b[keep]
    mid = 0.5 * (a + b)
    weight = node_weight[node] * (b * b - a * a) / (r2[node] ** 2 - r1[node] ** 2)
    x = mid * cos_t[node, 0] + shift_m
    y = mid * sin_t[node, 0]
    old_sector, old_ring = grid.locate(np.hypot(x, y), np.arctan2(y, x))
    old_index = np.where(old_sector >= 0, old_sector * n_rings + old_ring, -1)
    return cell[node], old_index, weight


def translation_operator(
    grid: PolarGrid, interval_s: float, surge_m_s: float, surge_std_m_s: float = 0.0
) -> sparse.csr_matrix:
    """Translation part of the transition operator: overlap fractions for a forward move.

    .. math::

        T[c', c] = \\frac{\\mathbb E_\\Delta\\, A\\big((c' + (\\Delta, 0)) \\cap c\\big)}{A(c')},
        \\qquad \\Delta = v\\,\\tau,\\quad v \\sim \\mathcal N(\\bar v, \\sigma_v^2)

    (paper eq. 2 and the overlap area after it).  The area integral
    ∫∫ r dr dθ over c′ is computed exactly in r (analytic cuts, see
    `_translation_pieces`), by Gauss–Legendre panels ≤ 1.5° wide in θ split at
    the images of the old sector edges (`_azimuth_nodes`), and the Gaussian
    expectation over Δ by the kink-aware piecewise-linear rule of
    `_shift_nodes`.  Measured against Monte Carlo the largest entry error is
    below 0.2 % of a cell's area (docs/motion.md).

    Parameters
    ----------
    grid : the polar grid (same grid before and after the move).
    interval_s : ping interval τ, s, ≥ 0.
    surge_m_s : mean surge speed v̄, m/s (forward positive; negative is astern).
    surge_std_m_s : standard deviation σ_v of the surge speed, m/s, ≥ 0.

    Returns
    -------
    csr_matrix (n_cells, n_cells) over the C-order flattened belief; row c′ sums
    to 1 − (fraction of c′ that came from no cell).
    """
    tau = _check_interval(interval_s)
    v, sv = _check_surge(surge_m_s, surge_std_m_s)
    n_cells = grid.size
    if v * tau == 0.0 and sv * tau == 0.0:
        return sparse.identity(n_cells, format="csr")
    matrix = sparse.csr_matrix((n_cells, n_cells))
    for shift, w_shift in zip(*_shift_nodes(v * tau, sv * tau, grid.cell_length_m),
                              strict=True):
        nodes = _azimuth_nodes(grid, float(shift))
        # In chunks, so that memory stays bounded on large grids.
        for start in range(0, nodes[0].size, _NODES_PER_CHUNK):
            chunk = slice(start, start + _NODES_PER_CHUNK)
            new_index, old_index, weight = _translation_pieces(
                grid, float(shift), *(array[chunk] for array in nodes))
            inside = old_index >= 0
            # coo → csr sums the pieces of each (new, old) pair.
            matrix = matrix + sparse.coo_matrix(
                (w_shift * weight[inside], (new_index[inside], old_index[inside])),
                shape=(n_cells, n_cells),
            ).tocsr()
    return matrix


# -- rotation ------------------------------------------------------------------------


def _sector_rotation(sector_edges_rad: np.ndarray, mean_rad: float, std_rad: float):
    """(n_sectors, n_sectors) expected angular overlap fraction for a turn δ ~ N(mean, std²).

    New sector j′ = [a, b] came from [a + δ, b + δ]; its overlap with old
    sector j = [c, d] is the trapezoid
    ramp(δ − (c − b)) − ramp(δ − (c − a)) − ramp(δ − (d − b)) + ramp(δ − (d − a)),
    whose Gaussian expectation is exact term by term.  Old sectors are also
    taken shifted by whole turns, so a turn past ±π wraps round.
    """
    low, high = sector_edges_rad[:, 0], sector_edges_rad[:, 1]
    a, b = low[:, None], high[:, None]
    turns = math.ceil((abs(mean_rad) + 10.0 * std_rad) / (2.0 * math.pi)) + 1
    overlap = np.zeros((low.size, low.size))
    for k in range(-turns, turns + 1):
        c, d = low[None, :] + 2.0 * math.pi * k, high[None, :] + 2.0 * math.pi * k
        overlap += (_expected_ramp(mean_rad, std_rad, c - b)
                    - _expected_ramp(mean_rad, std_rad, c - a)
                    - _expected_ramp(mean_rad, std_rad, d - b)
                    + _expected_ramp(mean_rad, std_rad, d - a))
    fraction = overlap / (high - low)[:, None]
    return np.where(fraction > _ROTATION_DROP, np.minimum(fraction, 1.0), 0.0)


def rotation_operator(
    grid: PolarGrid, interval_s: float, yaw_rate_rad_s: float, yaw_rate_std_rad_s: float = 0.0
) -> sparse.csr_matrix:
    """Rotation part of the transition operator: angular overlap within the same ring.

    The vehicle turns by δ = ω·τ (counter-clockwise positive), so a point's
    old azimuth is ψ_old = ψ_new + δ: objects appear to turn the other way.

    .. math::

        R[(j', i), (j, i)] = \\frac{\\mathbb E_\\delta\\,
            \\big|[\\theta^{lo}_{j'} + \\delta, \\theta^{hi}_{j'} + \\delta]
                  \\cap [\\theta^{lo}_j, \\theta^{hi}_j]\\big|}
            {\\theta^{hi}_{j'} - \\theta^{lo}_{j'}},
        \\qquad \\delta \\sim \\mathcal N(\\bar\\omega\\tau, (\\sigma_\\omega\\tau)^2)

    (paper, angular overlap after eq. 2), exact in closed form.

    Parameters
    ----------
    grid : the polar grid.
    interval_s : ping interval τ, s, ≥ 0.
    yaw_rate_rad_s : mean yaw rate ω̄, rad/s, counter-clockwise positive.
    yaw_rate_std_rad_s : standard deviation σ_ω, rad/s, ≥ 0.

    Returns
    -------
    csr_matrix (n_cells, n_cells) over the C-order flattened belief.
    """
    tau = _check_interval(interval_s)
    w, sw = _check_yaw_rate(yaw_rate_rad_s, yaw_rate_std_rad_s)
    if w * tau == 0.0 and sw * tau == 0.0:
        return sparse.identity(grid.size, format="csr")
    per_sector = sector_rotation(grid, interval_s, yaw_rate_rad_s, yaw_rate_std_rad_s)
    return sparse.kron(sparse.csr_matrix(per_sector), sparse.identity(grid.n_rings),
                       format="csr")


def sector_rotation(grid: PolarGrid, interval_s: float, yaw_rate_rad_s: float,
                    yaw_rate_std_rad_s: float = 0.0) -> np.ndarray:
    """The rotation operator's (n_sectors, n_sectors) block: the same for every ring.

    ``rotation_operator(...) = kron(sector_rotation(...), I_{n_rings})``.
    """
    tau = _check_interval(interval_s)
    w, sw = _check_yaw_rate(yaw_rate_rad_s, yaw_rate_std_rad_s)
    if w * tau == 0.0 and sw * tau == 0.0:
        return np.eye(grid.n_sectors)
    return np.asarray(_sector_rotation(grid.sector_edges_rad, w * tau, sw * tau), dtype=float)


def width_ratio(grid: PolarGrid, obstacle_radius_m: float | None) -> np.ndarray:
    """(n_sectors, n_sectors, n_rings) ρ[j′, j, i]: the share of sector j's belief that a
    cell of sector j′ in ring i keeps, where belief moves from j into j′.

    A cell's belief is the probability that some obstacle's disc of radius a meets it.
    Given that one meets old cell c (width w at range R), its centre is anywhere across
    the cell's grown width w·R + 2a; a narrower cell c′ ⊂ c (width w′) meets it with
    probability (w′R + 2a)/(wR + 2a), and is met otherwise only at the prior's rate. So

    .. math::  ρ[j′, j, i] = \\min\\Big(1, \\frac{w_{j′} R_i + 2a}{w_j R_i + 2a}\\Big),
               \\qquad R_i = (i + ½)\\,l_c

    scales the area-weighted transfer from j to j′; the rest of it takes the prior
    (docs/model.md §5, *unequal sectors*). From a narrower or equal sector ρ = 1: the
    area-weighted transfer. ``obstacle_radius_m=None`` gives ρ = 1 everywhere (the
    paper's model).
    """
    n_sectors, n_rings = grid.shape
    if obstacle_radius_m is None:
        return np.ones((n_sectors, n_sectors, n_rings))
    a = float(check_range("obstacle_radius_m", obstacle_radius_m, 0.0, 1e3, unit=" m"))
    r = (np.arange(n_rings) + 0.5) * grid.cell_length_m
    grown = grid.sector_widths_rad[:, None] * r[None, :] + 2.0 * a
    return np.minimum(1.0, grown[:, None, :] / grown[None, :, :])


def translation_bands(translation: sparse.spmatrix, shape: tuple[int, int]) -> tuple:
    """The translation operator as dense diagonals per (new sector, old sector) pair.

    A forward move takes a cell a few rings nearer, in its own sector or a
    neighbour: every block of T between two sectors is banded.  Returns
    ``(bands, dst, src, offset)``: ``bands[p, w, i]`` is the weight of old cell
    ``(src[p], i + offset[p] + w)`` in new cell ``(dst[p], i)``; the compiled
    predict runs along contiguous rings instead of gathering CSR columns.
    """
    n_sectors, n_rings = shape
    coo = sparse.coo_matrix(translation)
    coo.sum_duplicates()                     # one entry per (row, column): bands are assigned
    dst, row = np.divmod(coo.row, n_rings)
    src, col = np.divmod(coo.col, n_rings)
    pair = dst * n_sectors + src
    offset = col - row
    pairs = np.unique(pair)
    lo = np.array([offset[pair == p].min() for p in pairs], dtype=np.int64)
    width = max(int(offset[pair == p].max()) - int(lo[k]) + 1 for k, p in enumerate(pairs)) \
        if pairs.size else 1
    bands = np.zeros((max(pairs.size, 1), width, n_rings))
    index = np.searchsorted(pairs, pair)
    bands[index, offset - lo[index], row] = coo.data
    if not pairs.size:
        return bands, np.zeros(1, np.int64), np.zeros(1, np.int64), np.zeros(1, np.int64)
    return bands, (pairs // n_sectors).astype(np.int64), (pairs % n_sectors).astype(np.int64), lo


@jit
def factored_predict_into(out, bands, dst, src, offset, rotation, belief, prior_entering,
                          scratch):
    """out = R·(T·belief) + prior·entering, T as bands (motion.translation_bands).

    ``rotation`` is (n_sectors, n_sectors, n_rings): R[(j′, i), (j, i)] =
    ``rotation[j′, j, i]``, a sector-to-sector weight per ring.  ``belief``,
    ``prior_entering``, ``scratch`` and ``out`` are (n_sectors, n_rings); ``out`` and
    ``scratch`` must not be ``belief``.
    """
    n_pairs, width, n = bands.shape
    n_sectors = rotation.shape[0]
    scratch[:] = 0.0
    for p in range(n_pairs):          # contiguous 1-D slices: the loops vectorise
        acc = scratch[dst[p]]
        row = belief[src[p]]
        w = 0
        while w + 4 <= width:         # four diagonals at a time where all four are inside
            shift = offset[p] + w
            lo, hi = max(0, -shift), min(n, n - shift - 3)
            if hi > lo:
                a = acc[lo:hi]
                b0, b1 = bands[p, w, lo:hi], bands[p, w + 1, lo:hi]
                b2, b3 = bands[p, w + 2, lo:hi], bands[p, w + 3, lo:hi]
                r0, r1 = row[lo + shift:hi + shift], row[lo + shift + 1:hi + shift + 1]
                r2, r3 = row[lo + shift + 2:hi + shift + 2], row[lo + shift + 3:hi + shift + 3]
                for i in range(hi - lo):
                    a[i] += b0[i] * r0[i] + b1[i] * r1[i] + b2[i] * r2[i] + b3[i] * r3[i]
            else:
                lo, hi = 0, 0
            for k in range(4):        # the few cells near the ends that some diagonals miss
                band = bands[p, w + k]
                s = shift + k
                for i in range(max(0, -s), min(lo, n - s)):
                    acc[i] += band[i] * row[i + s]
                for i in range(max(hi, max(0, -s)), min(n, n - s)):
                    acc[i] += band[i] * row[i + s]
            w += 4
        for k in range(w, width):
            band = bands[p, k]
            s = offset[p] + k
            for i in range(max(0, -s), min(n, n - s)):
                acc[i] += band[i] * row[i + s]
    for d in range(n_sectors):
        row = out[d]
        base = prior_entering[d]
        r = rotation[d]
        s = 0
        while s + 2 <= n_sectors:     # two sectors per pass
            r0, r1 = r[s], r[s + 1]
            m0, m1 = scratch[s], scratch[s + 1]
            if s == 0:
                for i in range(n):
                    row[i] = base[i] + r0[i] * m0[i] + r1[i] * m1[i]
            else:
                for i in range(n):
                    row[i] += r0[i] * m0[i] + r1[i] * m1[i]
            s += 2
        if s < n_sectors:
            r0 = r[s]
            m0 = scratch[s]
            if s == 0:
                for i in range(n):
                    row[i] = base[i] + r0[i] * m0[i]
            else:
                for i in range(n):
                    row[i] += r0[i] * m0[i]


class MotionTables(NamedTuple):
    """The motion model of every quantised yaw-rate level, for the compiled predict.

    The translation is the same for every level; the rotation and the prior of
    the entering area are per level (see :class:`TransitionOperator`).
    """

    bands: np.ndarray           # (pairs, width, n_rings) translation diagonals
    dst: np.ndarray             # (pairs,) new sector of each band
    src: np.ndarray             # (pairs,) old sector of each band
    offset: np.ndarray          # (pairs,) ring offset of each band's first diagonal
    rotation: np.ndarray        # (levels, n_sectors, n_sectors, n_rings)
    prior_entering: np.ndarray  # (levels, n_sectors, n_rings)


@jit
def predict_level_into(out, tables, level, belief, scratch):
    """The belief after one ping interval at yaw-rate level ``level`` into ``out``."""
    factored_predict_into(out, tables.bands, tables.dst, tables.src, tables.offset,
                          tables.rotation[level], belief, tables.prior_entering[level], scratch)


# -- the combined operator -----------------------------------------------------------


@dataclass(frozen=True, eq=False)
class TransitionOperator:
    """The motion model as one linear map: new belief = M · belief + prior · e.

    Build with :meth:`build` (or the cached :func:`transition_operator`).

    Attributes
    ----------
    matrix : csr_matrix (n_cells, n_cells), M = R · T (translation first, then
        rotation; both scaled by :func:`width_ratio` where the operator was built with an
        obstacle radius) over the C-order flattened (n_sectors, n_rings) belief.
        Shared by every user of a cached operator, so its arrays are read-only.
    entering : array (n_cells,), e = 1 − row sums of M, in [0, 1]: the
        fraction of each new cell that came from no old cell.
    prior : occupancy probability given to entering area (the grid's prior: one value, or
        one per new cell).
    shape : (n_sectors, n_rings) of the belief.
    factors : (rotation (n_sectors, n_sectors, n_rings), translation matrix) with
        M[(j′, i), ·] = Σ_j rotation[j′, j, i]·T[(j, i), ·]; the compiled predict applies
        the banded translation and the per-ring sector rotation separately (the same
        map, ~3 times fewer operations than the product's CSR).
    bands : the translation as :func:`translation_bands` (bands, dst, src, offset).
    prior_entering : (n_sectors, n_rings) prior · entering, read-only.
    """

    matrix: sparse.csr_matrix
    entering: np.ndarray
    prior: float | np.ndarray
    shape: tuple[int, int]
    factors: tuple
    prior_entering: np.ndarray = field(init=False, repr=False)
    bands: tuple = field(init=False, repr=False)

    def __post_init__(self):
        for array in (self.matrix.data, self.matrix.indices, self.matrix.indptr):
            array.setflags(write=False)
        entering = np.asarray(self.entering, dtype=float)
        entering.setflags(write=False)
        object.__setattr__(self, "entering", entering)
        prior = np.broadcast_to(np.asarray(self.prior, dtype=float), self.shape)
        prior_entering = prior * entering.reshape(self.shape)
        prior_entering.setflags(write=False)
        object.__setattr__(self, "prior_entering", prior_entering)
        rotation, translation = self.factors
        rotation = np.ascontiguousarray(rotation, dtype=float)
        object.__setattr__(self, "factors", (rotation, translation))
        object.__setattr__(self, "bands", translation_bands(translation, self.shape))

    @classmethod
    def from_factors(cls, rotation_block: np.ndarray, translation: sparse.spmatrix,
                     prior: float, shape: tuple[int, int], *,
                     ratio: np.ndarray | None = None) -> TransitionOperator:
        """M = R·T with R = kron(rotation_block, I), entering = 1 − row sums (checked ≤ 1).

        With ``ratio`` (n_sectors, n_sectors, n_rings) from :func:`width_ratio`, every
        weight of R and of T that moves belief from sector j into a cell of sector j′ in
        ring i is scaled by ``ratio[j′, j, i]``, and the entering prior makes up the rest.
        """
        n_sectors, n_rings = shape
        rotation = np.asarray(rotation_block, dtype=float)[:, :, None] * np.ones(n_rings)
        if ratio is not None:
            ratio = np.asarray(ratio, dtype=float)
            if ratio.shape != (n_sectors, n_sectors, n_rings):
                raise ValueError(f"ratio has shape {ratio.shape}, expected "
                                 f"{(n_sectors, n_sectors, n_rings)}")
            rotation = rotation * ratio
            coo = sparse.coo_matrix(translation)
            dst, ring = np.divmod(coo.row, n_rings)
            scale = ratio[dst, coo.col // n_rings, ring]
            translation = sparse.csr_matrix((coo.data * scale, (coo.row, coo.col)),
                                            shape=coo.shape)
        new, old, ring = np.nonzero(rotation)
        ring_rotation = sparse.csr_matrix(
            (rotation[new, old, ring], (new * n_rings + ring, old * n_rings + ring)),
            shape=(n_sectors * n_rings, n_sectors * n_rings))
        matrix = (ring_rotation @ translation).tocsr()
        matrix.sum_duplicates()
        matrix.sort_indices()
        row_sums = np.asarray(matrix.sum(axis=1)).ravel()
        if np.any(row_sums > 1.0 + 1e-12):
            raise RuntimeError(f"transition rows sum to up to {row_sums.max():.17g} > 1: "
                               "overlap areas are inconsistent")
        entering = np.clip(1.0 - row_sums, 0.0, 1.0)
        return cls(matrix, entering, prior, shape, (rotation, translation))

    @classmethod
    def build(cls, grid: PolarGrid, interval_s: float, motion: MotionDistribution,
              obstacle_radius_m: float | None = None) -> TransitionOperator:
        """The operator for one grid, ping interval τ (s) and motion distribution; with
        ``obstacle_radius_m``, transfers into narrower sectors scaled by :func:`width_ratio`."""
        translation = translation_operator(grid, interval_s, motion.surge_m_s,
                                           motion.surge_std_m_s)
        rotation = sector_rotation(grid, interval_s, motion.yaw_rate_rad_s,
                                   motion.yaw_rate_std_rad_s)
        ratio = None if obstacle_radius_m is None else width_ratio(grid, obstacle_radius_m)
        return cls.from_factors(rotation, translation, grid.prior, grid.shape, ratio=ratio)

    def predict(self, belief: np.ndarray) -> np.ndarray:
        """Belief at the next ping, same (n_sectors, n_rings) shape (paper eq. 2)."""
        if belief.shape != self.shape:
            raise ValueError(f"belief has shape {belief.shape}, the operator expects "
                             f"{self.shape}")
        belief = np.ascontiguousarray(belief, dtype=float)
        out = np.empty(self.shape)
        factored_predict_into(out, *self.bands, self.factors[0], belief, self.prior_entering,
                              np.empty(self.shape))
        return out

    def predict_reference(self, belief: np.ndarray) -> np.ndarray:
        """Test oracle: :meth:`predict` as the CSR product M·belief + prior·entering."""
        return (self.matrix @ belief.ravel()).reshape(self.shape) + self.prior_entering


@functools.lru_cache(maxsize=64)
def transition_operator(grid: PolarGrid, interval_s: float, motion: MotionDistribution,
                        obstacle_radius_m: float | None = None) -> TransitionOperator:
    """Cached :meth:`TransitionOperator.build`: one operator per (grid, τ, motion).

    Grids hash by identity, so the cache hits only for the same grid object.

    >>> from fewbeam.mapping.grid import PolarGrid
    >>> grid = PolarGrid(np.radians([[-25, -5], [-5, 5], [5, 25]]), 2.0, 50)
    >>> op = transition_operator(grid, 0.5, MotionDistribution(2.57))
    >>> op is transition_operator(grid, 0.5, MotionDistribution(2.57))
    True
    >>> bool(np.allclose(op.predict(grid.initial_belief()), grid.prior, rtol=0, atol=1e-12))
    True
    """
    return TransitionOperator.build(grid, float(interval_s), motion, obstacle_radius_m)
