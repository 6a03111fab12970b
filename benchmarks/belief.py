"""Diagnostics of the onboard belief behind docs/model.md §4.5: ``python -m benchmarks.belief``.

``behind-faces``  how often the cells d rings behind a face at p ≥ 0.9 are occupied, against
                  the body table h of :mod:`fewbeam.mapping.coverage` (the faces' own
                  frequency is the d = 0 column);
``vanishing``     the `three-fan` starboard side obstacles at 30–50 m that go from shown to
                  not shown (check b of ``fewbeam calibrate``): whether a second obstacle lies
                  at their range, which sector's hypothesis wins on their rings under the
                  point model and under the simulator's own disc echo, and what a pairwise
                  joint likelihood would give them;
``sectors``       per sector at 20–50 m, the filtered belief's and the coverage's reliability
                  in a few bins, and the coverage's body-only cells (coverage in [0.1, 0.5)
                  where the filtered belief is below 0.1): what they predict and how often
                  they are occupied;
``joint``         for the cells that gain ≥ 1 nat at 20–50 m (`three-fan`), the likelihood of
                  both the cell's point and its strongest rival's (echoes summed per bin,
                  averaged over both quadratures) against the rival's alone, occupied cells
                  and ghosts apart; and for the centre cells among them, their Λ against the
                  best side cell's, with a point or a disc, at 4 and at 16 bearings;
``localise``      per ping, whether a side obstacle's own cell has the largest Λ among every
                  sector's rings around its nearest point, with the point model and the
                  simulator's disc echo, at 4 and at 16 bearings per sector;
``retention``     what the motion model alone does to a face nobody re-confirms: one cell at
                  p = 0.99, 40 m ahead, predicted straight for 12 pings by the onboard
                  operator, against a Monte Carlo of points uniform in that cell moved by the
                  same motion distribution without re-spreading them over their cell at
                  every ping (the largest belief of one cell, per sector and ping);
``ghosts``        the centre sector's false confident cells (belief ≥ 0.99, no grown disc
                  meets them) in a band (``--band LO HI``): how many have an obstacle's face
                  within 2.5 m of their range on both sides of the centre, against the
                  occupied confident cells, how many come in a full-rate turn, and whether
                  those faces lie in a guard, beyond the guards or only in the side
                  sectors; then, for
                  up to ``--cases`` of them, sets of discs scored with the vehicle's own
                  disc echo (estimated sea, assumed radius and TS; no fading): the true
                  discs in view against the best alternative with one centre disc in place
                  of the obstacles at that range (or of one of them), and, as a first
                  greedy pick, the best centre disc against the better true side disc;
``oneping``       per sector at 20–50 m, the reliability of the posterior after one ping
                  from the prior and of the filtered belief, with either explanation
                  (``--explanation joint|pairwise``), any quadrature (``--bearings``,
                  ``--ranges``) and optionally the model's own point obstacles in the
                  simulator (``--point-obstacles``): where the likelihood is exact, is the
                  one-ping posterior calibrated, and the filtered belief?
``stale``         the centre sector's filtered cell-pings at p ≥ 0.1 in a band (``--band LO
                  HI``) that no grown disc meets: how many come in a full-rate turn, toward
                  or away from the nearest obstacle, how far from its disc, its bearing; the
                  belief they were predicted at and the LLR the ping gave them (replayed
                  through :class:`~fewbeam.onboard.OnboardSystem`); and, for the same band,
                  the filtered belief's and the coverage's [0.1, 0.5) bin;
``confident``     the centre sector's false confident cell-pings in a band (coverage ≥ 0.99,
                  no grown disc meets them: what check (a) counts): whether the cell itself
                  or the ring in front of a face makes them, the face's predicted belief and
                  the ping's LLR there, the nearest obstacle's distance and bearing; and
                  whether the face stays at ≥ 0.99 when the same ping is explained against
                  a prediction with the centre at its prior (occupied cell-pings alike,
                  for comparison);
``bearing``       a prototype, in an open-loop replay of the recorded pings: a belief that
                  also keeps each face's bearing within its sector (from the point
                  likelihoods of the quadrature, where the ping's LLR exceeds
                  ``--evidence`` nats), carried by the translation and used by the rotation
                  and, with a bearing spread of ± ``--spread`` quadrature spacings, by the
                  coverage's lateral term; the calibration rows of today's belief, of the
                  bearing-carrying rotation, and of both (docs/model.md §4.4);
``terms``         per sector in a band (``--band LO HI``), the coverage's cell-pings in
                  [0.5, 0.9) by the term that sets them (the cell's own belief, the ring
                  behind, the body behind a nearer face, a face across either edge): how
                  many, what they predict, how often they are occupied; then the body
                  term's, by depth d behind the nearest face ring, in that bin and at ≥ 0.1,
                  beside h[d] mid-band (docs/belief-log.md §10);
``edge``          the obstacle-pings in a band (``--band LO HI``) that check (b) of ``fewbeam
                  calibrate`` counts as missing: where their echo went, by what the ping's
                  explanation S (``MeasurementModel.explanation_set``, replayed against the
                  belief the ping was measured against) holds within NEIGHBOUR_RINGS rings of
                  them (their own sector, the guard beyond its outer edge, another mapped
                  sector, nothing); how many have a second obstacle in the fan within 4 m of
                  their range; how far they lie from the fan's edge, their sector's and the
                  outer guard's largest Λ̃ there, and their cells' predicted belief
                  (docs/belief-log.md §11);
``pool``          the acceptance checks of several finished ``fewbeam calibrate`` runs
                  (``--runs DIR …``, one per seed; :func:`fewbeam.campaign.calibration.
                  pool_checks`): per row, how many runs pass, check (b) pooled and its
                  spread from run to run, the lowest (a) and the largest (c)
                  (docs/belief-log.md §12);
``collisions``    the density experiment's maps at ``--obstacles`` obstacles (the maps of
                  ``fewbeam reproduce --seed S``): each sonar's outcomes, and for the
                  collisions of ``--sonar`` the last ``--last`` pings before them, replayed
                  through :class:`~fewbeam.onboard.OnboardSystem` (which makes the loop's
                  decisions to the bit) to print every action's P(C | a) and expected loss,
                  the action taken, and the obstacles within 35 m (range, bearing off the
                  heading; ``*`` the one struck).

Since the joint explanation became the default (docs/model.md §4.2), ``vanishing``, ``joint``
and ``localise`` explain pings with it too; the figures of §4.5 that they printed were the
pairwise approximation's.

Each runs each sonar's own policy on the maps of ``fewbeam calibrate --seed S`` and reads only
public faces of the model (the recorded history, the measurement model's NumPy oracle); a ping
is explained against the belief it was measured against (:func:`predicted_beliefs`).
Figures only; nothing is asserted.
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numba
import numpy as np
from scipy.special import logsumexp

import fewbeam.sonar
from fewbeam.avoidance import command_level
from fewbeam.campaign import calibration as cal
from fewbeam.episode import run_episode
from fewbeam.mapping.coverage import (
    body_extent_table,
    coverage,
    coverage_tables,
    coverage_terms,
)
from fewbeam.mapping.llr import NEIGHBOUR_RINGS
from fewbeam.mapping.measurement import BEARING_POINTS, EXPLANATIONS, GUARD_SPAN_DEG, RANGE_POINTS
from fewbeam.scenario import YAW_LEVELS
from fewbeam.world import Obstacles, Pose

FINE_BEARINGS = 16
"""Bearing points of the finer quadratures `joint` and `localise` compare with the model's 4."""

FACE_P = 0.9
"""A face: a cell at p ≥ this whose nearer neighbour in the sector is below it."""


@numba.njit
def _level(steering, choice, heading):
    return command_level(steering, choice, heading)


def predicted_beliefs(sc, policy, history) -> np.ndarray:
    """The belief each recorded ping was measured against: the previous ping's posterior
    moved by the motion model with the yaw-rate level then commanded (the first ping's:
    the initial belief, which the onboard step does not predict).

    The grid moves with the vehicle (≈ 3.5 rings a ping at 5 kn), so the previous
    posterior itself is the wrong prior for a ping: its rings are not the ping's.
    """
    steering = sc.steering(policy)
    names = [a.name for a in policy.actions]
    beliefs = history["belief"]
    out = [sc.initial_belief()]
    for p in range(1, len(beliefs)):
        level = _level(steering, names.index(history["action"][p - 1]),
                       history["pose"][p - 1].heading_rad)
        out.append(sc.operator(int(level)).predict(beliefs[p - 1]))
    return np.stack(out)


def _episodes(sonar: str, maps: int, seed: int):
    """(scenario, obstacles, history, poses, beliefs, cell distances less radius) per map."""
    sc = cal.scenario_of(sonar)
    policy = sc.policy("auto")
    grid = sc.grid
    for map_id in range(maps):
        map_rng, sensor, motion = cal.streams(seed, cal.STREAMS_EXPERIMENT, map_id)
        obstacles = sc.obstacles(map_rng)
        history = run_episode(sc, policy, obstacles, sensor, motion, record=True).history
        poses = np.array(history["pose"], dtype=float).reshape(-1, 3)
        rho, phi = cal.obstacle_bearings(obstacles, poses)
        dist = cal.cell_distance_m(rho, phi, grid.ring_edges_m, grid.sector_edges_rad)
        yield (sc, obstacles, history, np.stack(history["belief"]), rho, phi,
               dist - obstacles.radius_m[None, :, None, None])


