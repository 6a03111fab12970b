r"""What the belief says of the obstacles' bodies: the coverage marginal (docs/model.md §4.5).

The filtered belief (:mod:`fewbeam.mapping.update`) holds, per cell, the
evidence of that cell's own echoes.  Only an obstacle's facing side echoes, and
the rings behind it lie in its shadow: there no ping can show the body, and
the filter, which treats cells as independent, lets them fall with every
quiet ping by as much as ln η (:mod:`fewbeam.mapping.measurement`).  Yet a
disc whose nearest ring in a sector is j covers, with a probability fixed by
its geometry, the rings j + 1 … j + ⌈2a/l⌉ behind it too.  The probability
that cell c (ring i of sector s) meets an obstacle's disc grown by one ring
length l (the event ``fewbeam calibrate`` counts as occupied) is therefore
at least

.. math:: \mathrm{cov}_c = \max\Big(p_c,\; p_{s,\,i+1},\;
          \max_{1 \le d \le D} w_{s,\,i-d}\; h_s(d, r_i),\;
          \max_{s' = s \pm 1}\, \max_{0 \le d \le D} w_{s',\,i-d}\; h^\perp_{s' \to s}(d, i)\Big),
          \qquad w_{s,j} = p_{s,j}\,(1 - p_{s,j-1}),

where h_s(d, r) is the probability that a disc of radius a + l whose nearest
ring in the sector is i − d also covers ring i (:func:`coverage_table`), the
second term is the ring in front of a face (a grown disc always reaches it),
the last is a face in a neighbouring sector whose disc reaches across the
edge (:func:`coverage_lateral_table`; a 2 m disc beside the edge of
``three-fan``'s 5 m wide centre sector at 40 m lies partly in the side sector),
and w is the belief that ring j is the *nearest* ring of a face: one
obstacle's face, 1–2 m deep, takes several adjacent rings, and its body is
measured from the first.  The maximum, not a noisy-or, since the candidate
faces of one obstacle are one event, and the filtered p of the nearer rings,
not their coverage, so that a body never extends a body.

h is derived from the disc, not fitted.  Across a sector of arc width
w = r·Δθ, a disc that meets the sector has its centre's lateral offset
uniform over w + 2a: with probability w/(w + 2a) the centre lies inside the
sector and the disc spans its whole diameter 2a in range; otherwise the
centre lies a distance δ ~ U(0, a) outside, and the part inside spans the
chord 2√(a² − δ²), longer than x with probability √(1 − (x/2a)²).  The disc's
nearest point lies uniformly within ring i − d (offset U·l), so ring i is
reached when the span is at least (d − U)·l:

.. math:: h_s(d, r) = \mathrm{E}_U\Big[\tfrac{w}{w+2a}\,[\,(d-U)l \le 2a\,]
          + \tfrac{2a}{w+2a}\,\sqrt{1 - \big((d-U)l/2a\big)^2}_{+}\Big].

Into a sector narrower than the face's, the lateral term L is weighed by the
cell's own evidence, logit L' = logit L + κ (logit p − logit π) with κ the
disc's share of the cell's arc (:func:`lateral_evidence`): there the cell's
finer bearing points take the echo of the part across the edge, so its quiet
says the disc does not reach it (docs/model.md §4.5).

The decision does not read the coverage: it sums q·p over the cells its
sampled paths enter (:mod:`fewbeam.avoidance`), and a coverage would count one
obstacle once for every ring of its body a path crosses, where the filtered
belief counts it once, at the face.  The coverage is what the belief says of the sea: what
``fewbeam calibrate`` scores, and what :meth:`fewbeam.onboard.OnboardSystem.coverage`
returns.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._validate import check_range
from .grid import PolarGrid
from .update import logit

UNIFORM_POINTS = 16
"""Midpoint quadrature over the face's offset U within its ring."""
LATERAL_POINTS = 64
"""Midpoint quadrature over the centre's lateral offset across the neighbouring sector."""


def body_rings(obstacle_radius_m: float, cell_length_m: float) -> int:
    """D = ⌈2a/l⌉: the rings behind its nearest one that a disc of radius a may still cover."""
    return math.ceil(2.0 * obstacle_radius_m / cell_length_m)


