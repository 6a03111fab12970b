r"""Measurement model: the evidence one ping gives about every cell (paper §II-B).

For cell c the two hypotheses are

* H0 — no obstacle in c: every bin of every beam holds background only
  (reverberation + noise), with exponentially distributed intensity of mean
  B_{b,k} (the same speckle statistics the simulator uses);
* H1 — part of an obstacle covers c.  With probability 1 − η(c) its facing
  surface — what echoes — is in c: a scatterer of the assumed target
  strength TS at an unknown position, uniform over the cell, whose mean echo
  E_{b,k}(R, φ) enters the bins its pulse overlaps in every beam b through
  that beam's two-way pattern at its bearing φ (Rayleigh, Swerling I: bin
  intensity exponential with mean B + E).  With probability η(c) c holds the
  obstacle's body behind a facing surface that lies in a nearer cell, and
  c's bins show what they would show were c empty.

Writing x = z/B and s = E/B, the log-likelihood ratio of one position is

.. math::  \ell(R, φ) = \sum_{b,k} \Big[ \frac{s_{b,k}}{1 + s_{b,k}}\,x_{b,k}
           - \ln(1 + s_{b,k}) \Big],

the unknown position is integrated out over a quadrature of the cell,
Λ_c = ln (1/Q) Σ_q e^{ℓ_q}, and the body term gives

.. math::  \tilde Λ_c = \ln\big[(1 − η_c)\,e^{Λ_c} + η_c\big] \;\ge\; \ln η_c :

no ping, however faded, is stronger evidence against an obstacle than ln η.

**Explaining a ping jointly** (``explanation="joint"``, the default).  The ping is
explained by a set S of obstacles chosen greedily: while some cell's posterior log-odds
ω_c + Λ̃_c (ω from the vehicle's *predicted* belief) is positive, the largest joins S and
its echo — its quadrature points' SNRs weighted by their likelihood — becomes part of
the background of the bins it enters, where the cells that share them are evaluated
again.  Each cell's LLR is its Λ̃ given S (given S less itself for the cells of S), so
a cell whose echo a chosen obstacle already explains pays for the energy it would add.

**The pairwise approximation** (``explanation="pairwise"``).  Under H0 the ping may still hold
the echo of one obstacle in a neighbouring cell k whose echo shares bins with
c's (all sectors of rings i−1, i, i+1, and the guard sectors outside the fan),
each with the odds o_k = p_k/(1 − p_k) of the vehicle's *predicted* belief
(the guard sectors, never mapped, with the prior's odds).  Under H1 the same
neighbour may be present as well, and two echoes in shared bins are at least as
likely as the louder alone.  With L = e^{Λ̃}, L_k⁺ = max(L_k, 1),
X_c = Σ_k o_k L_k⁺ and O_c = Σ_k o_k:

.. math::  \mathrm{LLR}_c = \begin{cases}
           \ln \max\big(L_c (1 + O_c),\; L_c + X_c\big) - \ln(1 + X_c) & Λ̃_c \ge 0 \\
           Λ̃_c & Λ̃_c < 0 \end{cases}

so positive evidence that a believed neighbour explains better is discounted
towards zero — never below it — and a neighbour that the belief has cleared
explains nothing.  docs/model.md §4.2 derives it.  Everything is evaluated
with the vehicle's *estimated* environment and assumed TS; only the received
levels come from the (true) simulation.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy.special import logsumexp

from .._validate import check_range
from ..sonar import PingSimulator
from .coverage import body_rings
from .grid import DEFAULT_PRIOR, PolarGrid, disc_cover_area_m2, occupancy_prior
from .llr import (
    MAX_PICKS,
    NEIGHBOUR_RINGS,
    LLRLayout,
    LLRScratch,
    llr_into,
    new_llr_scratch,
    prepare_llr,
)

BEARING_POINTS = 4
"""Quadrature points across a sector's width for the unknown bearing."""

RANGE_POINTS = 2
"""Quadrature points along a ring for the unknown range within the cell."""