def behind_faces(sonar: str, maps: int, seed: int) -> None:
    """Observed frequency of occupied cells d rings behind a face, against h (§4.5)."""
    sc = cal.scenario_of(sonar)
    grid = sc.grid
    table = body_extent_table(grid, sc.measurement.obstacle_radius_m)
    depth = table.shape[0]
    count = np.zeros((grid.n_sectors, depth))
    occupied = np.zeros_like(count)
    expected = np.zeros_like(count)
    band = (grid.ring_centres_m >= 10.0) & (grid.ring_centres_m < 50.0)
    for _, _, _, beliefs, _, _, gap in _episodes(sonar, maps, seed):
        occ = (gap <= grid.cell_length_m).any(axis=1)
        for s in range(grid.n_sectors):
            b = beliefs[:, s]
            face = b >= FACE_P
            face[:, 1:] &= b[:, :-1] < FACE_P
            ping, ring = np.nonzero(face & band[None])
            for d in range(depth):
                ok = ring + d < grid.n_rings
                count[s, d] += ok.sum()
                occupied[s, d] += occ[ping[ok], s, ring[ok] + d].sum()
                expected[s, d] += table[d, s, ring[ok] + d].sum()
    print(f"{sonar}: cells d rings behind a face at p ≥ {FACE_P} (10–50 m, {maps} maps, "
          f"seed {seed}); observed / h")
    for s in range(grid.n_sectors):
        n = np.maximum(count[s], 1)
        print(f"  sector {s} ({int(count[s, 0])} faces): observed "
              + " ".join(f"{v:.2f}" for v in occupied[s] / n))
        print(f"  {'':>{len(str(s)) + 8}}{'':>{len(str(int(count[s, 0]))) + 9}}h        "
              + " ".join(f"{v:.2f}" for v in expected[s] / n))


def _disc_evidence(sc, x, sector, ring, bearing_points=4, range_points=2):
    """Λ of a disc of the assumed radius and TS whose nearest point is in the cell (the
    simulator's own echo of it as the hypothesis), over the same quadrature as §4.2."""
    est, grid = sc.measurement.estimate, sc.grid
    radius, ts = sc.measurement.obstacle_radius_m, sc.measurement.target_strength_db
    background = np.asarray(est.background)
    low, high = grid.sector_edges_rad[sector]
    rng = np.random.default_rng(0)
    ells = []
    for p in range(bearing_points):
        phi = low + (high - low) * (p + 0.5) / bearing_points
        for u in range(range_points):
            nearest = grid.ring_edges_m[ring] + grid.cell_length_m * (u + 0.5) / range_points
            centre = nearest + radius
            disc = Obstacles([centre * np.cos(phi)], [centre * np.sin(phi)], radius, ts)
            snr = est.ping(Pose(0.0, 0.0, 0.0), disc, rng).echo_intensity / background
            ells.append(float(np.sum(snr / (1.0 + snr) * x - np.log1p(snr))))
    return logsumexp(ells) - np.log(len(ells))


def _snr(model) -> np.ndarray:
    """The point hypothesis's SNR per (sector, bearing point, range point, tap, ring)."""
    n_sectors, n_p, n_u = model.quadrature_shape
    g = model.g.reshape(n_sectors, n_p, n_u, *model.g.shape[1:])
    return g / np.clip(1.0 - g, 1e-300, None)


def _point_taps(model, snr, sector, ring):
    """Per quadrature point of a cell (bearing-major), its echo's SNR per bin (a bin read
    twice: its SNRs add)."""
    _, n_p, n_u = model.quadrature_shape
    points = []
    for p in range(n_p):
        for u in range(n_u):
            tap: dict[int, float] = {}
            for k, v in zip(model.gather[u, :, ring].tolist(),
                            snr[sector, p, u, :, ring].tolist(), strict=True):
                tap[k] = tap.get(k, 0.0) + v
            points.append(tap)
    return points


def _summed(a: dict, b: dict) -> dict:
    """Two hypotheses' echoes together: their SNRs add per bin."""
    both = dict(a)
    for k, v in b.items():
        both[k] = both.get(k, 0.0) + v
    return both


def _ell(tap: dict, x: np.ndarray) -> float:
    """ℓ of a hypothesis with SNR ``tap`` per bin, at the normalised intensities ``x``."""
    s = np.array(list(tap.values()))
    return float(np.sum(s / (1.0 + s) * x[list(tap.keys())] - np.log1p(s)))


def _pairwise_interaction(model, x, first, second):
    """ℓ of both cells' echoes summed per tap, at their best quadrature points, less the two
    alone: 0 where their taps are apart, −min(ℓ) where one hides the other."""
    n_sectors, n_p, n_u = model.quadrature_shape
    g = model.g.reshape(n_sectors, n_p, n_u, *model.g.shape[1:])
    const = model.const.reshape(n_sectors, n_p, n_u, -1)
    snr = _snr(model)
    best = []
    for s, n in (first, second):            # the model's own ℓ picks the best point
        ell = (np.einsum("put,ut->pu", g[s, :, :, :, n], x[model.gather[:, :, n]])
               + const[s, :, :, n])
        best.append(_point_taps(model, snr, s, n)[int(ell.argmax())])
    return _ell(_summed(*best), x) - _ell(best[0], x) - _ell(best[1], x)


def vanishing(maps: int, seed: int, *, sector: int = 0, near_m: float = 3.0) -> None:
    """The side obstacles of `three-fan` that go from shown to not shown at 30–50 m."""
    rows = []
    for sc, obstacles, history, beliefs, rho, phi, gap in _episodes("three-fan", maps, seed):
        model, grid = sc.measurement, sc.grid
        prior = predicted_beliefs(sc, sc.policy("auto"), history)
        touches = gap <= grid.cell_length_m
        shown = np.where(touches, beliefs[:, None], -1.0).max(axis=(2, 3)) >= cal.SHOWN_P
        nearest = rho - obstacles.radius_m[None]
        where, _ = grid.locate(np.maximum(nearest, 0.0), phi)
        for p in range(1, len(beliefs)):
            for k in range(obstacles.count):
                if not (where[p, k] == sector and 30.0 <= nearest[p, k] < 50.0
                        and shown[p - 1, k] and not shown[p, k]):
                    continue
                intensity = history["ping"][p].intensity
                x = (intensity * model.inv_background).ravel()
                own = model.own_evidence(intensity)
                llr = model.llr_reference(intensity, prior[p])
                cells = touches[p, k, sector]
                mine = int(np.flatnonzero(cells)[np.argmax(own[sector][cells])])
                rings = range(max(mine - 2, 0), min(mine + 3, grid.n_rings))
                window = [(s, n) for s in range(own.shape[0]) if s != sector
                          for n in (mine - 1, mine, mine + 1) if 0 <= n < grid.n_rings]
                rival = max(window, key=lambda sn: own[sn])
                second = [j for j in range(obstacles.count)
                          if j != k and abs(nearest[p, j] - nearest[p, k]) < near_m]
                disc = {s: max(_disc_evidence(sc, x.reshape(intensity.shape), s, n)
                               for n in rings) for s in (sector, 1)}
                interaction = _pairwise_interaction(model, x, (sector, mine), rival)
                odds = (prior[p][rival] / (1.0 - prior[p][rival])
                        if rival[0] < grid.n_sectors else np.exp(model.log_prior_odds))
                own_c, own_k = own[sector, mine], own[rival]
                pairwise = (np.logaddexp(own_c, np.log(odds) + own_c + own_k + interaction)
                            - np.logaddexp(0.0, np.log(odds) + own_k))
                rows.append((llr[sector][cells].max(), own_c, own_k, rival[0], bool(second),
                             max(own[1][n] for n in rings) - max(own[sector][n] for n in rings),
                             disc[1] - disc[sector], pairwise))
    if not rows:
        print("no vanishing side obstacles on these maps")
        return
    a = np.array(rows, dtype=float)
    print(f"three-fan sector {sector}, 30–50 m, {maps} maps, seed {seed}: {len(a)} obstacles went "
          f"from shown to not shown")
    print(f"  a second obstacle within {near_m:g} m of its range: {int(a[:, 4].sum())}")
    print(f"  its LLR below 1 nat: {int((a[:, 0] < 1).sum())}; "
          f"its median Λ̃ {np.median(a[:, 1]):.0f}")
    print(f"  a rival in the window with the larger Λ̃: {int((a[:, 2] > a[:, 1]).sum())} "
          f"(the centre: {int(((a[:, 2] > a[:, 1]) & (a[:, 3] == 1)).sum())})")
    print(f"  centre over its sector on its rings, point model: median {np.median(a[:, 5]):.0f} "
          f"nats (> 0 in {int((a[:, 5] > 0).sum())}); disc echo: median {np.median(a[:, 6]):.0f} "
          f"(> 0 in {int((a[:, 6] > 0).sum())})")
    print(f"  pairwise joint likelihood's LLR: median {np.median(a[:, 7]):.1f} nats, ≥ 0 in "
          f"{int((a[:, 7] >= 0).sum())}")