def body_extent_table(grid: PolarGrid, obstacle_radius_m: float) -> np.ndarray:
    """h: (D + 1, n_sectors, n_rings), h[d, s, i] = P(ring i is covered | the disc's nearest
    ring in sector s is i − d); h[0] = 1 and D = ⌈2a/l⌉, beyond which a disc reaches no ring.

    ``obstacle_radius_m`` (a) is the radius the vehicle assumes, m; 0 gives D = 0 (no body).
    """
    check_range("obstacle_radius_m", obstacle_radius_m, 0.0, 100.0, unit=" m")
    a = float(obstacle_radius_m)
    length = float(grid.cell_length_m)
    depth = body_rings(a, length)
    table = np.ones((depth + 1,) + grid.shape)
    if depth == 0:
        return table
    width = grid.ring_centres_m[None, :] * np.asarray(grid.sector_widths_rad)[:, None]
    inside = width / (width + 2.0 * a)                               # (S, N)
    u = (np.arange(UNIFORM_POINTS) + 0.5) / UNIFORM_POINTS
    for d in range(1, depth + 1):
        span = (d - u) * length / (2.0 * a)                          # (d − U)·l / 2a
        full = np.mean(span <= 1.0)
        chord = np.mean(np.sqrt(np.clip(1.0 - span * span, 0.0, None)))
        table[d] = inside * full + (1.0 - inside) * chord
    return table


def coverage_table(grid: PolarGrid, obstacle_radius_m: float) -> np.ndarray:
    """The body table of the event the coverage predicts: a cell meets an obstacle's disc
    grown by one ring length (what ``fewbeam calibrate`` counts as occupied), i.e.
    :func:`body_extent_table` for a disc of radius a + l."""
    check_range("obstacle_radius_m", obstacle_radius_m, 0.0, 100.0, unit=" m")
    return body_extent_table(grid, float(obstacle_radius_m) + float(grid.cell_length_m))


def lateral_extent_table(grid: PolarGrid, obstacle_radius_m: float) -> np.ndarray:
    """h⊥: (D + 1, n_sectors, 2, n_rings), h⊥[d, s, k, i] = P(cell (s, i) meets the disc | its
    nearest point lies in the neighbouring sector, to starboard (k = 0, sector s − 1) or to
    port (k = 1, sector s + 1), and its nearest ring there is i − d); 0 where there is no
    neighbour.

    A disc of radius a whose nearest point is in sector s′ has its centre on that point's
    bearing, at an angle α from the edge shared with s uniform over [γ, γ + Δθ′] (γ the angle
    of a gap between the two, Δθ′ the width of s′), and at range ρ = (j + U)·l + a, its
    nearest point uniform within ring j = i − d (offset U·l).  The edge is a ray from the
    vehicle: the centre lies e = ρ sin α from it, so the disc reaches into s when e < a, and
    the part inside s spans the ranges of its chord on that ray, ρ cos α ± √(a² − e²)
    (nearer and farther points of that part lie on the ray).  Ring i is met when the chord
    overlaps [i·l, (i + 1)·l].  Only the adjacent sectors: a disc that spans a whole sector
    is counted in it, not beyond.
    """
    check_range("obstacle_radius_m", obstacle_radius_m, 0.0, 100.0, unit=" m")
    a = float(obstacle_radius_m)
    length = float(grid.cell_length_m)
    depth = body_rings(a, length)
    n_sectors, n_rings = grid.shape
    table = np.zeros((depth + 1, n_sectors, 2, n_rings))
    if a == 0.0:
        return table
    edges = np.asarray(grid.sector_edges_rad)
    ring = np.arange(n_rings)[:, None, None]                          # i
    u = ((np.arange(UNIFORM_POINTS) + 0.5) / UNIFORM_POINTS)[None, None, :]
    v = ((np.arange(LATERAL_POINTS) + 0.5) / LATERAL_POINTS)[None, :, None]
    for s in range(n_sectors):
        for k, other in ((0, s - 1), (1, s + 1)):
            if not 0 <= other < n_sectors:
                continue
            gap = edges[s, 0] - edges[other, 1] if k == 0 else edges[other, 0] - edges[s, 1]
            alpha = float(gap) + v * (edges[other, 1] - edges[other, 0])          # (1, M, 1)
            for d in range(depth + 1):
                centre = (ring - d + u) * length + a                  # (N, 1, U), ring j = i − d
                e = centre * np.sin(alpha)
                foot = centre * np.cos(alpha)
                half = np.sqrt(np.clip(a * a - e * e, 0.0, None))
                met = ((e < a) & (foot - half < (ring + 1) * length)
                       & (foot + half > ring * length) & (ring - d >= 0))
                table[d, s, k] = met.mean(axis=(1, 2))
    return table