LLR_LIMIT = 50.0
"""Numerical bound on |LLR| of one ping in one cell, nats: beyond the log-odds
limit (23), so it changes no belief; it keeps extreme levels from overflowing.
Behind a face heard in a nearer ring the model bounds negative evidence itself
(at ln η ≥ −3.3 on the default grids); in open water a quiet ping may reach it."""

GUARD_SPAN_DEG = 40.0
"""Azimuth span of the guard sector on each side of the fan, degrees.

Obstacles beyond the fan's edges are heard through the outer beams' pattern
skirts and side lobes.  A guard sector on each side, never mapped, lets such
an echo be explained by an obstacle outside rather than put inside
(docs/model.md §4.2).  40° beyond the edge every preset beam's two-way
pattern is at least 40 dB below its peak (measured: 40.8 dB for ``three``,
47.7 for ``three-fan``, 69.8 for ``single``), so that an obstacle farther out
is not heard above the background at the ranges that matter."""

DEFAULT_OBSTACLE_RADIUS_M = 2.0
"""Obstacle radius the measurement model assumes (the body probability η)."""

EXPLANATIONS = ("joint", "pairwise")
"""How a ping's evidence is shared between the cells that could have made it.

``joint`` (the default): the ping is explained by a set of obstacles chosen greedily by
posterior odds, and each cell's LLR is conditional on the others (docs/model.md §4.2);
``pairwise``: the former approximation, at most one other obstacle in a cell's window of
three rings, with two echoes taken as at least as likely as the louder alone."""


def _beam_taps(beam: np.ndarray, n_t: int) -> np.ndarray:
    """(S, 1, T, N): the indices among the B·T taps of beam ``beam`` (S, N)'s T taps."""
    return beam[:, None, None, :] * n_t + np.arange(n_t)[None, None, :, None]


def guard_offsets(bearing_points: int, range_points: int) -> np.ndarray:
    """Where a guard's quadrature points lie across its span, as a share of it counted from
    the fan's edge outward: (P, U), P·U distinct bearings (a point of range point u at
    (U·p + U − 1 − u + ½)/(P·U)).

    Both guards use the same offsets from their fan edge, so the measurement model is
    mirror-symmetric about the bow.  The bearing nearest the edge goes with the far range
    point: of the two orders that keep the symmetry, the one chosen on development maps
    (campaign seed 1000; docs/model.md §4.2)."""
    p = np.arange(bearing_points)[:, None]
    u = np.arange(range_points)[None, :]
    return (range_points * p + (range_points - 1 - u) + 0.5) / (bearing_points * range_points)


def body_probability(ranges_m, sector_width_rad, cell_length_m, obstacle_radius_m):
    """η: P(a cell covered by an obstacle holds none of its echoing face), per cell.

    A disc of radius a covers a cell of depth l and width w = R·Δθ when its
    centre lies in their Minkowski sum, of area l·w + 2a(l + w) + πa²; the cell
    holds part of the disc's facing half-circle (length πa, every orientation
    alike) when the centre lies within the Minkowski sum of that curve and
    the cell, of area l·w + πa·(2/π)(l + w) = l·w + 2a(l + w).  The rest, πa²,
    is where the disc covers the cell with its body only.
    """
    a = float(obstacle_radius_m)
    w = np.asarray(ranges_m, dtype=float)[None, :] * np.asarray(sector_width_rad)[:, None]
    return math.pi * a * a / disc_cover_area_m2(w, cell_length_m, a)