def sectors(sonar: str, maps: int, seed: int) -> None:
    """Reliability of the filtered belief and of the coverage per sector, 20–50 m."""
    sc = cal.scenario_of(sonar)
    grid = sc.grid
    table, sides, evidence = coverage_tables(grid, sc.measurement.obstacle_radius_m)
    band = (grid.ring_centres_m >= 20.0) & (grid.ring_centres_m < 50.0)
    bins = ((0.01, 0.1), (0.1, 0.5), (0.5, 0.9), (0.99, 1.0 + 1e-12))
    tally = np.zeros((grid.n_sectors, 3, len(bins), 3))      # (count, occupied, Σp)
    for _, _, _, beliefs, _, _, gap in _episodes(sonar, maps, seed):
        cov = coverage(beliefs, table, sides, evidence)
        occ = (gap <= grid.cell_length_m).any(axis=1)
        for s in range(grid.n_sectors):
            p, c, o = beliefs[:, s, band], cov[:, s, band], occ[:, s, band]
            body = (p < 0.1)
            for k, (lo, hi) in enumerate(bins):
                for kind, x, extra in ((0, p, True), (1, c, True), (2, c, body)):
                    m = (x >= lo) & (x < hi) & extra
                    tally[s, kind, k] += (m.sum(), o[m].sum(), x[m].sum())
    print(f"{sonar}, {maps} maps, seed {seed}, 20–50 m: cell-pings, mean p → occupied frequency")
    names = ("filtered", "coverage", "body only")
    for s in range(grid.n_sectors):
        for kind, name in enumerate(names):
            cells = []
            for k, (lo, hi) in enumerate(bins):
                n, occupied, total = tally[s, kind, k]
                if n and not (kind == 2 and lo != 0.1):
                    cells.append(f"[{lo:g}, {min(hi, 1):g}) {int(n)}: {total / n:.3f} → "
                                 f"{occupied / n:.3f}")
            print(f"  sector {s} {name:9s}  " + "   ".join(cells))


def joint(maps: int, seed: int) -> None:
    """Two point hypotheses against one, for the cells that gain evidence (`three-fan`)."""
    rows, centre_rows = [], []
    fine = None
    for sc, _, history, beliefs, _, _, gap in _episodes("three-fan", maps, seed):
        model, grid = sc.measurement, sc.grid
        if fine is None:
            fine = _fine_model(model)
        prior = predicted_beliefs(sc, sc.policy("auto"), history)
        snr = _snr(model)
        occ = (gap <= grid.cell_length_m).any(axis=1)
        band = np.flatnonzero((grid.ring_centres_m >= 20.0) & (grid.ring_centres_m < 50.0))
        for p in range(1, len(beliefs)):
            intensity = history["ping"][p].intensity
            x = (intensity * model.inv_background).ravel()
            prev = np.clip(prior[p], 1e-300, 1.0 - 1e-16)
            own = model.own_evidence(intensity)
            llr = model.llr_reference(intensity, prior[p])
            omega = np.full(own.shape, model.log_prior_odds)
            omega[:grid.n_sectors] = np.log(prev) - np.log1p(-prev)
            own_f = None                # the finer model's Λ, once per ping where needed
            for s in range(grid.n_sectors):
                for n in band:
                    if llr[s, n] < 1.0:
                        continue
                    window = [(k, m) for k in range(own.shape[0]) for m in (n - 1, n, n + 1)
                              if 0 <= m < grid.n_rings and (k, m) != (s, n)]
                    rival = max(window, key=lambda w: omega[w] + max(own[w], 0.0))
                    if own[rival] <= 0.0:
                        continue
                    rival_points = _point_taps(model, snr, *rival)
                    both = [_ell(_summed(a, b), x) for a in _point_taps(model, snr, s, n)
                            for b in rival_points]
                    rows.append((s, occ[p, s, n], rival[0] == s,
                                 logsumexp(both) - np.log(len(both)) - own[rival]))
                    if s == 1:                  # the centre against the best side cell
                        sides = [(k, m) for k in (0, 2) for m in (n - 1, n, n + 1)
                                 if 0 <= m < grid.n_rings]
                        side = max(sides, key=lambda w: own[w])
                        xs = x.reshape(intensity.shape)
                        if own_f is None:
                            own_f = fine.own_evidence(intensity)
                        disc_f = max(_disc_evidence(sc, xs, *w, FINE_BEARINGS, 1) for w in sides)
                        centre_rows.append((occ[p, s, n], own[s, n] - own[side],
                                            _disc_evidence(sc, xs, s, n)
                                            - _disc_evidence(sc, xs, *side), prev[side],
                                            own_f[s, n] - max(own_f[w] for w in sides),
                                            _disc_evidence(sc, xs, s, n, FINE_BEARINGS, 1)
                                            - disc_f))
    a = np.array(rows, dtype=float)
    print(f"three-fan, {maps} maps, seed {seed}: {len(a)} cell-pings gaining ≥ 1 nat at 20–50 m; "
          "ln L(both) − ln L(rival alone), point model")
    for s in range(3):
        for o, name in ((1, "occupied"), (0, "ghost")):
            m = (a[:, 0] == s) & (a[:, 1] == o)
            if m.any():
                print(f"  sector {s} {name:8s} {int(m.sum()):6d}: median {np.median(a[m, 3]):7.1f} "
                      f"nats (rival in the same sector {np.mean(a[m, 2]):.0%})")
    c = np.array(centre_rows, dtype=float)
    print("the centre cells among them: Λ of the centre cell less the best side cell's (±1 ring), "
          f"point model and the simulator's disc echo, 4 × 2 and {FINE_BEARINGS} bearings")
    for o, name in ((1, "occupied"), (0, "ghost")):
        m = c[:, 0] == o
        if m.any():
            figures = ", ".join(f"{label} median {np.median(c[m, i]):6.1f} "
                                f"(> 0 in {np.mean(c[m, i] > 0):.0%})"
                                for label, i in (("point", 1), ("disc", 2),
                                                 (f"point {FINE_BEARINGS}x2", 4),
                                                 (f"disc {FINE_BEARINGS}x1", 5)))
            print(f"  {name:8s} {int(m.sum()):6d}: {figures}; the side cell's predicted p: "
                  f"median {np.median(c[m, 3]):.2g}")


def _fine_model(model):
    """``model`` with :data:`FINE_BEARINGS` bearing points per sector (2 range points)."""
    return model.variant(bearing_points=FINE_BEARINGS, range_points=2)


def localise(maps: int, seed: int, *, stride: int = 3) -> None:
    """Per ping, is a side obstacle's own cell the best of the rings around its nearest point?"""
    found: dict[tuple, list] = {}
    fine = None
    for sc, obstacles, history, beliefs, rho, phi, _ in _episodes("three-fan", maps, seed):
        model, grid = sc.measurement, sc.grid
        if fine is None:
            fine = _fine_model(model)
        nearest = rho - obstacles.radius_m[None]
        where, ring = grid.locate(np.maximum(nearest, 0.0), phi)
        for p in range(1, len(beliefs), stride):
            intensity = history["ping"][p].intensity
            xs = intensity * model.inv_background
            own, own_f = model.own_evidence(intensity), fine.own_evidence(intensity)
            for j in range(obstacles.count):
                s0, r0 = where[p, j], ring[p, j]
                if s0 < 0 or not 20.0 <= nearest[p, j] < 50.0:
                    continue
                cells = [(s, r) for s in range(grid.n_sectors) for r in (r0 - 1, r0, r0 + 1)
                         if 0 <= r < grid.n_rings]
                scores = {"point 4x2": [own[c] for c in cells],
                          f"point {FINE_BEARINGS}x2": [own_f[c] for c in cells],
                          "disc 4x2": [_disc_evidence(sc, xs, *c) for c in cells],
                          f"disc {FINE_BEARINGS}x1": [_disc_evidence(sc, xs, *c, FINE_BEARINGS, 1)
                                                      for c in cells]}
                for name, score in scores.items():
                    best = cells[int(np.argmax(score))]
                    found.setdefault((int(s0), name), []).append(best[0] == s0)
    print(f"three-fan, {maps} maps (every {stride}rd ping), seed {seed}: obstacles 20–50 m; "
          "the cell with the largest Λ among every sector's rings around the obstacle's "
          "nearest point")
    for (sector, name), hits in sorted(found.items()):
        print(f"  nearest point in sector {sector}, {name:10s}: in that sector "
              f"{np.mean(hits):.0%} of {len(hits)} obstacle-pings")