def coverage_lateral_table(grid: PolarGrid, obstacle_radius_m: float) -> np.ndarray:
    """The lateral table of the event the coverage predicts (a disc grown by one ring length),
    as :func:`coverage_table` is the body table's: :func:`lateral_extent_table` for radius
    a + l."""
    check_range("obstacle_radius_m", obstacle_radius_m, 0.0, 100.0, unit=" m")
    return lateral_extent_table(grid, float(obstacle_radius_m) + float(grid.cell_length_m))


class LateralEvidence(NamedTuple):
    """What weighs the lateral term by the receiving cell's own evidence (:func:`coverage`)."""

    log_prior_odds: np.ndarray  # (n_sectors, n_rings) ln(π / (1 − π)) of each cell
    share: np.ndarray           # (n_sectors, 2, n_rings) κ ∈ [0, 1], the exponent of a cell's
    #                             evidence against a disc from the neighbour k (as h⊥'s k)


def lateral_evidence(grid: PolarGrid, obstacle_radius_m: float) -> LateralEvidence:
    """The cells' prior log odds, and the share κ of a cell's own evidence in its lateral term.

    κ[s, k, i] = min(1, (a + l) / (r_i·Δθ_s)) where sector s is narrower than its neighbour k,
    else 0: the largest share of the cell's arc (ring centre r_i, sector width Δθ_s) that the
    part of a disc grown by one ring length l reaching across the edge can span (its chord
    lies within a + l of the edge), where the cell's bearing points are finer than the
    neighbour's, so that its own beam's echo of that part is not explained by the
    neighbour's face (docs/model.md §4.5).  ``obstacle_radius_m`` is a.
    """
    check_range("obstacle_radius_m", obstacle_radius_m, 0.0, 100.0, unit=" m")
    reach = float(obstacle_radius_m) + float(grid.cell_length_m)
    widths = np.asarray(grid.sector_widths_rad, dtype=float)
    n_sectors = widths.size
    share = np.zeros((n_sectors, 2, grid.n_rings))
    arc_share = np.minimum(1.0, reach / (grid.ring_centres_m[None, :] * widths[:, None]))
    for s in range(n_sectors):
        for k, other in ((0, s - 1), (1, s + 1)):
            if 0 <= other < n_sectors and widths[s] < widths[other] * (1.0 - 1e-9):
                share[s, k] = arc_share[s]
    return LateralEvidence(logit(grid.prior_cells), share)


def coverage_tables(grid: PolarGrid, obstacle_radius_m: float
                    ) -> tuple[np.ndarray, np.ndarray, LateralEvidence]:
    """(:func:`coverage_table`, :func:`coverage_lateral_table`, :func:`lateral_evidence`):
    what :func:`coverage` takes, for the event ``fewbeam calibrate`` scores."""
    return (coverage_table(grid, obstacle_radius_m),
            coverage_lateral_table(grid, obstacle_radius_m),
            lateral_evidence(grid, obstacle_radius_m))


class CoverageTerms(NamedTuple):
    """The candidates of which the coverage is the largest (:func:`coverage_terms`), each of
    the belief's shape."""

    own: np.ndarray             # p_i: the cell's own belief
    behind: np.ndarray          # p_{i+1}: a face in the ring just behind reaches ring i
    body: np.ndarray            # max_d w_{i−d}·h[d]: the body behind a nearer face
    lateral: np.ndarray         # (2, ...) the largest L (or L') from the neighbour to
    #                             starboard, to port: 0 where not counted


