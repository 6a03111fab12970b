"""The beam-matched local polar grid (paper §II-A).

Cells are the sonar's own resolution cells in the vehicle frame: rings of
length l_c from the vehicle out to the maximum range, times angular sectors
bounded by the beams' cut-off angles.  Angles are vehicle-frame azimuths in
radians, positive to port.  Belief is the probability that an obstacle is in
a cell, stored as a (n_sectors, n_rings) array.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._validate import check_range

DEFAULT_PRIOR = 0.01
"""A uniform prior occupancy probability, for grids built without an obstacle density
(``PolarGrid`` alone, the tests).  Scenarios derive each cell's prior from the assumed
obstacle density instead (:func:`occupancy_prior`, docs/model.md §4.1)."""

DEFAULT_OBSTACLE_DENSITY_PER_M2 = 0.002
"""Obstacles per m² the vehicle assumes: the paper's 10 obstacles in the 50 m × 100 m band
ahead, the same density the avoidance assumes for water outside every cell."""

CLEAR_PRIOR = 1e-6
"""The prior of cells inside the blanking range: the water the vehicle is in."""


@dataclass(frozen=True, eq=False)
class PolarGrid:
    """A polar grid: ``n_rings`` rings of length ``cell_length_m`` × angular sectors.

    Parameters
    ----------
    sector_edges_rad : array (n_sectors, 2) of ``[low, high]`` azimuths, rad,
        sorted by ``low``, non-overlapping (gaps between sectors are angles
        that are not cells).
    cell_length_m : ring length l_c, m.
    n_rings : number of rings; ring i covers ranges [i·l_c, (i+1)·l_c).
    prior : occupancy probability of unseen area, in (0, 1): one value for every cell, or
        an (n_sectors, n_rings) array (:func:`occupancy_prior`).
    """

    sector_edges_rad: np.ndarray
    cell_length_m: float
    n_rings: int
    prior: float | np.ndarray = DEFAULT_PRIOR
    ring_edges_m: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        edges = np.array(self.sector_edges_rad, dtype=float).reshape(-1, 2)
        if edges.shape[0] < 1:
            raise ValueError("a grid needs at least one sector")
        if np.any(edges[:, 1] <= edges[:, 0]):
            raise ValueError("each sector needs high > low")
        if np.any(edges[1:, 0] < edges[:-1, 1] - 1e-12):
            raise ValueError("sectors must be sorted and must not overlap")
        check_range("sector_edges_rad", edges, -math.pi, math.pi)
        check_range("cell_length_m", self.cell_length_m, 0.0, 100.0, low_open=True, unit=" m")
        check_range("n_rings", self.n_rings, 1, 100000)
        check_range("prior", self.prior, 0.0, 1.0, low_open=True, high_open=True)
        if np.ndim(self.prior):
            prior = np.array(self.prior, dtype=float)
            if prior.shape != (edges.shape[0], self.n_rings):
                raise ValueError(f"prior has shape {prior.shape}, expected "
                                 f"{(edges.shape[0], self.n_rings)} (n_sectors, n_rings)")
            prior.setflags(write=False)
            object.__setattr__(self, "prior", prior)
        edges.setflags(write=False)
        object.__setattr__(self, "sector_edges_rad", edges)
        rings = self.cell_length_m * np.arange(self.n_rings + 1)
        rings.setflags(write=False)
        object.__setattr__(self, "ring_edges_m", rings)

    # -- shape ---------------------------------------------------------------------

    @property
    def n_sectors(self) -> int:
        return int(self.sector_edges_rad.shape[0])

    @property
    def shape(self) -> tuple[int, int]:
        """(n_sectors, n_rings): the shape of a belief array."""
        return self.n_sectors, self.n_rings

    @property
    def size(self) -> int:
        return self.n_sectors * self.n_rings

    @property
    def max_range_m(self) -> float:
        return float(self.ring_edges_m[-1])

    @property
    def ring_centres_m(self) -> np.ndarray:
        return 0.5 * (self.ring_edges_m[:-1] + self.ring_edges_m[1:])

    @property
    def sector_centres_rad(self) -> np.ndarray:
        return self.sector_edges_rad.mean(axis=1)

    @property
    def sector_widths_rad(self) -> np.ndarray:
        return self.sector_edges_rad[:, 1] - self.sector_edges_rad[:, 0]

    def cell_areas_m2(self) -> np.ndarray:
        """Area of every cell, m², shape (n_sectors, n_rings): ½·Δθ·(r₂² − r₁²)."""
        r = self.ring_edges_m
        return 0.5 * self.sector_widths_rad[:, None] * (r[1:] ** 2 - r[:-1] ** 2)[None, :]

    def initial_belief(self) -> np.ndarray:
        """The prior everywhere: nothing is known before the first ping."""
        return np.full(self.shape, self.prior)

    @property
    def prior_cells(self) -> np.ndarray:
        """The prior of every cell, (n_sectors, n_rings), read-only."""
        return np.broadcast_to(np.asarray(self.prior, dtype=float), self.shape)

    # -- locating points -----------------------------------------------------------

    def locate(self, range_m, azimuth_rad) -> tuple[np.ndarray, np.ndarray]:
        """Sector and ring index of vehicle-frame points; −1 where the point is in no cell.

        Azimuths in any turn are wrapped to (−π, π].  A point on a shared
        boundary belongs to the higher cell (half-open intervals).
        """
        r = np.asarray(range_m, dtype=float)
        az = (np.asarray(azimuth_rad, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi
        ring = np.floor(r / self.cell_length_m).astype(np.intp)
        ring = np.where((r >= 0.0) & (ring < self.n_rings), ring, -1)
        lows = self.sector_edges_rad[:, 0]
        highs = self.sector_edges_rad[:, 1]
        sector = np.searchsorted(lows, az, side="right") - 1
        inside = (sector >= 0) & (az < highs[np.clip(sector, 0, None)])
        sector = np.where(inside, sector, -1)
        outside = (sector < 0) | (ring < 0)
        return np.where(outside, -1, sector), np.where(outside, -1, ring)


def disc_cover_area_m2(width_m, cell_length_m: float, radius_m: float):
    """Area where a disc's centre must lie for the disc of ``radius_m`` to meet a cell of depth
    l and width w: their Minkowski sum, l·w + 2a(l + w) + πa² (m², shaped as ``width_m``)."""
    w = np.asarray(width_m, dtype=float)
    a = float(radius_m)
    return cell_length_m * w + 2.0 * a * (cell_length_m + w) + math.pi * a * a


def occupancy_prior(widths_rad, cell_length_m: float, n_rings: int, density_per_m2: float,
                    radius_m: float) -> np.ndarray:
    """P(some obstacle's disc meets a cell) for discs of ``radius_m`` whose centres form a
    Poisson field of ``density_per_m2``, per sector width and ring, (n_widths, n_rings).

    A disc meets a cell of depth l and width w = R·Δθ when its centre lies in their Minkowski
    sum (:func:`disc_cover_area_m2`, the area :func:`~fewbeam.mapping.measurement.
    body_probability` splits into face and body), so the prior is 1 − exp(−ρ·area).

    >>> occupancy_prior([0.24], 0.373, 135, 0.002, 2.0)[0, [0, 134]].round(3).tolist()
    [0.028, 0.125]
    """
    check_range("density_per_m2", density_per_m2, 0.0, 1.0, low_open=True, unit=" m⁻²")
    check_range("radius_m", radius_m, 0.0, 100.0, unit=" m")
    centre = (np.arange(n_rings) + 0.5) * cell_length_m
    width = np.asarray(widths_rad, dtype=float).reshape(-1, 1) * centre[None, :]
    return -np.expm1(-density_per_m2 * disc_cover_area_m2(width, cell_length_m, radius_m))


def sectors_from_cutoffs(cutoffs_rad: np.ndarray, footprints_rad: np.ndarray | None = None
                         ) -> np.ndarray:
    """Angular sectors from each beam's cut-off interval (paper §II-A).

    Each beam with a finite cut-off interval contributes one sector.  Sorted by
    their low edge; where two neighbouring intervals overlap, the boundary is
    put in the middle of the overlap, so every angle covered by some beam
    belongs to exactly one sector.  Gaps (angles no beam covers) are left out —
    except, when ``footprints_rad`` (each beam's nominal N-dB interval, same
    order as ``cutoffs_rad``) is given, a gap between two beams whose nominal
    footprints touch or overlap: such a gap is an artefact of the detection
    margin at the design range, not of the layout, and it is closed at its
    middle (the measurement model weighs the weaker evidence there by the
    beams' true patterns).

    >>> sectors_from_cutoffs(np.radians([[5, 25], [-8, 8], [-25, -5]])).round(4).tolist()
    [[-0.4363, -0.1134], [-0.1134, 0.1134], [0.1134, 0.4363]]
    """
    cut = np.asarray(cutoffs_rad, dtype=float).reshape(-1, 2)
    foot = (np.full_like(cut, np.nan) if footprints_rad is None
            else np.asarray(footprints_rad, dtype=float).reshape(-1, 2))
    keep = np.all(np.isfinite(cut), axis=1)
    cut, foot = cut[keep], foot[keep]
    if cut.shape[0] == 0:
        raise ValueError("no beam can detect the design target at the design range: "
                         "the grid would have no sector")
    order = np.argsort(cut[:, 0])
    cut, foot = cut[order], foot[order]
    out = cut.copy()
    for k in range(len(cut) - 1):
        touching = foot[k, 1] >= foot[k + 1, 0] - 1e-9
        if cut[k, 1] <= cut[k + 1, 0] and touching:
            middle = 0.5 * (cut[k, 1] + cut[k + 1, 0])
            out[k, 1] = middle
            out[k + 1, 0] = middle
        elif cut[k, 1] > cut[k + 1, 0]:
            if cut[k + 1, 1] <= cut[k, 1] or cut[k + 1, 0] <= cut[k, 0]:
                raise ValueError("one beam's cut-off interval contains another's; "
                                 "the sectors cannot be separated")
            middle = 0.5 * (cut[k, 1] + cut[k + 1, 0])
            out[k, 1] = middle
            out[k + 1, 0] = middle
    return out


def grid_for_sonar(sonar, environment, *, target_strength_db: float, design_range_m: float,
                   cell_multiple: int = 1, prior: float | None = None,
                   obstacle_density_per_m2: float = DEFAULT_OBSTACLE_DENSITY_PER_M2,
                   obstacle_radius_m: float = 2.0) -> PolarGrid:
    """The grid matched to a sonar as the vehicle believes the sea to be.

    Ring length l_c = ``cell_multiple`` × the range resolution c·τ/2 (with the
    estimated sound speed); rings out to the sonar's maximum range; sectors
    from the beams' cut-off angles for an obstacle of ``target_strength_db``
    at ``design_range_m`` (:meth:`fewbeam.sonar.Sonar.cutoff_angles`).

    Every beam's interval holds at least its nominal footprint (its
    ``width_level_db`` interval, the paper's "5 dB area"): a beam whose
    cut-offs at the design range are narrower, or absent, is masked there by
    a boundary's return (the surface's at 50 m below it, the seafloor's for
    conical beams near it) but hears its whole footprint nearer, and its
    echoes need a sector of their own rather than the neighbour's
    (docs/model.md §4.1).  At least one beam must detect at the design range.

    ``prior``: one value for every cell; by default (None) each cell's is
    :func:`occupancy_prior` of its size for obstacles of ``obstacle_radius_m`` at
    ``obstacle_density_per_m2``, and :data:`CLEAR_PRIOR` within the blanking range, where
    the vehicle itself is.
    """
    from ..sonar import simulator

    check_range("cell_multiple", cell_multiple, 1, 64)
    sim = simulator(sonar, environment)
    length = sim.resolution_m * cell_multiple
    n_rings = int(math.ceil(sonar.max_range_m / length))
    footprints = np.clip([[b.azimuth_rad - b.horizontal_width_rad / 2,
                           b.azimuth_rad + b.horizontal_width_rad / 2] for b in sonar.beams],
                         -math.pi, math.pi)
    cutoffs = sim.cutoff_angles(target_strength_db, design_range_m)
    if not np.isfinite(cutoffs).all(axis=1).any():
        raise ValueError("no beam can detect the design target at the design range: "
                         "the grid would have no sector")
    # a beam masked at the design range, in all or part of its footprint, hears it nearer
    # (fmin/fmax take the footprint where a beam has no cut-off, NaN)
    cutoffs = np.column_stack([np.fmin(cutoffs[:, 0], footprints[:, 0]),
                               np.fmax(cutoffs[:, 1], footprints[:, 1])])
    sectors = sectors_from_cutoffs(cutoffs, footprints)
    if prior is None:
        prior = occupancy_prior(sectors[:, 1] - sectors[:, 0], length, n_rings,
                                obstacle_density_per_m2, obstacle_radius_m)
        prior[:, length * np.arange(1, n_rings + 1) <= sonar.min_range_m] = CLEAR_PRIOR
    return PolarGrid(sectors, length, n_rings, prior)