def retention(sonar: str, *, pings: int = 12, range_m: float = 40.0, points: int = 200_000,
              seed: int = 0) -> None:
    """The largest belief of one cell after k pings of prediction: operator against exact."""
    from fewbeam.scenario import YAW_LEVELS

    sc = cal.scenario_of(sonar)
    grid = sc.grid
    op = sc.operator(YAW_LEVELS // 2)           # the straight command's yaw-rate level
    tau = sc.sonar.ping_interval_s
    v, sv = sc.vehicle.surge_m_s, sc.vehicle.assumed_surge_std_m_s
    sw = sc.vehicle.assumed_yaw_rate_std_rad_s
    ring = int(range_m / grid.cell_length_m)
    rng = np.random.default_rng(seed)
    print(f"{sonar}: one cell at p = 0.99, ring {ring} ({grid.ring_edges_m[ring]:.1f} m), "
          f"{pings} pings straight at {v:.3f} m/s, assumed σ_v = {sv} m/s, σ_ω = {sw} rad/s")
    print("largest belief of one cell of the sector (operator = the onboard prediction; exact = "
          "points moved by the same motion, not re-spread)")
    zero = np.zeros(grid.shape)
    for sector in range(grid.n_sectors):
        belief = np.zeros(grid.shape)
        belief[sector, ring] = 0.99
        kept = []
        for _ in range(pings):                  # M·b: the prediction less its entering prior
            belief = op.predict(belief) - op.predict(zero)
            kept.append(belief[sector].max())
        lo, hi = grid.sector_edges_rad[sector]
        r0, r1 = grid.ring_edges_m[ring], grid.ring_edges_m[ring + 1]
        r = np.sqrt(rng.uniform(r0 ** 2, r1 ** 2, points))     # uniform by area
        theta = rng.uniform(lo, hi, points)
        x, y = r * np.cos(theta), r * np.sin(theta)
        exact = []
        for _ in range(pings):
            x = x - (v + sv * rng.standard_normal(points)) * tau
            turn = sw * tau * rng.standard_normal(points)
            x, y = x * np.cos(turn) + y * np.sin(turn), -x * np.sin(turn) + y * np.cos(turn)
            s, i = grid.locate(np.hypot(x, y), np.arctan2(y, x))
            inside = s == sector
            counts = np.bincount(i[inside], minlength=grid.n_rings)
            exact.append(0.99 * counts.max() / points)
        print(f"  sector {sector} operator " + " ".join(f"{p:.2f}" for p in kept))
        print(f"  sector {sector} exact    " + " ".join(f"{p:.2f}" for p in exact))


def _variant(sc, explanation: str, bearings: int, ranges: int):
    """``sc`` with another measurement model (explanation and quadrature)."""
    return dataclasses.replace(sc, measurement=sc.measurement.variant(
        explanation=explanation, bearing_points=bearings, range_points=ranges))


def oneping(sonar: str, maps: int, seed: int, *, explanation: str, bearings: int, ranges: int,
            point_obstacles: bool) -> None:
    """Calibration at 20–50 m of the posterior after one ping from the prior, and of the
    filtered belief, along the policy's own paths; optionally with the model's own point
    obstacles (one scatterer at each disc's nearest point) in the simulator."""
    if point_obstacles:
        fewbeam.sonar.ARC_POINTS = 1
    sc = _variant(cal.scenario_of(sonar), explanation, bearings, ranges)
    policy, grid, model = sc.policy("auto"), sc.grid, sc.measurement
    prior = np.log(grid.prior / (1.0 - grid.prior))
    one, filtered = cal.Tally.empty(grid), cal.Tally.empty(grid)
    for map_id in range(maps):
        map_rng, sensor, motion = cal.streams(seed, cal.STREAMS_EXPERIMENT, map_id)
        obstacles = sc.obstacles(map_rng)
        history = run_episode(sc, policy, obstacles, sensor, motion, record=True).history
        poses = np.array(history["pose"], dtype=float).reshape(-1, 3)
        first = [1.0 / (1.0 + np.exp(-np.clip(prior + model.llr_from_intensity(ping.intensity),
                                                -23.0, 23.0))) for ping in history["ping"]]
        cal.score_pings(one, grid, obstacles, poses, np.stack(first))
        cal.score_pings(filtered, grid, obstacles, poses, np.stack(history["belief"]))
    print(f"{sonar}, {maps} maps, seed {seed}, explanation {explanation}, {bearings} x {ranges} "
          f"points, {'point' if point_obstacles else 'disc'} obstacles; 20–50 m, cell-pings: "
          "mean p → occupied frequency (bins of ≥ 200 from 0.01 up)")
    bands = [b for b in range(cal.n_bands(grid))
             if 20.0 <= cal.band_edges_m(grid, b)[0] < 50.0]
    for name, tally in (("one ping from the prior", one), ("filtered", filtered)):
        print(f"  {name}")
        for s in range(grid.n_sectors):
            n = tally.cell_pings[s, bands].sum(axis=0)
            o = tally.occupied[s, bands].sum(axis=0)
            p = tally.p_sum[s, bands].sum(axis=0)
            edges = cal.PROBABILITY_EDGES
            cells = [f"[{edges[k]:g}, {edges[k + 1]:g}) {int(n[k])}: "
                     f"{p[k] / n[k]:.3f} → {o[k] / n[k]:.3f}"
                     for k in range(len(n)) if n[k] >= 200 and edges[k] >= 0.01]
            print(f"    sector {s}: " + "   ".join(cells))


GHOST_NEAR_M = 2.5
"""`ghosts`: an obstacle's face this close to a cell's range counts as at that range."""

FULL_TURN = 0.9
"""`ghosts`: a heading change per ping above this share of the vehicle's largest
(max turn rate × ping interval) is a full-rate turn."""


def _disc_set_ell(sc, pose, x, ranges_m, bearings_rad) -> float:
    """ℓ of a set of discs of the assumed radius and TS (centres at vehicle-frame range and
    bearing), the vehicle's own disc echo as the hypothesis, at normalised intensities x."""
    est = sc.measurement.estimate
    radius, ts = sc.measurement.obstacle_radius_m, sc.measurement.target_strength_db
    ranges_m, bearings_rad = np.asarray(ranges_m, float), np.asarray(bearings_rad, float)
    discs = Obstacles(pose.x_m + ranges_m * np.cos(pose.heading_rad + bearings_rad),
                      pose.y_m + ranges_m * np.sin(pose.heading_rad + bearings_rad),
                      radius, ts)
    snr = est.ping(pose, discs, np.random.default_rng(0)).echo_intensity / np.asarray(
        est.background)
    return float(np.sum(snr / (1.0 + snr) * x - np.log1p(snr)))


def _best_with_centre(sc, pose, x, ranges_m, bearings_rad, grid_r, grid_a) -> float:
    """The best ℓ of the discs given plus one centre disc, its centre on the grid given."""
    return max(_disc_set_ell(sc, pose, x, np.r_[ranges_m, rr], np.r_[bearings_rad, aa])
               for rr in grid_r for aa in grid_a)


def ghosts(sonar: str, maps: int, seed: int, *, band: tuple[float, float],
           cases: int) -> None:
    """The centre's false confident cells: two-sided, in turns, and what discs would say."""
    lo, hi = band
    counts = {"false": [0, 0, 0], "occupied": [0, 0, 0]}    # both sides, full turn, all
    # where the faces beside the centre lie: a guard, beyond the guards, the side sectors only
    where = {"false": [0, 0, 0], "occupied": [0, 0, 0]}
    margins, first, extra_centre, side_given_centre = [], [], [], []
    for sc, obstacles, history, beliefs, rho, phi, dist in _episodes(sonar, maps, seed):
        grid = sc.grid
        centre = grid.n_sectors // 2
        e_lo, e_hi = grid.sector_edges_rad[centre]
        r = grid.ring_centres_m
        in_band = (r >= lo) & (r < hi)
        poses = np.array(history["pose"], dtype=float).reshape(-1, 3)
        full = FULL_TURN * sc.vehicle.max_turn_rate_rad_s * sc.sonar.ping_interval_s
        turn = np.abs(np.diff(poses[:, 2], prepend=poses[0, 2])) > full
        face = rho - obstacles.radius_m[None, :]
        fan_edge = float(np.abs(grid.sector_edges_rad).max())
        guard_edge = fan_edge + math.radians(GUARD_SPAN_DEG)
        last = -10
        for p, n in zip(*np.nonzero((beliefs[:, centre] >= 0.99) & in_band[None, :]),
                        strict=True):
            kind = "occupied" if dist[p, :, centre, n].min() <= grid.cell_length_m else "false"
            near = np.abs(face[p] - r[n]) < GHOST_NEAR_M
            sides = near & ~((phi[p] > e_lo) & (phi[p] < e_hi))
            both = bool(np.any(sides & (phi[p] <= e_lo)) and np.any(sides & (phi[p] >= e_hi)))
            counts[kind][0] += both
            off = np.abs((phi[p, sides] + math.pi) % (2.0 * math.pi) - math.pi)
            where[kind][0] += bool(np.any((off > fan_edge) & (off <= guard_edge)))
            where[kind][1] += bool(np.any(off > guard_edge))
            where[kind][2] += bool(off.size and np.all(off <= fan_edge))
            counts[kind][1] += bool(turn[p])
            counts[kind][2] += 1
            if kind == "occupied" or len(margins) >= cases or p - last < 3 or not sides.any():
                continue
            last = p                       # one case per few pings: cases from many encounters
            pose = Pose(*poses[p])
            x = history["ping"][p].intensity * sc.measurement.inv_background
            view = np.nonzero(rho[p] - obstacles.radius_m < grid.ring_edges_m[-1])[0]
            truth = _disc_set_ell(sc, pose, x, rho[p, view], phi[p, view])
            at_range = [k for k in view if sides[k]]
            grid_r = np.arange(r[n] - 0.5, r[n] + 2.0 * sc.measurement.obstacle_radius_m + 0.01,
                               0.5)
            grid_a = np.linspace(e_lo, e_hi, 9)

            ranges, bearings = rho[p], phi[p]
            alternatives = [_best_with_centre(sc, pose, x, ranges[keep], bearings[keep],
                                              grid_r, grid_a)
                            for keep in ([k for k in view if k not in drop]
                                         for drop in [at_range] + [[k] for k in at_range])]
            margins.append(truth - max(alternatives))
            rest = [k for k in view if k not in at_range]
            side_alone = max(_disc_set_ell(sc, pose, x, np.r_[ranges[rest], ranges[k]],
                                           np.r_[bearings[rest], bearings[k]]) for k in at_range)
            first.append(side_alone - _best_with_centre(sc, pose, x, ranges[rest],
                                                        bearings[rest], grid_r, grid_a))
            # what the joint explanation's final LLRs would say with disc hypotheses: the
            # best centre disc's gain given the true discs (its LLR given the others, were
            # it chosen), and each true side disc's gain given the rest and the centre disc
            # that best explains them (whether the greedy search would still choose it)
            extra_centre.append(_best_with_centre(sc, pose, x, ranges[view], bearings[view],
                                                  grid_r, grid_a) - truth)
            for k in at_range:
                keep = [j for j in view if j != k]
                best_c = max(((rr, aa) for rr in grid_r for aa in grid_a),
                             key=lambda ra, keep=keep: _disc_set_ell(
                                 sc, pose, x, np.r_[ranges[keep], ra[0]],
                                 np.r_[bearings[keep], ra[1]]))
                without = _disc_set_ell(sc, pose, x, np.r_[ranges[keep], best_c[0]],
                                        np.r_[bearings[keep], best_c[1]])
                side_given_centre.append(_disc_set_ell(
                    sc, pose, x, np.r_[ranges[view], best_c[0]],
                    np.r_[bearings[view], best_c[1]]) - without)
    print(f"{sonar}, centre sector, {lo:g}–{hi:g} m, {maps} maps of seed {seed}: confident "
          "cell-pings (belief ≥ 0.99)")
    for kind, (both, turning, total) in counts.items():
        print(f"  {kind:8s} {total:6d}: a face within {GHOST_NEAR_M} m of the range on both "
              f"sides {both} ({both / max(total, 1):.0%}); in a full-rate turn {turning} "
              f"({turning / max(total, 1):.0%})")
        in_guard, beyond, fan_only = where[kind]
        print(f"  {'':8s} {'':6s}  of the faces beside the centre: one in a guard {in_guard}, "
              f"beyond the guards {beyond}, all in the side sectors {fan_only}")
    if margins:
        m, f = np.array(margins), np.array(first)
        print(f"  discs, {len(m)} false cell-pings: the true discs beat the best centre-disc "
              f"alternative in {np.sum(m > 0)} (median {np.median(m):+.1f} nats, smallest "
              f"{m.min():+.1f}); as a first pick the better true side disc beats the best "
              f"centre disc in {np.sum(f > 0)} (median {np.median(f):+.1f} nats)")
        e, g = np.array(extra_centre), np.array(side_given_centre)
        print(f"  given the true discs, the best centre disc gains in {np.sum(e > 0)} of "
              f"{len(e)} (median {np.median(e):+.1f} nats, largest {e.max():+.1f}); given the "
              f"others and the centre disc that best explains them, a true side disc at the "
              f"cell's range still gains in {np.sum(g > 0)} of {len(g)} (median "
              f"{np.median(g):+.1f}, smallest {g.min():+.1f})")


def stale(sonar: str, maps: int, seed: int, *, band: tuple[float, float]) -> None:
    """The centre's false cells at p ≥ 0.1 in a band: turns, geometry, prediction, evidence."""
    from fewbeam.onboard import OnboardSystem

    lo, hi = band
    sc = cal.scenario_of(sonar)                 # the scenario _episodes runs
    grid = sc.grid
    centre = grid.n_sectors // 2
    r = grid.ring_centres_m
    in_band = (r >= lo) & (r < hi)
    full = FULL_TURN * sc.vehicle.max_turn_rate_rad_s * sc.sonar.ping_interval_s
    bodies, sides, evidence = coverage_tables(grid, sc.measurement.obstacle_radius_m)
    onboard = OnboardSystem(sc, sc.policy("auto"))
    state = onboard._state
    total = false = turning = away = 0
    gaps, bearings, predicted, llrs = [], [], [], []
    bins = {"filtered": [0, 0, 0.0], "coverage": [0, 0, 0.0]}     # cell-pings, occupied, Σp
    for _, _, history, beliefs, _, phi, dist in _episodes(sonar, maps, seed):
        poses = np.array(history["pose"], dtype=float).reshape(-1, 3)
        turn = np.diff(poses[:, 2], prepend=poses[0, 2])
        gap = dist[:, :, centre] - grid.cell_length_m          # (pings, obstacles, rings)
        occupied = (gap <= 0.0).any(axis=1)
        covered = coverage(beliefs, bodies, sides, evidence)[:, centre]
        for name, values in (("filtered", beliefs[:, centre]), ("coverage", covered)):
            cells = (values >= 0.1) & (values < 0.5) & in_band[None, :]
            bins[name][0] += int(cells.sum())
            bins[name][1] += int((cells & occupied).sum())
            bins[name][2] += float(values[cells].sum())
        onboard.reset()
        for k, (pose, ping) in enumerate(zip(history["pose"], history["ping"], strict=True)):
            onboard.step(ping.intensity, pose.heading_rad, pose.x_m, pose.y_m)
            cells = np.nonzero((beliefs[k, centre] >= 0.1) & in_band)[0]
            total += cells.size
            for n in cells[~occupied[k, cells]]:
                nearest = int(np.argmin(gap[k, :, n]))
                false += 1
                gaps.append(gap[k, nearest, n])
                bearings.append(math.degrees(phi[k, nearest]))
                if abs(turn[k]) > full:
                    turning += 1
                    away += turn[k] * phi[k, nearest] < 0.0
                    predicted.append(state.predicted[centre, n])
                    llrs.append(state.llr[centre, n])
    print(f"{sonar}, centre sector, {lo:g}–{hi:g} m, {maps} maps of seed {seed}: filtered "
          f"cell-pings at p ≥ 0.1 {total}, no grown disc meets {false}; of those, in a "
          f"full-rate turn {turning} (turning away from the nearest obstacle {away})")
    if false:
        g, b = np.array(gaps), np.array(bearings)
        print(f"  gap to the nearest grown disc: median {np.median(g):.1f} m, within 1 m "
              f"{np.sum(g <= 1.0)}, largest {g.max():.1f} m; its bearing |φ| median "
              f"{np.median(np.abs(b)):.0f}°, 10–90 % {np.percentile(np.abs(b), 10):.0f}–"
              f"{np.percentile(np.abs(b), 90):.0f}°")
    if predicted:
        q = (10, 50, 90)
        print("  in the turns, predicted belief " + " / ".join(
            f"{np.percentile(predicted, v):.3f}" for v in q) + ", LLR " + " / ".join(
            f"{np.percentile(llrs, v):+.2f}" for v in q) + " nats (10th / 50th / 90th "
            "percentiles)")
    for name, (n, k, p_sum) in bins.items():
        print(f"  {name:8s} [0.1, 0.5): {n} cell-pings, mean p {p_sum / max(n, 1):.3f}, "
              f"occupied {k / max(n, 1):.3f}")


def confident(sonar: str, maps: int, seed: int, *, band: tuple[float, float]) -> None:
    """The centre's false confident cells in a band (coverage ≥ 0.99, no grown disc meets
    them), which check (a) counts: which term of the coverage makes them, how the ping
    made their face, and whether they stay when the centre is predicted at its prior."""
    from fewbeam.mapping.llr import llr_into
    from fewbeam.mapping.update import bayes_update_into
    from fewbeam.onboard import OnboardSystem, new_state, onboard_model

    lo, hi = band
    sc = cal.scenario_of(sonar)
    grid = sc.grid
    centre = grid.n_sectors // 2
    in_band = (grid.ring_centres_m >= lo) & (grid.ring_centres_m < hi)
    full = FULL_TURN * sc.vehicle.max_turn_rate_rad_s * sc.sonar.ping_interval_s
    tables = coverage_tables(grid, sc.measurement.obstacle_radius_m)
    policy = sc.policy("auto")
    onboard = OnboardSystem(sc, policy)
    state = onboard._state
    model, spare = onboard_model(sc, policy), new_state(sc, policy)
    prior = grid.prior_cells[centre]
    rows = {True: [], False: []}        # occupied or not: per confident cell-ping
    for _, _, history, beliefs, _, phi, dist in _episodes(sonar, maps, seed):
        poses = np.array(history["pose"], dtype=float).reshape(-1, 3)
        turn = np.diff(poses[:, 2], prepend=poses[0, 2])
        gap = dist[:, :, centre] - grid.cell_length_m
        occupied = (gap <= 0.0).any(axis=1)
        covered = coverage(beliefs, *tables)[:, centre]
        onboard.reset()
        for k, (pose, ping) in enumerate(zip(history["pose"], history["ping"], strict=True)):
            onboard.step(ping.intensity, pose.heading_rad, pose.x_m, pose.y_m)
            p = beliefs[k, centre]
            cells = np.nonzero((covered[k] >= 0.99) & in_band)[0]
            if not cells.size:
                continue
            # the same ping explained against a prediction with the centre at its prior
            spare.predicted[:] = state.predicted if k else beliefs[0]
            spare.predicted[centre] = prior
            llr_into(spare.llr, np.ascontiguousarray(ping.intensity), spare.predicted,
                     model.llr, spare.llr_scratch)
            bayes_update_into(spare.belief, spare.predicted, spare.llr, model.log_odds_limit,
                              spare.scratch)
            for n in cells:
                own, front = p[n] >= 0.99, n + 1 < p.size and p[n + 1] >= 0.99
                face = n if own else n + 1 if front else n
                nearest = int(np.argmin(gap[k, :, n]))
                rows[bool(occupied[k, n])].append((
                    own, front, abs(turn[k]) > full, state.predicted[centre, face],
                    state.llr[centre, face], gap[k, nearest, n],
                    abs(math.degrees(phi[k, nearest])), spare.belief[centre, face] >= 0.99))
    print(f"{sonar}, centre sector, {lo:g}–{hi:g} m, {maps} maps of seed {seed}: coverage ≥ "
          "0.99 cell-pings, occupied and false")
    for occ in (True, False):
        a = np.array(rows[occ], dtype=float).reshape(-1, 8)
        if not len(a):
            continue

        def spread(v):
            return " / ".join(f"{np.percentile(v, q):.3g}" for q in (10, 50, 90))
        print(f"  {'occupied' if occ else 'false'} {len(a)}: the cell itself {a[:, 0].mean():.2f}, "
              f"the ring in front of a face {a[:, 1].mean():.2f}, in a full-rate turn "
              f"{a[:, 2].mean():.2f}")
        print(f"    their face (10th / 50th / 90th percentiles): predicted p {spread(a[:, 3])}, "
              f"the ping's LLR {spread(a[:, 4])} nats; the nearest obstacle's grown disc "
              f"{spread(a[:, 5])} m away, at |φ| {spread(a[:, 6])}°")
        print(f"    with the centre predicted at its prior, the face stays at ≥ 0.99 in "
              f"{a[:, 7].mean():.2f}")


class _BearingBelief:
    """The prototype of ``bearing``: the belief, and each cell's face bearing (NaN: none)."""

    def __init__(self, sc, policy):
        self.sc, self.grid, self.model = sc, sc.grid, sc.measurement
        grid, model = self.grid, self.model
        self.edges = np.asarray(grid.sector_edges_rad)
        n_sectors, n_p, n_u = model.quadrature_shape
        lo, hi = self.edges[:, 0], self.edges[:, 1]
        self.spacing = (hi - lo) / n_p
        points = lo[:, None] + (hi - lo)[:, None] * ((np.arange(n_p) + 0.5) / n_p)[None, :]
        self.point_bearing = np.repeat(points, n_u, axis=1)               # (S, P·U)
        a, length = model.obstacle_radius_m, grid.cell_length_m
        # half-angle of a disc's chord one ring behind its nearest point
        self.half = np.arctan(math.sqrt(2.0 * a * length + length * length)
                              / grid.ring_centres_m)
        self.grown = a + length
        straight = [v for v in range(YAW_LEVELS) if sc.level_yaw_rate(v) == 0.0][0]
        self.translation = sc.operator(straight).matrix                    # no entering prior
        self.steering, self.names = sc.steering(policy), [x.name for x in policy.actions]

    def face_bearing(self, intensity) -> np.ndarray:
        """(S, N) the mean quadrature bearing of each cell weighted by its point likelihoods."""
        model = self.model
        n_sectors, n_p, n_u = model.quadrature_shape
        x = (intensity * model.inv_background).ravel()
        taps = x[model.gather]
        g = model.g.reshape(n_sectors * n_p, n_u, *taps.shape[1:])
        ell = np.einsum("kutn,utn->kun", g, taps).reshape(n_sectors, n_p * n_u, -1)
        ell = (ell + model.const)[:self.grid.n_sectors]
        weight = np.exp(ell - ell.max(axis=1, keepdims=True))
        weight /= weight.sum(axis=1, keepdims=True)
        return np.einsum("sqn,sq->sn", weight, self.point_bearing[:self.grid.n_sectors])

    def predict(self, p, bearing, level) -> tuple[np.ndarray, np.ndarray]:
        """One ping interval: the translation carries belief and (belief-weighted) bearings,
        the forward step turns a bearing outward, then the rotation by the commanded turn
        moves a face with a bearing into the sectors its chord overlaps, in proportion."""
        sc, grid = self.sc, self.grid
        r = grid.ring_centres_m
        has = ~np.isnan(bearing)
        moved = (self.translation @ p.ravel()).reshape(grid.shape)
        weight = (self.translation @ (p * has).ravel()).reshape(grid.shape)
        total = (self.translation @ (p * np.where(has, bearing, 0.0)).ravel()).reshape(
            grid.shape)
        has = weight > 0.5 * np.maximum(moved, 1e-30)
        theta = np.where(has, total / np.maximum(weight, 1e-300), 0.0)
        step = sc.vehicle.surge_m_s * sc.sonar.ping_interval_s
        theta = np.arctan2(r * np.sin(theta), r * np.cos(theta) - step) - (
            sc.level_yaw_rate(level) * sc.sonar.ping_interval_s)
        operator = sc.operator(level)
        rotation = operator.factors[0]                                      # (S', S, N)
        out = np.einsum("tsn,sn->tn", rotation, np.where(has, 0.0, moved))
        carried, carried_w = np.zeros(grid.shape), np.zeros(grid.shape)
        for s, n in zip(*np.nonzero(has), strict=True):
            lo, hi = theta[s, n] - self.half[n], theta[s, n] + self.half[n]
            share = np.clip(np.minimum(hi, self.edges[:, 1]) - np.maximum(lo, self.edges[:, 0]),
                            0.0, None) / (hi - lo)
            out[:, n] += moved[s, n] * share
            carried[:, n] += moved[s, n] * share * theta[s, n]
            carried_w[:, n] += moved[s, n] * share
        out = np.clip(out + operator.prior_entering, 1e-12, 1.0 - 1e-12)
        keep = carried_w > 0.5 * out
        return out, np.where(keep, carried / np.maximum(carried_w, 1e-300), np.nan)

    def lateral(self, belief, bearing, table, spread) -> np.ndarray:
        """The coverage's lateral term: faces with a bearing by the geometry of a grown disc
        at bearings ± ``spread`` quadrature spacings, the others by ``table``."""
        n_sectors, n = belief.shape
        nearest = belief.copy()
        nearest[:, 1:] *= 1.0 - belief[:, :-1]
        has = ~np.isnan(bearing)
        out = np.zeros_like(belief)
        plain = np.where(has, 0.0, nearest)
        for d in range(min(table.shape[0], n)):
            np.maximum(out[1:, d:], plain[:-1, :n - d] * table[d, 1:, 0, d:], out=out[1:, d:])
            np.maximum(out[:-1, d:], plain[1:, :n - d] * table[d, :-1, 1, d:],
                       out=out[:-1, d:])
        offsets = np.linspace(-spread, spread, 9)
        length = self.grid.cell_length_m
        for s, i in zip(*np.nonzero(has & (nearest > 1e-3)), strict=True):
            phi = bearing[s, i] + offsets * self.spacing[s]
            rho = np.full(phi.size, (i + 0.5) * length + self.grown)
            dist = cal.cell_distance_m(rho[None, :], phi[None, :], self.grid.ring_edges_m,
                                       self.edges)[0]
            met = (dist <= self.grown).mean(axis=0)
            for t in (s - 1, s + 1):
                if 0 <= t < n_sectors:
                    np.maximum(out[t], nearest[s, i] * met[t], out=out[t])
        return out


def bearing(sonar: str, maps: int, seed: int, *, evidence: float, spread: float) -> None:
    """Calibration of a belief that keeps each face's bearing (open-loop prototype)."""
    from fewbeam.onboard import OnboardSystem

    sc = cal.scenario_of(sonar)
    policy = sc.policy("auto")
    grid = sc.grid
    proto = _BearingBelief(sc, policy)
    bodies, sides, own = coverage_tables(grid, sc.measurement.obstacle_radius_m)
    onboard = OnboardSystem(sc, policy)
    state = onboard._state
    tallies = {"today's belief": cal.Tally.empty(grid),
               "bearing-carrying rotation": cal.Tally.empty(grid),
               "and the lateral term from the bearings": cal.Tally.empty(grid)}
    for map_id in range(maps):
        map_rng, sensor, motion = cal.streams(seed, cal.STREAMS_EXPERIMENT, map_id)
        obstacles = sc.obstacles(map_rng)
        history = run_episode(sc, policy, obstacles, sensor, motion, record=True).history
        poses = np.array(history["pose"], dtype=float).reshape(-1, 3)
        onboard.reset()
        p = sc.initial_belief().copy()
        theta = np.full(grid.shape, np.nan)
        beliefs, lateral = [], []
        for k, ping in enumerate(history["ping"]):
            if k:
                level = int(_level(proto.steering, proto.names.index(history["action"][k - 1]),
                                   history["pose"][k - 1].heading_rad))
                p, theta = proto.predict(p, theta, level)
            state.belief[:] = p
            state.level[0] = -1                 # predicted here: the update only
            onboard.update(ping.intensity)
            p = state.belief.copy()
            heard = state.llr > evidence
            theta = np.where(heard, proto.face_bearing(ping.intensity), theta)
            theta = np.where(p > 1e-3, theta, np.nan)      # a cleared cell forgets its face
            beliefs.append(p)
            lateral.append(proto.lateral(p, theta, sides, spread))
        today = np.stack(history["belief"])
        mine = np.stack(beliefs)
        cal.score_pings(tallies["today's belief"], grid, obstacles, poses,
                        coverage(today, bodies, sides, own))
        cal.score_pings(tallies["bearing-carrying rotation"], grid, obstacles, poses,
                        coverage(mine, bodies, sides, own))
        cal.score_pings(tallies["and the lateral term from the bearings"], grid, obstacles,
                        poses, np.maximum(coverage(mine, bodies), np.stack(lateral)))
    print(f"{sonar}, {maps} maps of seed {seed}, open-loop replay; evidence {evidence:g} nats, "
          f"lateral bearing spread ±{spread:g} quadrature spacings")
    for name, tally in tallies.items():
        rows = cal.check_rows(sonar, grid, tally)
        print(f"{name}: {sum(row.ok for row in rows)} of {len(rows)} rows pass")
        for line in cal.check_table(rows, markdown=False):
            print("  " + line)


TERM_NAMES = ("own", "behind", "body", "starboard", "port")
"""The coverage's terms as ``terms`` prints them (:class:`~fewbeam.mapping.coverage.CoverageTerms`;
the last two: a face across the edge to starboard, to port)."""


def terms(sonar: str, maps: int, seed: int, *, band: tuple[float, float],
          bin_: tuple[float, float] = (0.5, 0.9)) -> None:
    """Which of the coverage's terms sets its cells in ``bin_``, and each one's reliability."""
    sc = cal.scenario_of(sonar)
    grid = sc.grid
    tables = coverage_tables(grid, sc.measurement.obstacle_radius_m)
    depth = tables[0].shape[0]
    rings = (grid.ring_centres_m >= band[0]) & (grid.ring_centres_m < band[1])
    by_term = np.zeros((grid.n_sectors, len(TERM_NAMES), 3))          # (count, Σ value, occupied)
    by_depth = np.zeros((grid.n_sectors, 2, depth, 3))                # in bin_, and at ≥ 0.1
    for _, _, _, beliefs, _, _, gap in _episodes(sonar, maps, seed):
        occupied = (gap <= grid.cell_length_m).any(axis=1)[..., rings]
        t = coverage_terms(beliefs, *tables)
        stacked = np.stack([t.own, t.behind, t.body, t.lateral[0], t.lateral[1]])[..., rings]
        value = stacked.max(axis=0)
        setter = stacked.argmax(axis=0)
        nearest = beliefs.copy()
        nearest[..., 1:] *= 1.0 - beliefs[..., :-1]
        n = grid.n_rings
        best = np.zeros_like(beliefs)
        at = np.zeros(beliefs.shape, dtype=int)                       # the d that sets the body
        for d in range(1, min(depth, n)):
            v = np.zeros_like(beliefs)
            v[..., d:] = nearest[..., :n - d] * tables[0][d, :, d:]
            up = v > best
            best[up] = v[up]
            at[up] = d
        at = at[..., rings]
        in_bin = (value >= bin_[0]) & (value < bin_[1])
        for s in range(grid.n_sectors):
            v, o, k = value[:, s], occupied[:, s], setter[:, s]
            for term in range(len(TERM_NAMES)):
                m = in_bin[:, s] & (k == term)
                by_term[s, term] += (m.sum(), v[m].sum(), o[m].sum())
            for row, m in enumerate((in_bin[:, s], value[:, s] >= 0.1)):
                for d in range(1, depth):
                    sel = m & (k == 2) & (at[:, s] == d)
                    by_depth[s, row, d] += (sel.sum(), v[sel].sum(), o[sel].sum())
    mid = int(np.searchsorted(grid.ring_centres_m, 0.5 * (band[0] + band[1])))
    print(f"{sonar}, {maps} maps, seed {seed}, {band[0]:g}–{band[1]:g} m: the coverage's "
          f"cell-pings in [{bin_[0]:g}, {bin_[1]:g}) by the term that sets them; count: mean "
          f"coverage → occupied")
    for s in range(grid.n_sectors):
        parts = [f"{name} {int(c)}: {v / c:.3f} → {o / c:.3f}"
                 for name, (c, v, o) in zip(TERM_NAMES, by_term[s], strict=True) if c]
        print(f"  sector {s}: " + "; ".join(parts))
    print(f"  the body term by depth d behind the nearest face ring (in the bin | at ≥ 0.1 | "
          f"h[d] at {grid.ring_centres_m[mid]:.0f} m)")
    for s in range(grid.n_sectors):
        print(f"  sector {s}:")
        for d in range(1, depth):
            cells = []
            for c, v, o in by_depth[s, :, d]:
                cells.append(f"{int(c):6d} {v / c:.3f} → {o / c:.3f}" if c else f"{0:6d}")
            print(f"    d = {d:2d}: " + " | ".join(cells) + f" | {tables[0][d, s, mid]:.3f}")


def _guards_beyond(n_mapped: int, sector: int) -> list[int]:
    """The guard sectors (starboard n_mapped, port n_mapped + 1) beyond an edge sector's
    outer edge: one for a side sector, both for a single sector, none for an inner one."""
    return [n_mapped] * (sector == 0) + [n_mapped + 1] * (sector == n_mapped - 1)


def _explained_by(model, picks, sector, ring) -> str:
    """What of the set S lies within NEIGHBOUR_RINGS of ring ``ring``: its sector, the guard
    beyond its outer edge, another guard, other mapped sectors, or nothing."""
    n = model.n_mapped
    beyond = _guards_beyond(n, sector)
    found = []
    for s, r in picks:
        if abs(r - ring) > NEIGHBOUR_RINGS:
            continue
        found.append("its sector" if s == sector else "the guard beyond it" if s in beyond
                     else "a guard" if s >= n else f"sector {s}")
    return " + ".join(sorted(set(found))) or "nothing"


def edge(sonar: str, maps: int, seed: int, *, band: tuple[float, float]) -> None:
    """Where the echo of each missing obstacle-ping went (check b of ``fewbeam calibrate``)."""
    sc = cal.scenario_of(sonar)
    grid, model = sc.grid, sc.measurement
    tables = coverage_tables(grid, model.obstacle_radius_m)
    edge_rad = grid.sector_edges_rad[[0, -1], [0, 1]]
    counts = {s: {} for s in range(grid.n_sectors)}
    seen = np.zeros(grid.n_sectors, dtype=int)
    rows = []                       # (|bearing| to the fan's edge, its Λ̃, the guard's, prior)
    second = 0
    for _, obstacles, history, beliefs, *_ in _episodes(sonar, maps, seed):
        if not obstacles.count:
            continue
        poses = np.array(history["pose"], dtype=float).reshape(-1, 3)
        o = cal.obstacle_pings(grid, obstacles, poses, coverage(beliefs, *tables))
        prior = None
        for p, i in zip(*np.nonzero(o.counted & (o.nearest_m >= band[0])
                                    & (o.nearest_m < band[1])), strict=True):
            s, n = int(o.sector[p, i]), int(o.ring[p, i])
            seen[s] += 1
            if o.category[p, i] != cal.MISSING:
                continue
            if prior is None:
                prior = predicted_beliefs(sc, sc.policy("auto"), history)
            intensity = history["ping"][p].intensity
            what = _explained_by(model, model.explanation_set(intensity, prior[p]), s, n)
            counts[s][what] = counts[s].get(what, 0) + 1
            own = model.own_evidence(intensity)
            m = model.n_mapped
            guard = _guards_beyond(m, s) or [m, m + 1]
            rings = slice(max(n - NEIGHBOUR_RINGS, 0), n + NEIGHBOUR_RINGS + 1)
            phi = o.azimuth_rad[p, i]
            to_edge = min(abs(phi - edge_rad[0]), abs(edge_rad[1] - phi))
            rows.append((math.degrees(to_edge), own[s, rings].max(), own[guard, rings].max(),
                         prior[p][o.touches[p, i]].max()))
            others = np.delete(np.arange(obstacles.count), i)
            second += bool(np.any((np.abs(o.nearest_m[p, others] - o.nearest_m[p, i]) < 4.0)
                                  & (o.sector[p, others] >= 0)))
    print(f"{sonar}, {maps} maps, seed {seed}, {band[0]:g}–{band[1]:g} m: the missing "
          f"obstacle-pings by what the ping's explanation S holds within {NEIGHBOUR_RINGS} rings "
          f"of their nearest point's ring (replayed against the belief each was measured "
          f"against)")
    for s in range(grid.n_sectors):
        total = sum(counts[s].values())
        parts = "; ".join(f"{k} {v}" for k, v in sorted(counts[s].items(), key=lambda kv: -kv[1]))
        print(f"  sector {s}: {total} missing of {seen[s]}" + (f": {parts}" if parts else ""))
    if rows:
        a = np.array(rows)
        q = np.percentile(a, [25, 50, 75], axis=0)
        print(f"  of all {len(rows)}: another obstacle within 4 m of their range in the fan "
              f"{second}; quartiles: to the fan's edge {q[0, 0]:.1f} / {q[1, 0]:.1f} / "
              f"{q[2, 0]:.1f}°, their sector's largest Λ̃ there {q[0, 1]:.0f} / {q[1, 1]:.0f} / "
              f"{q[2, 1]:.0f}, the guard's beyond it (an inner sector's: either) {q[0, 2]:.0f} / "
              f"{q[1, 2]:.0f} / {q[2, 2]:.0f} nats, their cells' predicted belief "
              f"{q[0, 3]:.2f} / {q[1, 3]:.2f} / {q[2, 3]:.2f}")


def collisions(sonar: str, maps: int, seed: int, *, obstacles: int, last: int) -> None:
    from fewbeam.campaign.experiments import load_experiment
    from fewbeam.campaign.runner import scenario_for, streams
    from fewbeam.onboard import OnboardSystem

    e = load_experiment("density")
    labels = [s.label for s in e.settings]
    si = labels.index(f"world.n_obstacles = {obstacles}")
    first = scenario_for(e, si, e.sonars[0])
    hits = {}
    for s in e.sonars:
        sc, outcomes = scenario_for(e, si, s), []
        policy = sc.policy("auto")
        for m in range(maps):
            world = first.obstacles(streams(seed, e.name, m)[0])
            outcomes.append(run_episode(sc, policy, world, *streams(seed, e.name, m)[1:]).outcome)
        hits[s.name] = [m for m, o in enumerate(outcomes) if o.name == "COLLISION"]
        counts = {o.name: outcomes.count(o) for o in sorted(set(outcomes), key=str)}
        print(f"{s.name}: {counts}; collisions on maps {hits[s.name]}")
    sc = scenario_for(e, si, fewbeam.sonar.preset(sonar))
    policy = sc.policy("auto")
    names = [a.name for a in policy.actions]
    for m in hits[sonar]:
        world = first.obstacles(streams(seed, e.name, m)[0])
        r = run_episode(sc, policy, world, *streams(seed, e.name, m)[1:], record=True)
        h = r.history
        ox, oy = np.asarray(world.x_m), np.asarray(world.y_m)
        end = h["pose"][-1]
        struck = int(np.argmin(np.hypot(ox - end.x_m, oy - end.y_m)))
        others = [n for n, maps_hit in hits.items() if m in maps_hit and n != sonar]
        print(f"map {m}: {sonar} collides at {r.time_s:.1f} s (also: {', '.join(others) or '-'})")
        onboard = OnboardSystem(sc, policy)
        for k, (pose, ping) in enumerate(zip(h["pose"], h["ping"], strict=True)):
            a = onboard.step(ping.intensity, pose.heading_rad, pose.x_m, pose.y_m)
            if k < r.pings - last:
                continue
            near = []
            for i in range(ox.size):
                d = math.hypot(ox[i] - pose.x_m, oy[i] - pose.y_m)
                if d < 35.0:
                    b = math.degrees(math.atan2(oy[i] - pose.y_m, ox[i] - pose.x_m)
                                     - pose.heading_rad)
                    mark = "*" if i == struck else ""
                    near.append(f"{mark}{d:.0f} m {(b + 180) % 360 - 180:+.0f}°")
            p = " ".join(f"{v:.2f}" for v in onboard._state.p_actions)
            loss = " ".join(f"{v:.0f}" for v in onboard._state.risk)
            print(f"  ping {k:3d} {names[a]:9s} P(C|a) {p}  loss {loss} | {', '.join(near)}")


def pool(runs) -> None:
    """The checks of several calibrate runs, row by row (``pool``)."""
    checks = [cal.read_checks(run) for run in runs]
    whole = sum(all(r.ok for r in rows) for rows in checks)
    print(f"{len(checks)} runs; all rows pass on {whole}")
    for line in cal.pooled_table(cal.pool_checks(checks), markdown=False):
        print(line)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("what", choices=("behind-faces", "vanishing", "sectors", "joint",
                                         "localise", "retention", "oneping", "ghosts",
                                         "stale", "confident", "bearing", "terms",
                                         "edge", "collisions", "pool"))
    parser.add_argument("--sonar", default="three-fan",
                        help="behind-faces, sectors, retention, ghosts, stale, bearing, terms, "
                        "edge: a preset [three-fan]")
    parser.add_argument("--maps", type=int, default=100, help="maps [100]")
    parser.add_argument("--seed", type=int, default=1000,
                        help="campaign seed [1000, the development seed]")
    parser.add_argument("--explanation", default=EXPLANATIONS[0], choices=EXPLANATIONS,
                        help=f"oneping: how a ping's evidence is shared [{EXPLANATIONS[0]}]")
    parser.add_argument("--bearings", type=int, default=BEARING_POINTS,
                        help=f"oneping: bearing points [{BEARING_POINTS}]")
    parser.add_argument("--ranges", type=int, default=RANGE_POINTS,
                        help=f"oneping: range points [{RANGE_POINTS}]")
    parser.add_argument("--point-obstacles", action="store_true",
                        help="oneping: simulate each obstacle as one point at its nearest point")
    parser.add_argument("--band", type=float, nargs=2, default=(10.0, 20.0),
                        metavar=("LO", "HI"),
                        help="ghosts, stale, confident, terms, edge: range band, m [10 20]")
    parser.add_argument("--cases", type=int, default=12,
                        help="ghosts: false cell-pings scored with discs [12]")
    parser.add_argument("--evidence", type=float, default=1.0,
                        help="bearing: LLR above which a ping sets a cell's bearing, nats [1]")
    parser.add_argument("--spread", type=float, default=0.5,
                        help="bearing: the lateral term's bearing spread, quadrature "
                        "spacings [0.5]")
    parser.add_argument("--obstacles", type=int, default=10,
                        help="collisions: the density setting [10]")
    parser.add_argument("--last", type=int, default=8,
                        help="collisions: pings shown before each collision [8]")
    parser.add_argument("--runs", nargs="+", default=(), metavar="DIR",
                        help="pool: output directories of fewbeam calibrate, one per seed")
    args = parser.parse_args()
    if args.what == "pool":
        if not args.runs:
            parser.error("pool needs --runs DIR [DIR ...]")
        pool(args.runs)
    elif args.what == "edge":
        edge(args.sonar, args.maps, args.seed, band=tuple(args.band))
    elif args.what == "terms":
        terms(args.sonar, args.maps, args.seed, band=tuple(args.band))
    elif args.what == "collisions":
        collisions(args.sonar, args.maps, args.seed, obstacles=args.obstacles, last=args.last)
    elif args.what == "bearing":
        bearing(args.sonar, args.maps, args.seed, evidence=args.evidence, spread=args.spread)
    elif args.what == "stale":
        stale(args.sonar, args.maps, args.seed, band=tuple(args.band))
    elif args.what == "confident":
        confident(args.sonar, args.maps, args.seed, band=tuple(args.band))
    elif args.what == "ghosts":
        ghosts(args.sonar, args.maps, args.seed, band=tuple(args.band), cases=args.cases)
    elif args.what == "oneping":
        oneping(args.sonar, args.maps, args.seed, explanation=args.explanation,
                bearings=args.bearings, ranges=args.ranges,
                point_obstacles=args.point_obstacles)
    elif args.what == "behind-faces":
        behind_faces(args.sonar, args.maps, args.seed)
    elif args.what == "retention":
        retention(args.sonar)
    elif args.what == "sectors":
        sectors(args.sonar, args.maps, args.seed)
    elif args.what == "joint":
        joint(args.maps, args.seed)
    elif args.what == "localise":
        localise(args.maps, args.seed)
    else:
        vanishing(args.maps, args.seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