def coverage_terms(belief: np.ndarray, table: np.ndarray, lateral: np.ndarray | None = None,
                   evidence: LateralEvidence | None = None) -> CoverageTerms:
    """The terms of :func:`coverage`, apart: which one sets a cell's coverage, and how
    calibrated each is, is what ``python -m benchmarks.belief terms`` measures."""
    belief = np.asarray(belief, dtype=float)
    if belief.shape[-2:] != table.shape[1:]:
        raise ValueError(f"belief of cells {belief.shape[-2:]} and a table for "
                         f"{table.shape[1:]}: not the same grid")
    n = belief.shape[-1]
    nearest = belief.copy()                       # w_j = p_j (1 − p_{j−1})
    nearest[..., 1:] *= 1.0 - belief[..., :-1]
    body = np.zeros_like(belief)
    for d in range(1, min(table.shape[0], n)):
        np.maximum(body[..., d:], nearest[..., :n - d] * table[d, :, d:], out=body[..., d:])
    behind = np.zeros_like(belief)
    behind[..., :-1] = belief[..., 1:]
    sides = np.zeros((2,) + belief.shape)
    if lateral is not None:
        if lateral.shape[1] != belief.shape[-2] or lateral.shape[3] != n:
            raise ValueError(f"belief of cells {belief.shape[-2:]} and a lateral table for "
                             f"{(lateral.shape[1], lateral.shape[3])}: not the same grid")
        if evidence is not None and evidence.share.shape != (belief.shape[-2], 2, n):
            raise ValueError(f"belief of cells {belief.shape[-2:]} and lateral evidence for "
                             f"{evidence.share.shape[::2]}: not the same grid")
        for k in (0, 1):                          # the neighbour to starboard, to port
            here, there = (slice(1, None), slice(None, -1)) if k == 0 else \
                (slice(None, -1), slice(1, None))
            reach = sides[k]                      # the largest L from that neighbour
            for d in range(min(lateral.shape[0], n)):
                np.maximum(reach[..., here, d:], nearest[..., there, :n - d]
                           * lateral[d, here, k, d:], out=reach[..., here, d:])
            if evidence is not None:
                sides[k] = _weigh_by_evidence(reach, belief, evidence.log_prior_odds,
                                              evidence.share[:, k])
    return CoverageTerms(belief.copy(), behind, body, sides)


def coverage(belief: np.ndarray, table: np.ndarray, lateral: np.ndarray | None = None,
             evidence: LateralEvidence | None = None) -> np.ndarray:
    """The coverage marginal of ``belief`` (..., n_sectors, n_rings) with the body table
    ``table`` (:func:`coverage_table`, or :func:`body_extent_table` for another disc).

    ``lateral`` (:func:`coverage_lateral_table`; None: not counted) adds the faces of the
    neighbouring sectors whose discs reach across the edge; with ``evidence``
    (:func:`lateral_evidence`; None: the table alone) the largest such term L from each
    neighbour is weighed by the cell's own evidence, its log odds less its prior's, times
    its share κ against that neighbour: logit L' = logit L + κ·(logit p − logit π).

    Per cell i of a sector: the largest of its own belief p_i; the belief of the ring just
    behind it, p_{i+1} (a disc whose nearest point lies in ring i + 1, grown by one ring
    length, reaches ring i); for every d ≤ D, w'_{i−d}·lateral[d, ·, k, i] of the
    neighbour k; and, for every d ≤ D, w_{i−d}·h[d, ·, i] with
    w_j = p_j·(1 − p_{j−1}) the belief that ring j is the *nearest* ring of a face: the
    joint explanation of a ping puts one obstacle's face, 1–2 m deep in range, in several
    adjacent rings, and its body is measured from the first of them
    (:func:`coverage_terms`: each apart).

    >>> from fewbeam.mapping.grid import PolarGrid
    >>> grid = PolarGrid(np.array([[-0.1, 0.1]]), 1.0, 10)
    >>> p = np.full(grid.shape, 0.01); p[0, 3] = 0.98
    >>> c = coverage(p, body_extent_table(grid, 1.0))
    >>> c[0, :2].tolist() == [0.01] * 2, float(c[0, 2]), bool(c[0, 4] > 0.9), float(c[0, 6])
    (True, 0.98, True, 0.01)
    """
    terms = coverage_terms(belief, table, lateral, evidence)
    out = np.maximum(np.maximum(terms.own, terms.behind), terms.body)
    return np.maximum(out, terms.lateral.max(axis=0))


def _weigh_by_evidence(reach: np.ndarray, belief: np.ndarray, log_prior_odds: np.ndarray,
                       share: np.ndarray) -> np.ndarray:
    """L' = L·e / (L·e + 1 − L), e = exp(κ·(logit p − logit π)): Bayes' rule with the cell's
    odds over its prior, tempered by its share κ, as the likelihood ratio of its being met."""
    p = np.clip(belief, 1e-300, 1.0 - 1e-16)           # (wider than logit's: any input)
    log_ratio = share * (np.log(p) - np.log1p(-p) - log_prior_odds)
    weighed = reach * np.exp(np.clip(log_ratio, -700.0, 700.0))
    rest = weighed + (1.0 - reach)              # 0 only where L = 1: certain, whatever p
    return np.divide(weighed, rest, out=np.ones_like(reach), where=rest > 0.0)