class MeasurementModel:
    """Per-cell log-likelihood ratios of a ping, for one grid, sonar and estimated sea.

    Parameters
    ----------
    grid : the polar grid.
    estimate : a :class:`~fewbeam.sonar.PingSimulator` of the same sonar in the
        vehicle's *estimated* environment (its background is the vehicle's
        expectation of reverberation + noise).
    target_strength_db : the target strength the vehicle assumes for obstacles, dB.
    obstacle_radius_m : the obstacle radius the vehicle assumes (body probability η).
    guard_span_deg : azimuth span of the guard sector beyond each edge of the fan
        (:data:`GUARD_SPAN_DEG`; 0: no guards).
    bearing_points, range_points : quadrature sizes (see module constants).
    explanation : how a ping's evidence is shared between cells (:data:`EXPLANATIONS`).
    obstacle_density_per_m2 : with the joint explanation, each guard cell's prior is
        :func:`~fewbeam.mapping.grid.occupancy_prior` of its size at this density, as the
        scenario's grid cells' are; None: the grid's prior (:data:`DEFAULT_PRIOR` where the
        grid's differs per cell), as the pairwise explaining away always takes it.

    The model's sectors are the grid's, then the starboard and the port guard.
    All the geometry — which bins each hypothetical echo enters, with which
    SNR, in which beam — is precomputed here; a ping costs a gather, a product,
    a log-sum-exp and the explaining away.

    Attributes
    ----------
    g : (S·P·U, B·T, N) weights s/(1 + s) of every quadrature point (sector ×
        bearing point × range point), tap (beam × bin of the pulse) and ring;
        S counts the guard sectors.
    const : (S, P·U, N) −Σ ln(1 + s) of every quadrature point.
    gather : (U, B·T, N) index of each tap in the flattened (B, K) intensity.
    first_bin : (N, U) first bin each range point's pulse enters (unclipped).
    inv_background : (B, K) 1 / mean background intensity, 1/µPa².
    quadrature_shape : (S, P, U) sectors, bearing points, range points.
    n_mapped : the grid's sectors (the first ``n_mapped`` of S).
    log_q : ln of the quadrature size.
    log_prior_odds : ln(π / (1 − π)), the guards' odds in the pairwise explaining away.
    guard_log_odds : (S − n_mapped, N) each guard ring's prior log odds in the joint
        explanation (``log_prior_odds`` everywhere without ``obstacle_density_per_m2``).
    log_body, log_face : (S, N) ln η and ln(1 − η).
    n_front : rings within the obstacle's depth 2a: where its face may lie nearer than a
        cell its body covers.
    informative : (N,) rings a ping can say anything about (bool).
    face_heard : (N,) rings whose every range point a ping hears (bool): nearer than
        these, at the blanking range, a face is never a candidate for a body behind it.
    """

    def __init__(self, grid: PolarGrid, estimate: PingSimulator, *, target_strength_db: float,
                 obstacle_radius_m: float = DEFAULT_OBSTACLE_RADIUS_M,
                 guard_span_deg: float = GUARD_SPAN_DEG,
                 bearing_points: int = BEARING_POINTS, range_points: int = RANGE_POINTS,
                 explanation: str = "joint", obstacle_density_per_m2: float | None = None):
        check_range("target_strength_db", target_strength_db, -80.0, 40.0, unit=" dB")
        check_range("obstacle_radius_m", obstacle_radius_m, 0.0, 100.0, unit=" m")
        check_range("guard_span_deg", guard_span_deg, 0.0, 90.0, unit="°")
        check_range("bearing_points", bearing_points, 1, 64)
        check_range("range_points", range_points, 1, 64)
        if explanation not in EXPLANATIONS:
            raise ValueError(f"explanation must be one of {', '.join(EXPLANATIONS)}; "
                             f"got {explanation!r}")
        self.explanation = explanation
        self._options = dict(target_strength_db=target_strength_db,
                             obstacle_radius_m=obstacle_radius_m, guard_span_deg=guard_span_deg,
                             bearing_points=bearing_points, range_points=range_points,
                             explanation=explanation,
                             obstacle_density_per_m2=obstacle_density_per_m2)
        self.grid = grid
        self.estimate = estimate
        self.target_strength_db = float(target_strength_db)
        self.obstacle_radius_m = float(obstacle_radius_m)
        sim = estimate
        n_mapped, n_rings = grid.shape
        n_beams, n_bins = sim.background.shape
        m = sim.sonar.samples_per_resolution

        # Sectors: the grid's, then a guard beyond each edge of the fan.
        edges = grid.sector_edges_rad
        span = math.radians(guard_span_deg)
        if span > 0.0:
            low, high = float(edges[:, 0].min()), float(edges[:, 1].max())
            guards = np.array([[max(low - span, -math.pi), low],
                               [high, min(high + span, math.pi)]])
            edges = np.vstack([edges, guards])
        n_sectors = edges.shape[0]
        self.n_mapped = n_mapped

        # Quadrature bearings (S, P, U): midpoints of P sub-sectors, the same for each range
        # point.  A guard's P·U points interleave P·U distinct bearings across its span,
        # counted from the fan's edge outward in both guards, so that the model is the mirror
        # image of itself about the bow; the bearing nearest the fan's edge goes with the far
        # range point (docs/model.md §4.2).
        lo, hi = edges[:, 0], edges[:, 1]
        frac = np.empty((n_sectors, bearing_points, range_points))
        frac[:n_mapped] = ((np.arange(bearing_points) + 0.5) / bearing_points)[None, :, None]
        if n_sectors > n_mapped:
            from_edge = guard_offsets(bearing_points, range_points)
            frac[n_mapped] = 1.0 - from_edge          # the starboard guard: its edge is high
            frac[n_mapped + 1:] = from_edge           # the port guard: its edge is low
        bearing = lo[:, None, None] + (hi - lo)[:, None, None] * frac
        frac_u = (np.arange(range_points) + 0.5) / range_points
        r_lo = grid.ring_edges_m[:-1]
        ranges = r_lo[:, None] + grid.cell_length_m * frac_u[None, :]          # (N, U)

        # Echo of a point of the assumed TS at each range, and the bins it enters:
        # the pulse occupies [R, R + c·τ/2), i.e. m bins plus one straddled.
        ts = 10.0 ** (self.target_strength_db / 10.0)
        e0 = sim.source_intensity * ts * sim.two_way_propagation(np.maximum(ranges, 1.0))
        pos = (ranges - sim.bin_edges_m[0]) / sim.bin_length_m
        first = np.floor(pos).astype(np.intp)
        frac = pos - first
        taps = np.arange(m + 1)
        bins = first[..., None] + taps                                          # (N, U, T)
        weight = np.ones(bins.shape)
        weight[..., 0] = 1.0 - frac
        weight[..., m] = frac
        valid = (bins >= 0) & (bins < n_bins) & (ranges[..., None] >= sim.sonar.min_range_m)
        weight = np.where(valid, weight, 0.0)
        bins = np.clip(bins, 0, n_bins - 1)                               # (N, U, T)
        self.first_bin = first                            # (N, U), unclipped: may be < 0 or ≥ K

        # Pattern gain of every beam at every quadrature bearing: (S, P, U, B).
        gain = np.stack([beam.intensity(bearing, 0.0) for beam in sim.sonar.beams], axis=-1)
        background = np.asarray(sim.background)                                  # (B, K)
        bg = background[:, bins]                                          # (B, N, U, T)
        # SNR of each hypothetical position in each beam and bin: (S, P, B, N, U, T)
        snr = (gain.transpose(0, 1, 3, 2)[:, :, :, None, :, None]
               * (e0[:, :, None] * weight)[None, None, None] / bg[None, None])
        # ℓ = Σ_{b,t} g·x − Σ_{b,t} ln(1+s), with g = s/(1+s)
        g = snr / (1.0 + snr)
        const = -np.log1p(snr).sum(axis=(2, 5))                                 # (S, P, N, U)
        # Arrange for one batched product per ping: rows (S·P·U) × taps (B·T) × rings N.
        self.g = np.ascontiguousarray(
            g.transpose(0, 1, 4, 2, 5, 3).reshape(n_sectors * bearing_points * range_points,
                                                   n_beams * (m + 1), n_rings))
        self.const = np.ascontiguousarray(
            const.transpose(0, 1, 3, 2).reshape(n_sectors, bearing_points * range_points, n_rings))
        self.inv_background = 1.0 / background
        # gather index into the flattened (B, K) intensity for taps (B·T) × rings N × U
        flat = (np.arange(n_beams)[:, None, None, None] * n_bins
                + bins.transpose(1, 2, 0)[None])                          # (B, U, T, N)
        self.gather = np.ascontiguousarray(
            flat.transpose(1, 0, 2, 3).reshape(range_points, n_beams * (m + 1), n_rings))
        self.quadrature_shape = (n_sectors, bearing_points, range_points)
        self.log_q = math.log(bearing_points * range_points)
        self.informative = np.any(weight > 0.0, axis=(1, 2))                    # rings with data
        # rings every range point of which is heard: where an obstacle's face can be ruled out
        self.face_heard = np.all(np.any(weight > 0.0, axis=2), axis=1)
        prior = float(grid.prior) if np.ndim(grid.prior) == 0 else DEFAULT_PRIOR
        self.log_prior_odds = math.log(prior / (1.0 - prior))
        centre = 0.5 * (grid.ring_edges_m[:-1] + grid.ring_edges_m[1:])
        eta = body_probability(centre, hi - lo, grid.cell_length_m, self.obstacle_radius_m)
        eta = np.clip(eta, 1e-12, 1.0 - 1e-12)
        self.log_body = np.log(eta)
        self.log_face = np.log1p(-eta)
        self.n_front = max(1, body_rings(self.obstacle_radius_m, grid.cell_length_m))
        self.guard_log_odds = np.full((n_sectors - n_mapped, n_rings), self.log_prior_odds)
        if obstacle_density_per_m2 is not None and explanation == "joint":
            guard = occupancy_prior(hi[n_mapped:] - lo[n_mapped:], grid.cell_length_m, n_rings,
                                    obstacle_density_per_m2, self.obstacle_radius_m)
            self.guard_log_odds = np.log(guard) - np.log1p(-guard)
        self._layout = None                   # the compiled kernel's layout, on first use

    def variant(self, **changes) -> MeasurementModel:
        """A model of the same grid and estimated sea with some options changed, e.g.
        ``variant(explanation="pairwise")`` or ``variant(bearing_points=16)``."""
        return MeasurementModel(self.grid, self.estimate, **{**self._options, **changes})

    def layout(self) -> tuple[LLRLayout, LLRScratch]:
        """The compiled LLR's layout (built once per model) and a scratch of its own.

        Every call returns new scratch arrays, so that each user (an onboard
        system, an episode, a thread) has its own.
        """
        if self._layout is None:
            self._layout = prepare_llr(self, LLR_LIMIT)
        layout, scratch = self._layout
        return layout, new_llr_scratch(scratch)

    def _belief(self, belief) -> np.ndarray:
        if belief is None:
            return self.grid.initial_belief()
        belief = np.ascontiguousarray(belief, dtype=float)
        if belief.shape != self.grid.shape:
            raise ValueError(f"belief shape {belief.shape} does not match the grid's "
                             f"{self.grid.shape}")
        return belief

    def log_likelihood_ratio(self, level_db: np.ndarray, belief=None) -> np.ndarray:
        """LLR = ln p(z | occupied) − ln p(z | empty) for every cell, shape grid.shape.

        ``level_db`` is one ping's received levels, shape (n_beams, n_bins),
        dB re 1 µPa; values must be finite (±200 dB is fine).  ``belief`` is the
        predicted belief the ping is explained against (default: the prior).
        """
        return self.llr_from_intensity(10.0 ** (0.1 * np.asarray(level_db, dtype=float)), belief)

    def llr_from_intensity(self, intensity: np.ndarray, belief=None) -> np.ndarray:
        """As :meth:`log_likelihood_ratio`, from linear intensity (µPa²) — no dB round trip.

        The compiled kernel of the onboard step (:mod:`fewbeam.mapping.llr`).
        """
        if intensity.shape != self.inv_background.shape:
            raise ValueError(f"ping shape {intensity.shape} does not match the sonar's "
                             f"{self.inv_background.shape} (beams, bins)")
        out = np.empty(self.grid.shape)
        llr_into(out, np.ascontiguousarray(intensity, dtype=float), self._belief(belief),
                 *self.layout())
        return out

    def _face_and_body(self, intensity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Λ of every sector (guards last) and ring, and the body term ln η + min(0, F) with
        F the largest Λ of the ``n_front`` nearer rings where a face may be heard (NumPy)."""
        x = (intensity * self.inv_background).ravel()
        n_sectors, n_p, n_u = self.quadrature_shape
        taps = x[self.gather]                                                   # (U, B·T, N)
        g = self.g.reshape(n_sectors * n_p, n_u, *taps.shape[1:])
        ell = np.einsum("kutn,utn->kun", g, taps)                               # (S·P, U, N)
        ell = ell.reshape(n_sectors, n_p * n_u, -1) + self.const
        peak = ell.max(axis=1)
        lam = peak + np.log(np.exp(ell - peak[:, None, :]).sum(axis=1)) - self.log_q  # Λ
        near = np.full(lam.shape, -np.inf)          # the largest Λ of the n_front nearer rings
        face = np.where(self.face_heard, lam, -np.inf)         # (where a face may be heard)
        for j in range(1, min(self.n_front, lam.shape[1] - 1) + 1):
            near[:, j:] = np.maximum(near[:, j:], face[:, :-j])
        return lam, self.log_body + np.minimum(near, 0.0)

    def own_evidence(self, intensity: np.ndarray) -> np.ndarray:
        """Λ̃ of every sector (guards last) and ring, before explaining away (NumPy)."""
        lam, body = self._face_and_body(intensity)
        return np.logaddexp(self.log_face + lam, body)

    def llr_reference(self, intensity: np.ndarray, belief=None) -> np.ndarray:
        """Test oracle: :meth:`llr_from_intensity` in NumPy and float64."""
        if self.explanation == "joint":
            llr, _ = self._explain_jointly(intensity, self._belief(belief))
        else:
            llr = self._explain_away(self.own_evidence(intensity), self._belief(belief))
        np.minimum(llr, LLR_LIMIT, out=llr)
        np.maximum(llr, -LLR_LIMIT, out=llr)
        llr *= self.informative                 # no data, no evidence
        return llr

    @functools.cached_property
    def _joint_tables(self) -> tuple[np.ndarray, np.ndarray]:
        """The point hypotheses' SNR per (sector, point, tap, ring) and each tap's bin per
        (point, tap, ring), for :meth:`_explain_jointly` (built once)."""
        n_sectors, n_p, n_u = self.quadrature_shape
        g = self.g.reshape(n_sectors, n_p * n_u, *self.g.shape[1:])
        gather = np.stack([self.gather[q % n_u] for q in range(n_p * n_u)])
        return g / np.clip(1.0 - g, 1e-300, None), gather

    @functools.cached_property
    def direct_tables(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each cell's point hypotheses in the beam that hears it loudest: the weights
        s/(1 + s) (S, Q, T, N) and −Σ ln(1 + s) (S, Q, N) of that beam's taps, and that
        beam (S, N) (built once); its taps are b·T … b·T + T − 1 of the B·T.

        The loudest beam of cell (s, n) is the one whose taps' SNR, summed over the cell's
        quadrature points, is largest: the sector's own beam inside the fan, the nearer
        side beam's skirt in a guard.  :meth:`direct_support` and the compiled kernel
        (:func:`~fewbeam.mapping.llr.prepare_llr`) read these.
        """
        snr, _ = self._joint_tables                                          # (S, Q, BT, N)
        n_sectors, n_q, n_taps, n_rings = snr.shape
        n_beams = self.inv_background.shape[0]
        n_t = n_taps // n_beams
        per_beam = snr.reshape(n_sectors, n_q, n_beams, n_t, n_rings).sum(axis=(1, 3))
        loud = per_beam.argmax(axis=1)                                          # (S, N)
        tap = np.broadcast_to(_beam_taps(loud, n_t), (n_sectors, n_q, n_t, n_rings))
        s_own = np.take_along_axis(snr, tap, axis=2)
        return s_own / (1.0 + s_own), -np.log1p(s_own).sum(axis=2), loud

    def direct_support(self, intensity: np.ndarray) -> np.ndarray:
        """(S, N) bool: the cells whose loudest beam alone argues for a point there, Λ over
        that beam's taps only > 0 given no other echo (NumPy)."""
        g, const, loud = self.direct_tables
        _, gather = self._joint_tables                                        # (Q, BT, N)
        n_t = g.shape[2]
        index = np.take_along_axis(gather[None], _beam_taps(loud, n_t), axis=2)  # (S, Q, T, N)
        x = (intensity * self.inv_background).ravel()
        ell = const + np.einsum("sqtn,sqtn->sqn", g, x[index])
        return logsumexp(ell, axis=1) - self.log_q > 0.0

    def explanation_set(self, intensity: np.ndarray, belief=None) -> list[tuple[int, int]]:
        """The cells (sector, ring) of the set S that explains a ping (the joint explanation's
        NumPy oracle), in the order they joined it; sectors ``n_mapped`` and ``n_mapped + 1``
        are the starboard and the port guard.  For diagnostics: which hypothesis took an
        echo."""
        if self.explanation != "joint":
            raise ValueError(f"explanation {self.explanation!r} chooses no set of obstacles; "
                             "the joint explanation does")
        return self._explain_jointly(intensity, self._belief(belief))[1]

    def _explain_jointly(self, intensity: np.ndarray,
                         belief: np.ndarray) -> tuple[np.ndarray, list[tuple[int, int]]]:
        """LLR of the grid's cells, the ping explained by a greedy set of obstacles (NumPy),
        and the set's cells.

        The set S starts empty.  While some cell's posterior log-odds ω + Λ̃ is positive
        (Λ̃ given S: the echoes of S, each the mean of its quadrature points weighted by
        their likelihood, are part of the background), the largest joins S: first among the
        cells more likely present than absent whose loudest beam alone argues for them
        (:meth:`direct_support`), then among all.  Then each cell
        chosen so in a mapped sector is taken out in turn and S grown again without it; the
        new S is kept where its log posterior odds (the sum of its cells' gains as they
        joined) is higher.  At most MAX_PICKS cells are chosen in all.  A cell's LLR is its
        Λ̃ given S, or given S less itself for the cells of S; the body term keeps the
        unconditional Λ of the nearer rings.
        """
        n_sectors, n_p, n_u = self.quadrature_shape
        n_rings = self.grid.n_rings
        x = (intensity * self.inv_background).ravel()
        snr, gather = self._joint_tables
        log_q = self.log_q

        def window_ell(lo, hi, extra):
            """ℓ per (sector, point, ring) of rings lo ≤ n < hi, given the echoes ``extra``."""
            idx = gather[:, :, lo:hi]
            e = extra[idx]
            sp = snr[:, :, :, lo:hi] / (1.0 + e)
            return (sp / (1.0 + sp) * (x[idx] / (1.0 + e)) - np.log1p(sp)).sum(axis=2)

        def cell_ell(s, n, extra):
            return window_ell(n, n + 1, extra)[s, :, 0]

        extra = np.zeros(x.size)
        lam, body = self._face_and_body(intensity)
        own = np.logaddexp(self.log_face + lam, body)
        p = np.clip(belief, 1e-300, 1.0 - 1e-16)
        omega = np.empty(own.shape)
        omega[:self.n_mapped] = np.log(p) - np.log1p(-p)
        omega[self.n_mapped:] = self.guard_log_odds
        chosen = np.zeros(own.shape, dtype=bool)
        picks = []
        left_out = []                   # cells an exchange move took out of the set

        def rewindow(ring):
            lo, hi = max(ring - NEIGHBOUR_RINGS, 0), min(ring + NEIGHBOUR_RINGS + 1, n_rings)
            lam[:, lo:hi] = logsumexp(window_ell(lo, hi, extra), axis=1) - log_q
            own[:, lo:hi] = np.logaddexp(self.log_face[:, lo:hi] + lam[:, lo:hi],
                                         body[:, lo:hi])

        def grow(among=None):
            """Add the best cell (of ``among``, if given) while its ω + Λ̃ is positive; the
            sum of the gains added."""
            added = 0.0
            while len(picks) + len(left_out) < MAX_PICKS:      # MAX_PICKS choices in all
                gain = np.where(chosen | ~self.informative[None, :], -np.inf, omega + own)
                if among is not None:
                    gain = np.where(among, gain, -np.inf)
                c = np.unravel_index(int(np.argmax(gain)), gain.shape)
                if not gain[c] > 0.0:
                    break
                added += gain[c]
                q_ell = cell_ell(*c, extra)
                w = np.exp(np.maximum(q_ell - q_ell.max(), -80.0))
                # the face's share of its presence: a body behind a nearer face adds no echo
                face = self.log_face[c] + logsumexp(q_ell) - log_q
                w *= np.exp(face - np.logaddexp(face, body[c])) / w.sum()
                echo = w[:, None] * snr[c[0], :, :, c[1]]                    # (Q, BT)
                np.add.at(extra, gather[:, :, c[1]], echo)
                chosen[c] = True
                picks.append((c, echo))
                rewindow(c[1])
            return added

        # the faces first: cells more likely present than absent whose loudest beam alone
        # argues for them; then any cell
        grow(self.direct_support(intensity) & (omega + own > 0.0))
        grow()
        # exchange moves: each cell chosen first in a mapped sector is taken out in turn and
        # the set grown again without it (the cell is never chosen again); the new set is
        # kept where its log posterior odds, the sum of its cells' gains, is higher
        for c, echo in list(picks):
            if c[0] >= self.n_mapped:
                continue
            saved = (extra.copy(), lam.copy(), own.copy(), list(picks))
            np.add.at(extra, gather[:, :, c[1]], -echo)
            del picks[[item[0] for item in picks].index(c)]
            left_out.append(c)
            rewindow(c[1])
            change = -(omega[c] + own[c])
            if not change + grow() > 0.0:
                extra[:], lam[:], own[:] = saved[:3]
                for later, _ in picks[len(saved[3]) - 1:]:
                    chosen[later] = False
                picks[:] = saved[3]
                left_out.pop()
        llr = own.copy()
        for c, echo in picks:
            np.add.at(extra, gather[:, :, c[1]], -echo)
            value = logsumexp(cell_ell(*c, extra)) - log_q
            np.add.at(extra, gather[:, :, c[1]], echo)
            llr[c] = np.logaddexp(self.log_face[c] + value, body[c])
        return llr[:self.n_mapped], [(int(s), int(n)) for (s, n), _ in picks]

    def _explain_away(self, own: np.ndarray, belief: np.ndarray) -> np.ndarray:
        """LLR of the grid's cells from Λ̃ of all sectors and the predicted belief (NumPy).

        Window of cell (s, i): every sector of rings i−1, i, i+1 but the cell itself.
        """
        n_sectors, n_rings = own.shape
        p = np.clip(belief, 1e-300, 1.0 - 1e-16)
        omega = np.full(own.shape, self.log_prior_odds)
        omega[:self.n_mapped] = np.log(p) - np.log1p(-p)
        v = omega + np.maximum(own, 0.0)
        pad = np.full((n_sectors, 1), -np.inf)
        window_v = np.stack([np.hstack([pad, v[:, :-1]]), v, np.hstack([v[:, 1:], pad])])
        window_o = np.stack([np.hstack([pad, omega[:, :-1]]), omega,
                             np.hstack([omega[:, 1:], pad])])                   # (3, S, N)
        log_x = np.empty(own.shape)
        log_o = np.empty(own.shape)
        for s in range(n_sectors):
            keep = np.ones((3, n_sectors, 1), dtype=bool)
            keep[1, s] = False
            log_x[s] = logsumexp(np.where(keep, window_v, -np.inf).reshape(-1, n_rings), axis=0)
            log_o[s] = logsumexp(np.where(keep, window_o, -np.inf).reshape(-1, n_rings), axis=0)
        lt = own
        explained = (np.maximum(lt + np.logaddexp(0.0, log_o), np.logaddexp(lt, log_x))
                     - np.logaddexp(0.0, log_x))
        llr = np.where(lt < 0.0, lt, explained)
        return llr[:self.n_mapped]

