"""How well the onboard belief matches the sea: ``fewbeam calibrate`` (issue 13, part 1).

Each sonar's own policy (``auto``) is run on N maps of the paper's default
scenario, and at every ping the belief after the update — its coverage
marginal (:mod:`fewbeam.mapping.coverage`: the bodies behind believed faces,
and across sector edges, included) — is scored against the true obstacles at the true pose.  The
belief's grid is the vehicle frame at the vehicle's true pose: wherever the
onboard motion model has put the evidence, that is where the vehicle
believes the water to be occupied.

Two tallies, per (sonar, sector, 10 m range band):

* **cells** — every cell at every ping, by probability bin: how many, how
  many are *occupied* (the cell intersects an obstacle's disc grown by one
  ring length l_c), and the sums of p, p² and p over the occupied ones, from
  which the observed frequency, the mean prediction, the Brier score and the
  expected calibration error follow;
* **obstacles** — every (obstacle, ping) whose nearest point to the vehicle
  lies in a cell: *shown* (the largest belief over the cells its grown disc
  intersects is ≥ 0.5), *elsewhere only* (not shown, but a cell within 5 m of
  its disc is ≥ 0.5) or *missing*.

Maps and noise streams are those of map i of the density experiment's
10-obstacle setting of ``fewbeam reproduce --seed S``
(:func:`fewbeam.campaign.runner.streams`), so map i is the same map with the
same noise for every sonar, and each calibrated episode is one of that
campaign's episodes.  Only the public faces of the model are used
(:func:`fewbeam.episode.run_episode` with ``record=True``, the scenario's
grid), so the scoring does not change when the measurement model does.
"""

from __future__ import annotations

import csv
import math
import operator
import os
import sys
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import NamedTuple

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from .._config import ConfigError, check_output_directory  # noqa: E402
from ..episode import Outcome, run_episode, warm_up  # noqa: E402
from ..mapping.coverage import coverage, coverage_tables  # noqa: E402
from ..scenario import Scenario  # noqa: E402
from ..sonar import PRESETS, load_sonar  # noqa: E402
from .runner import die_with_parent, duration, streams  # noqa: E402

PROBABILITY_EDGES = np.array([0.0, 1e-6, 1e-3, 0.01, 0.1, 0.5, 0.9, 0.99, 0.999, 1.0])
"""Edges of the probability bins (issue 13): log-spaced towards 0 and 1, where a belief
that is wrong costs most.  Bin k is [edge k, edge k+1); the last includes 1."""

BAND_M = 10.0
"""Width of a range band, m.  A cell belongs to the band of its centre range; an obstacle
to the band of its nearest point."""

SHOWN_P = 0.5
"""An obstacle is *shown* when a cell its grown disc intersects is at least this likely
(the same 0.5 as the episode's first-detection range)."""

NEAR_M = 5.0
"""An obstacle not shown is *elsewhere only* when a cell within this distance of its disc,
m, is at least :data:`SHOWN_P` likely: seen, but misplaced."""

CHECK_BANDS_M = (10.0, 50.0)
"""The ranges, m, over which issue 13's acceptance checks apply (the 50 m design range)."""

CONFIDENT_P = 0.99
TARGET_CONFIDENT_OCCUPIED = 0.90
TARGET_MISSING = 0.02
MIN_BIN_CELL_PINGS = 1000
MAX_BIN_GAP = 0.15
"""Issue 13's acceptance checks, per sonar, sector and band of :data:`CHECK_BANDS_M`:
(a) of the cell-pings at p ≥ ``CONFIDENT_P``, at least ``TARGET_CONFIDENT_OCCUPIED`` are
occupied; (b) at most ``TARGET_MISSING`` of the obstacle-pings are missing; (c) every bin
holding at least ``MIN_BIN_CELL_PINGS`` cell-pings has |observed − mean predicted| ≤
``MAX_BIN_GAP``."""

STREAMS_EXPERIMENT = "density"
"""The experiment whose seeds give the maps: its 10-obstacle setting is the paper's default
scenario, and its maps are drawn as every experiment's are (:func:`streams`)."""

DEFAULT_MAPS = 200
MAPS_PER_TASK = 5
"""Maps run by one task.  Fixed, not derived from the number of workers, so that the sums
are added in the same order, and give the same bits, whatever ``--workers``."""

PING_CHUNK = 32
"""Pings scored at once: bounds the (pings × obstacles × cells) distance array (~6 MB)."""

CALIBRATION_CSV = "calibration.csv"
OBSTACLES_CSV = "obstacles.csv"
BINS_CSV = "bins.csv"
FIGURE_PNG = "reliability.png"
SUMMARY_MD = "summary.md"
POOLED_MD = "pooled.md"

CALIBRATION_COLUMNS = ("sonar", "sector", "range_lo_m", "range_hi_m", "p_lo", "p_hi",
                       "cell_pings", "occupied")
OBSTACLES_COLUMNS = ("sonar", "sector", "range_lo_m", "range_hi_m", "obstacle_pings", "shown",
                     "elsewhere_only", "missing")
BINS_COLUMNS = CALIBRATION_COLUMNS + ("p_sum", "p_squared_sum", "p_occupied_sum")
"""``bins.csv``: the rows of ``calibration.csv`` with the sums that the mean prediction, the
Brier score and the calibration error are computed from (p over all cell-pings, p², and p
over the occupied ones)."""

N_BINS = PROBABILITY_EDGES.size - 1
SHOWN, ELSEWHERE, MISSING = range(3)


# --------------------------------------------------------------------------- geometry


def cell_distance_m(range_m, azimuth_rad, ring_edges_m, sector_edges_rad) -> np.ndarray:
    """Distance from vehicle-frame points to every cell of a polar grid, m (0 inside a cell).

    A cell is the annular sector [r₁, r₂] × [θ₁, θ₂].  For a point at range ρ
    and azimuth φ inside the angular interval, the nearest point of the cell
    is on the same ray, at the radial gap

    .. math:: d = \\max(r_1 - \\rho,\\; \\rho - r_2,\\; 0);

    outside it, it is on the nearer radial edge (the nearest point of an arc
    that does not contain φ is one of its ends): for the edge at θ,
    t = clip(ρ cos(φ − θ), r₁, r₂) and d² = ρ² + t² − 2ρt cos(φ − θ).

    Parameters
    ----------
    range_m, azimuth_rad : arrays of one shape ``P``: the points' range, m, and azimuth,
        rad (vehicle frame, positive to port; any turn).
    ring_edges_m : (n_rings + 1,) ring edges, m.
    sector_edges_rad : (n_sectors, 2) ``[low, high]`` azimuths, rad, within (−π, π].

    Returns
    -------
    array of shape ``P + (n_sectors, n_rings)``, m.
    """
    rho = np.asarray(range_m, dtype=float)[..., None, None]
    phi = np.asarray(azimuth_rad, dtype=float)[..., None, None]
    phi = (phi + np.pi) % (2.0 * np.pi) - np.pi
    rings = np.asarray(ring_edges_m, dtype=float)
    r_lo, r_hi = rings[:-1], rings[1:]
    sectors = np.asarray(sector_edges_rad, dtype=float).reshape(-1, 2)
    low, high = sectors[:, 0, None], sectors[:, 1, None]
    inside = (phi >= low) & (phi <= high)
    radial = np.maximum(np.maximum(r_lo - rho, rho - r_hi), 0.0)
    edge_sq = None
    for edge in (low, high):
        cos = np.cos(phi - edge)
        t = np.clip(rho * cos, r_lo, r_hi)
        sq = np.maximum(rho * rho + t * t - 2.0 * rho * t * cos, 0.0)
        edge_sq = sq if edge_sq is None else np.minimum(edge_sq, sq)
    return np.where(inside, radial, np.sqrt(edge_sq))


def obstacle_bearings(obstacles, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Range (m) and azimuth (rad, vehicle frame, positive to port) of every obstacle's centre
    from every pose (n, 3: x, y, heading), each of shape (n, n_obstacles)."""
    dx = obstacles.x_m[None, :] - poses[:, 0, None]
    dy = obstacles.y_m[None, :] - poses[:, 1, None]
    ch, sh = np.cos(poses[:, 2, None]), np.sin(poses[:, 2, None])
    forward, left = dx * ch + dy * sh, dy * ch - dx * sh
    return np.hypot(forward, left), np.arctan2(left, forward)


def probability_bin(p) -> np.ndarray:
    """Index of the :data:`PROBABILITY_EDGES` bin of each probability (1 in the last bin)."""
    k = np.searchsorted(PROBABILITY_EDGES, np.asarray(p, dtype=float), side="right") - 1
    return np.clip(k, 0, N_BINS - 1)


def n_bands(grid) -> int:
    """Number of :data:`BAND_M` range bands of a grid (the last may be partly beyond it)."""
    return int(math.ceil(grid.max_range_m / BAND_M - 1e-9))


def band_edges_m(grid, band: int) -> tuple[float, float]:
    """(low, high) range of a band, m; the last band's high is the grid's maximum range."""
    return band * BAND_M, min((band + 1) * BAND_M, grid.max_range_m)


# --------------------------------------------------------------------------- tallies


@dataclass
class Tally:
    """The counts and sums of one sonar; arrays indexed (sector, band, bin or category)."""

    cell_pings: np.ndarray
    occupied: np.ndarray
    p_sum: np.ndarray
    p_squared_sum: np.ndarray
    p_occupied_sum: np.ndarray
    obstacles: np.ndarray           # (n_sectors, n_bands, 3): shown, elsewhere only, missing
    episodes: int = 0
    pings: int = 0
    outcomes: dict = field(default_factory=dict)

    @classmethod
    def empty(cls, grid) -> Tally:
        shape = (grid.n_sectors, n_bands(grid), N_BINS)
        return cls(np.zeros(shape, dtype=np.int64), np.zeros(shape, dtype=np.int64),
                   np.zeros(shape), np.zeros(shape), np.zeros(shape),
                   np.zeros((grid.n_sectors, n_bands(grid), 3), dtype=np.int64))

    def add(self, other: Tally) -> None:
        for name in ("cell_pings", "occupied", "p_sum", "p_squared_sum", "p_occupied_sum",
                     "obstacles"):
            getattr(self, name)[...] += getattr(other, name)
        self.episodes += other.episodes
        self.pings += other.pings
        for k, v in other.outcomes.items():
            self.outcomes[k] = self.outcomes.get(k, 0) + v


class ObstaclePings(NamedTuple):
    """Every (ping, obstacle) of some pings, as ``score_pings`` counts them
    (:func:`obstacle_pings`); arrays (n_pings, n_obstacles) unless said."""

    category: np.ndarray        # SHOWN, ELSEWHERE or MISSING
    counted: np.ndarray         # its nearest point lies in a cell (it is an obstacle-ping)
    sector: np.ndarray          # the cell of its nearest point (−1: none)
    ring: np.ndarray
    nearest_m: np.ndarray       # the nearest point's range, m
    azimuth_rad: np.ndarray     # its centre's (and nearest point's) azimuth, vehicle frame
    touches: np.ndarray         # (n_pings, n_obstacles, n_sectors, n_rings): the cells its
    #                             disc grown by one ring length meets


def obstacle_pings(grid, obstacles, poses: np.ndarray, beliefs: np.ndarray) -> ObstaclePings:
    """Each obstacle at each of some pings, against the beliefs (n, n_sectors, n_rings) at the
    true poses (n, 3): *shown* (a cell its grown disc meets is ≥ ``SHOWN_P``), *elsewhere
    only* (not shown, but a cell within ``NEAR_M`` of its disc is) or *missing*, and where
    its nearest point lies (``obstacles`` must hold at least one)."""
    rho, phi = obstacle_bearings(obstacles, poses)
    dist = cell_distance_m(rho, phi, grid.ring_edges_m, grid.sector_edges_rad)
    grown = np.asarray(obstacles.radius_m) + grid.cell_length_m
    near = np.asarray(obstacles.radius_m) + NEAR_M
    touches = dist <= grown[None, :, None, None]
    b = beliefs[:, None]
    shown = np.where(touches, b, -1.0).max(axis=(2, 3)) >= SHOWN_P
    nearby = np.where(dist <= near[None, :, None, None], b, -1.0).max(axis=(2, 3))
    category = np.where(shown, SHOWN, np.where(nearby >= SHOWN_P, ELSEWHERE, MISSING))
    nearest_m = rho - obstacles.radius_m[None, :]
    sector, ring = grid.locate(np.maximum(nearest_m, 0.0), phi)
    counted = (sector >= 0) & (nearest_m > 0.0)
    return ObstaclePings(category, counted, sector, ring, nearest_m, phi, touches)


def score_pings(tally: Tally, grid, obstacles, poses: np.ndarray, beliefs: np.ndarray) -> None:
    """Add pings to ``tally``: the beliefs (n, n_sectors, n_rings) at the true poses (n, 3)
    (x, y, heading; world frame, m and rad), against the true ``obstacles``."""
    n_s, n_r = grid.shape
    bands = n_bands(grid)
    ring_band = np.minimum((grid.ring_centres_m // BAND_M).astype(np.intp), bands - 1)
    cell_key = ((np.arange(n_s)[:, None] * bands + ring_band[None, :]) * N_BINS)
    size = n_s * bands * N_BINS
    for start in range(0, len(poses), PING_CHUNK):
        pose = poses[start:start + PING_CHUNK]
        belief = beliefs[start:start + PING_CHUNK]
        n = len(pose)
        if obstacles.count:
            o = obstacle_pings(grid, obstacles, pose, belief)
            occupied = o.touches.any(axis=1)
            band = (np.maximum(o.nearest_m, 0.0) // BAND_M).astype(np.intp)
            key = (o.sector * bands + np.minimum(band, bands - 1)) * 3 + o.category
            tally.obstacles += np.bincount(key[o.counted], minlength=n_s * bands * 3).reshape(
                tally.obstacles.shape)
        else:
            occupied = np.zeros((n,) + grid.shape, dtype=bool)
        key = (cell_key[None] + probability_bin(belief)).ravel()
        p = belief.ravel()
        occ = occupied.ravel()
        shape = tally.cell_pings.shape
        tally.cell_pings += np.bincount(key, minlength=size).reshape(shape)
        tally.occupied += np.bincount(key[occ], minlength=size).reshape(shape)
        tally.p_sum += np.bincount(key, weights=p, minlength=size).reshape(shape)
        tally.p_squared_sum += np.bincount(key, weights=p * p, minlength=size).reshape(shape)
        tally.p_occupied_sum += np.bincount(key[occ], weights=p[occ],
                                            minlength=size).reshape(shape)
    tally.pings += len(poses)


_SCENARIOS: dict[str, Scenario] = {}


def scenario_of(spec: str) -> Scenario:
    """The paper's default scenario with the sonar ``spec`` (built once per process)."""
    if spec not in _SCENARIOS:
        _SCENARIOS[spec] = Scenario.build(load_sonar(spec))
    return _SCENARIOS[spec]


def run_maps(spec: str, map_ids: tuple[int, ...], seed: int) -> Tally:
    """The tally of sonar ``spec``'s own policy on some maps (one task)."""
    sc = scenario_of(spec)
    policy = sc.policy("auto")
    tally = Tally.empty(sc.grid)
    tables = coverage_tables(sc.grid, sc.measurement.obstacle_radius_m)
    for map_id in map_ids:
        map_rng, sensor, motion = streams(seed, STREAMS_EXPERIMENT, map_id)
        obstacles = sc.obstacles(map_rng)
        result = run_episode(sc, policy, obstacles, sensor, motion, record=True)
        history = result.history
        if history["belief"] and history["belief"][0] is not None:
            poses = np.array(history["pose"], dtype=float).reshape(-1, 3)
            beliefs = coverage(np.stack(history["belief"]), *tables)
            score_pings(tally, sc.grid, obstacles, poses, beliefs)
        tally.episodes += 1
        tally.outcomes[str(result.outcome)] = tally.outcomes.get(str(result.outcome), 0) + 1
    return tally


# --------------------------------------------------------------------------- the command


def _new_or_empty(out: str | Path, writes: str) -> Path:
    """``out`` as a path, refused unless it can be created or is an empty directory."""
    path = check_output_directory(out)
    if path.is_dir() and any(path.iterdir()):
        raise ConfigError(f"--out {out}: is not empty; {writes} into a new or empty directory")
    return path


def check_calibration(sonars: list[str], out: str | Path, *, maps: int, seed: int = 0,
                      workers: int = 1) -> dict[str, Scenario]:
    """Refuse what cannot run before any work; returns each sonar's scenario, by its name.

    ``sonars``: presets or TOML files (each once); ``maps``, ``workers`` ≥ 1 and ``seed`` ≥
    0, whole; ``out`` a new or empty directory that can be created or written in.
    """
    for name, value, minimum in (("--maps", maps, 1), ("--workers", workers, 1),
                                 ("--seed", seed, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise ConfigError(f"{name} {value!r}: expected a whole number ≥ {minimum}")
    if not sonars:
        raise ConfigError("--sonar: no sonar given")
    _new_or_empty(out, f"calibrate writes {CALIBRATION_CSV}, {OBSTACLES_CSV}, {BINS_CSV}, "
                       f"{FIGURE_PNG} and {SUMMARY_MD}")
    scenarios: dict[str, Scenario] = {}
    specs: dict[str, str] = {}
    for spec in sonars:
        try:
            sc = scenario_of(spec)
        except (ConfigError, ValueError) as err:
            raise ConfigError(f"--sonar {spec}: {err}") from None
        name = sc.sonar.name
        if name in scenarios:
            raise ConfigError(f"--sonar {spec}: sonar {name!r} is given twice"
                              + ("" if specs[name] == spec else f" (also as {specs[name]})"))
        scenarios[name], specs[name] = sc, spec
    return scenarios


@dataclass
class Calibration:
    """What ``fewbeam calibrate`` measured: the tallies and grids by sonar name, and its files."""

    tallies: dict[str, Tally]
    grids: dict[str, object]
    maps: int
    seed: int
    elapsed_s: float
    files: list[Path] = field(default_factory=list)

    def checks(self) -> list[CheckRow]:
        """Issue 13's acceptance checks, per sonar, sector and band of :data:`CHECK_BANDS_M`."""
        return [row for name in self.tallies for row in check_rows(
            name, self.grids[name], self.tallies[name])]


class Progress:
    """Episodes done on standard error: a tqdm bar on a terminal, else a line every ``every_s``."""

    def __init__(self, total: int, *, mode: str, every_s: float = 10.0):
        self.total, self.done, self.mode, self.every_s = total, 0, mode, every_s
        self.start = self.last = time.monotonic()
        self.bar = (tqdm(total=total, unit="episode", smoothing=0.05, file=sys.stderr)
                    if mode == "bar" else None)
        if mode == "lines":
            self._print(f"{total} episodes to run; a line every {every_s:g} s")

    @staticmethod
    def _print(text: str) -> None:
        print(f"fewbeam: {text}", file=sys.stderr, flush=True)

    def update(self, n: int) -> None:
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
        elif self.mode == "lines" and time.monotonic() - self.last >= self.every_s:
            self.last = time.monotonic()
            rate = self.done / max(self.last - self.start, 1e-9)
            self._print(f"{self.done}/{self.total} episodes, {rate:.3g} episodes/s, about "
                        f"{duration((self.total - self.done) / rate)} left")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        elif self.mode == "lines":
            self._print(f"{self.done}/{self.total} episodes in "
                        f"{duration(time.monotonic() - self.start)}")


def calibrate(sonars: list[str] | None = None, out: str | Path = "fewbeam-calibration", *,
              maps: int = DEFAULT_MAPS, seed: int = 0, workers: int = 1,
              progress: bool | None = None) -> Calibration:
    """Run and score every sonar's own policy on ``maps`` paired maps; write the files to ``out``.

    ``sonars``: presets or TOML files (default: every preset).  ``workers``
    local processes (1: in this process); the results do not depend on it.
    ``progress``: None a bar on a terminal and otherwise a line every 10 s on
    standard error; True always the bar; False nothing.  Everything is checked
    (:func:`check_calibration`) before any episode runs; the directory is
    created only when the results are written.
    """
    sonars = list(sonars) if sonars else list(PRESETS)
    scenarios = check_calibration(sonars, out, maps=maps, seed=seed, workers=workers)
    specs = dict(zip(scenarios, sonars, strict=True))
    tasks = [(specs[name], tuple(range(k, min(k + MAPS_PER_TASK, maps))), seed)
             for name in scenarios for k in range(0, maps, MAPS_PER_TASK)]
    t0 = time.perf_counter()
    warm_up()
    mode = "off" if progress is False else "bar" if progress or sys.stderr.isatty() else "lines"
    bar = Progress(maps * len(scenarios), mode=mode)
    try:
        if workers == 1:
            results = []
            for task in tasks:
                results.append(run_maps(*task))
                bar.update(len(task[1]))
        else:
            results = _run_parallel(tasks, workers, bar)
    finally:
        bar.close()
    by_spec = {spec: name for name, spec in specs.items()}
    tallies = {name: Tally.empty(sc.grid) for name, sc in scenarios.items()}
    for task, tally in zip(tasks, results, strict=True):     # in task order: the same sums
        tallies[by_spec[task[0]]].add(tally)
    result = Calibration(tallies, {name: sc.grid for name, sc in scenarios.items()}, maps, seed,
                         time.perf_counter() - t0)
    result.files = write_outputs(result, out)
    return result


def seed_directory(out: str | Path, seed: int) -> Path:
    """Where :func:`calibrate_seeds` writes seed ``seed``'s run: ``out/seed-<seed>``."""
    return Path(out) / f"seed-{seed}"


def calibrate_seeds(sonars: list[str] | None = None, out: str | Path = "fewbeam-calibration",
                    *, seeds, maps: int = DEFAULT_MAPS, workers: int = 1,
                    progress: bool | None = None,
                    on_seed=None) -> tuple[list[Calibration], list[PooledCheck], Path]:
    """:func:`calibrate` on each of ``seeds`` (``out/seed-S``), then the checks pooled over them
    (:func:`pool_checks`) in ``out/pooled.md``; returns the runs, the pooled rows and that file.

    One 200-map run's share of missing obstacle-pings in the worst band has a standard
    deviation of about 0.4 points from seed to seed (``docs/belief-log.md`` §12–13), so
    whether the belief meets a check is better read from many seeds than from one.
    ``pooled.md`` is written again as each run ends, so a campaign stopped part-way leaves
    the pooled checks of the seeds it finished; ``on_seed(result)`` is called then too.
    Everything is checked before the first episode runs.
    """
    try:
        seeds = [operator.index(v) for v in seeds]
    except TypeError:
        raise ConfigError(f"--seeds {seeds!r}: expected whole numbers ≥ 0") from None
    if not seeds or min(seeds) < 0:
        raise ConfigError(f"--seeds {seeds!r}: expected one or more whole numbers ≥ 0")
    if len(set(seeds)) < len(seeds):
        twice = min(v for v, k in Counter(seeds).items() if k > 1)
        raise ConfigError(f"--seeds: seed {twice} is given twice")
    path = _new_or_empty(out, f"calibrate --seeds writes a directory seed-S per seed and "
                              f"{POOLED_MD}")
    sonars = list(sonars) if sonars else list(PRESETS)
    check_calibration(sonars, seed_directory(out, seeds[0]), maps=maps, seed=seeds[0],
                      workers=workers)
    runs, pooled, file = [], [], path / POOLED_MD
    for seed in seeds:
        runs.append(calibrate(sonars, seed_directory(out, seed), maps=maps, seed=seed,
                              workers=workers, progress=progress))
        pooled = pool_checks([run.checks() for run in runs])
        file.write_text(pooled_markdown(runs, pooled, planned=seeds))
        if on_seed is not None:
            on_seed(runs[-1])
    return runs, pooled, file


def _run_parallel(tasks: list, workers: int, bar: Progress) -> list[Tally]:
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"),
                               initializer=die_with_parent, initargs=(os.getpid(),))
    try:
        futures = [pool.submit(run_maps, *task) for task in tasks]
        results = []
        for task, future in zip(tasks, futures, strict=True):
            results.append(future.result())
            bar.update(len(task[1]))
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
    return results


# --------------------------------------------------------------------------- summaries


def _in_checked_bands(grid) -> np.ndarray:
    """Indices of the bands inside :data:`CHECK_BANDS_M`."""
    lo, hi = CHECK_BANDS_M
    return np.array([b for b in range(n_bands(grid))
                     if band_edges_m(grid, b)[0] >= lo and band_edges_m(grid, b)[1] <= hi],
                    dtype=np.intp)


def scores(tally: Tally, sector: int, bands) -> tuple[int, float, float]:
    """(cell-pings, Brier score, expected calibration error) of one sector over some bands.

    .. math:: \\mathrm{BS} = \\frac1N \\sum (p - o)^2, \\qquad
              \\mathrm{ECE} = \\sum_k \\frac{n_k}{N}\\,|\\bar o_k - \\bar p_k|
              = \\frac1N \\sum_k |O_k - P_k|

    with o ∈ {0, 1} occupied, n_k, O_k, P_k the count, occupied count and sum
    of p of bin k.  NaN when there is no cell-ping.
    """
    n = tally.cell_pings[sector, bands].sum(axis=0)
    occ = tally.occupied[sector, bands].sum(axis=0)
    p = tally.p_sum[sector, bands].sum(axis=0)
    total = int(n.sum())
    if total == 0:
        return 0, math.nan, math.nan
    brier = (tally.p_squared_sum[sector, bands].sum() - 2.0 * tally.p_occupied_sum[
        sector, bands].sum() + occ.sum()) / total
    return total, float(brier), float(np.abs(occ - p).sum() / total)


@dataclass
class CheckRow:
    """Issue 13's acceptance checks in one (sonar, sector, band)."""

    sonar: str
    sector: int
    range_lo_m: float
    range_hi_m: float
    confident: int            # cell-pings at p ≥ CONFIDENT_P
    confident_occupied: int
    obstacle_pings: int
    missing: int
    worst_gap: float          # largest |observed − mean p| over bins with ≥ MIN_BIN_CELL_PINGS
    worst_bin: int            # its bin, −1 if no bin is that full

    @property
    def confident_ok(self) -> bool:
        return (self.confident == 0
                or self.confident_occupied >= TARGET_CONFIDENT_OCCUPIED * self.confident)

    @property
    def missing_ok(self) -> bool:
        return self.missing <= TARGET_MISSING * self.obstacle_pings

    @property
    def gap_ok(self) -> bool:
        return self.worst_bin < 0 or self.worst_gap <= MAX_BIN_GAP

    @property
    def ok(self) -> bool:
        return self.confident_ok and self.missing_ok and self.gap_ok


def check_rows(name: str, grid, tally: Tally) -> list[CheckRow]:
    rows = []
    for sector in range(grid.n_sectors):
        for band in _in_checked_bands(grid):
            ix = sector, band
            rows.append(_check_row(name, sector, *band_edges_m(grid, band),
                                   tally.cell_pings[ix], tally.occupied[ix], tally.p_sum[ix],
                                   tally.obstacles[ix]))
    return rows


def _check_row(name, sector, lo_m, hi_m, n, occupied, p_sum, obstacles) -> CheckRow:
    """One row's checks from its bins' cell-pings, occupied cell-pings and sums of p (N_BINS
    each) and its obstacle-pings shown, elsewhere only and missing."""
    confident = PROBABILITY_EDGES[:-1] >= CONFIDENT_P
    full = n >= MIN_BIN_CELL_PINGS
    gap = np.abs(occupied - p_sum) / np.maximum(n, 1)
    worst = int(np.argmax(np.where(full, gap, -1.0))) if full.any() else -1
    return CheckRow(name, sector, lo_m, hi_m, int(n[confident].sum()),
                    int(occupied[confident].sum()), int(obstacles.sum()),
                    int(obstacles[MISSING]), float(gap[worst]) if worst >= 0 else math.nan,
                    worst)


def _percent(k: int, n: int) -> str:
    return f"{100.0 * k / n:.1f} %" if n else "–"


def _bin_label(k: int) -> str:
    return f"[{PROBABILITY_EDGES[k]:g}, {PROBABILITY_EDGES[k + 1]:g})"


def _sector_label(grid, sector: int) -> str:
    lo, hi = np.degrees(grid.sector_edges_rad[sector])
    return f"{sector} [{lo:+.1f}°, {hi:+.1f}°]"


def _table_lines(head: tuple, body: list[tuple], *, markdown: bool) -> list[str]:
    """A table as lines: Markdown, or plain columns padded for a terminal."""
    if markdown:
        return (["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
                + ["| " + " | ".join(row) + " |" for row in body])
    widths = [max(len(x) for x in col) for col in zip(head, *body, strict=True)]
    return ["  ".join(x.ljust(w) for x, w in zip(row, widths, strict=True)).rstrip()
            for row in (head, *body)]


def check_table(rows: list[CheckRow], *, markdown: bool) -> list[str]:
    """The acceptance checks as table lines (Markdown, or plain columns for a terminal)."""
    head = ("sonar", "sector", "band (m)", f"(a) occupied at p ≥ {CONFIDENT_P:g}",
            "(b) obstacle-pings missing", f"(c) worst bin gap (n ≥ {MIN_BIN_CELL_PINGS})", "all")
    body = []
    for r in rows:
        a = (f"{_percent(r.confident_occupied, r.confident)} "
             f"({r.confident_occupied}/{r.confident})" if r.confident else "none at p ≥ 0.99")
        b = f"{_percent(r.missing, r.obstacle_pings)} ({r.missing}/{r.obstacle_pings})"
        c = (f"{r.worst_gap:.3f} in {_bin_label(r.worst_bin)}" if r.worst_bin >= 0
             else "no bin that full")
        body.append((r.sonar, str(r.sector), f"{r.range_lo_m:g}–{r.range_hi_m:g}",
                     f"{a} {'pass' if r.confident_ok else 'FAIL'}",
                     f"{b} {'pass' if r.missing_ok else 'FAIL'}",
                     f"{c} {'pass' if r.gap_ok else 'FAIL'}", "pass" if r.ok else "FAIL"))
    return _table_lines(head, body, markdown=markdown)


def read_checks(out: str | Path) -> list[CheckRow]:
    """Issue 13's acceptance checks of a finished ``fewbeam calibrate`` run, read back from its
    ``bins.csv`` and ``obstacles.csv`` in ``out``: the rows it printed, in the same order
    (sonar, sector, band), with the same values.  The bands checked are those whose range
    in the files lies inside :data:`CHECK_BANDS_M` (the files give a band's upper edge to 6
    significant digits: a sonar whose maximum range is not would be read to that
    precision)."""
    out = Path(out)
    with open(out / BINS_CSV, newline="") as f:
        bins = list(csv.DictReader(f))
    with open(out / OBSTACLES_CSV, newline="") as f:
        obstacles = {_row_key(r): r for r in csv.DictReader(f)}
    lo_m, hi_m = CHECK_BANDS_M
    grouped: dict[tuple, list[dict]] = {}
    for r in bins:
        if float(r["range_lo_m"]) >= lo_m and float(r["range_hi_m"]) <= hi_m:
            grouped.setdefault(_row_key(r), []).append(r)
    rows = []
    for key, group in grouped.items():
        if len(group) != N_BINS:
            raise ValueError(f"{out / BINS_CSV}: {len(group)} bins for {key}, not {N_BINS}")
        if key not in obstacles:
            raise ValueError(f"{out / OBSTACLES_CSV}: no row for {key}")
        if [float(r["p_lo"]) for r in group] != PROBABILITY_EDGES[:-1].tolist():
            raise ValueError(f"{out / BINS_CSV}: the bins of {key} are not {_bin_label(0)} "
                             f"… {_bin_label(N_BINS - 1)} in order")
        counts = [np.array([int(r[c]) for r in group]) for c in ("cell_pings", "occupied")]
        p_sum = np.array([float(r["p_sum"]) for r in group])
        obs = obstacles[key]
        categories = np.array([int(obs[c]) for c in OBSTACLES_COLUMNS[-3:]])  # SHOWN …
        rows.append(_check_row(*key, *counts, p_sum, categories))
    return rows


def _row_key(row: dict) -> tuple[str, int, float, float]:
    return row["sonar"], int(row["sector"]), float(row["range_lo_m"]), float(row["range_hi_m"])


class PooledCheck(NamedTuple):
    """One (sonar, sector, band)'s acceptance checks over several runs (:func:`pool_checks`)."""

    sonar: str
    sector: int
    range_lo_m: float
    range_hi_m: float
    runs: int                   # runs that hold this row
    passing: int                # runs where all three checks pass
    confident_occupied: int     # (a), pooled: the occupied cell-pings at p ≥ CONFIDENT_P of
    confident: int              # every run, of so many
    lowest_confident: float     # (a): the lowest share occupied at p ≥ CONFIDENT_P (NaN: none)
    missing: int                # (b), pooled: the missing obstacle-pings of every run
    obstacle_pings: int
    missing_mean: float         # (b), per run: the mean, standard deviation and largest share
    missing_sd: float           # missing (runs with no obstacle-ping left out; sd NaN
    missing_max: float          # below two runs)
    missing_over: int           # runs over TARGET_MISSING
    largest_gap: float          # (c): the largest worst-bin gap (NaN: no bin that full)


def pool_checks(runs: list[list[CheckRow]]) -> list[PooledCheck]:
    """The checks of several runs of ``fewbeam calibrate`` (seeds), row by row: how many runs
    pass, (a) and (b) pooled, (b)'s spread from run to run, the extremes of (a) and (c).  One run's
    share missing varies from seed to seed (a map's obstacle-pings are correlated), so the
    pooled share is the belief's expected rate and the spread what one run of its maps may
    show."""
    by_key: dict[tuple, list[CheckRow]] = {}
    for rows in runs:
        for r in rows:
            by_key.setdefault((r.sonar, r.sector, r.range_lo_m, r.range_hi_m), []).append(r)
    pooled = []
    for key, rows in by_key.items():
        share = np.array([r.missing / r.obstacle_pings for r in rows if r.obstacle_pings])
        confident = [r.confident_occupied / r.confident for r in rows if r.confident]
        gaps = [r.worst_gap for r in rows if r.worst_bin >= 0]
        pooled.append(PooledCheck(
            *key, len(rows), sum(r.ok for r in rows),
            sum(r.confident_occupied for r in rows), sum(r.confident for r in rows),
            min(confident) if confident else math.nan,
            sum(r.missing for r in rows), sum(r.obstacle_pings for r in rows),
            float(share.mean()) if share.size else math.nan,
            float(share.std(ddof=1)) if share.size > 1 else math.nan,
            float(share.max()) if share.size else math.nan,
            sum(not r.missing_ok for r in rows), max(gaps) if gaps else math.nan))
    return pooled


def pooled_table(pooled: list[PooledCheck], *, markdown: bool) -> list[str]:
    """The pooled checks (:func:`pool_checks`) as table lines (Markdown, or plain columns)."""
    def share(x: float, digits: int = 2) -> str:
        return "–" if math.isnan(x) else f"{100 * x:.{digits}f} %"

    over = f"{100 * TARGET_MISSING:g} %"
    head = ("sonar", "sector", "band (m)", "runs passing",
            f"(a) occupied at p ≥ {CONFIDENT_P:g}, pooled", "(a) lowest run", "(b) pooled",
            "(b) per run: mean ± sd, largest", f"runs over {over}", "(c) largest gap")
    body = []
    for p in pooled:
        whole = p.missing / p.obstacle_pings if p.obstacle_pings else math.nan
        sure = p.confident_occupied / p.confident if p.confident else math.nan
        body.append((p.sonar, str(p.sector), f"{p.range_lo_m:g}–{p.range_hi_m:g}",
                     f"{p.passing} of {p.runs}",
                     f"{share(sure, 1)} ({p.confident_occupied}/{p.confident})",
                     share(p.lowest_confident, 1),
                     f"{share(whole)} ({p.missing}/{p.obstacle_pings})",
                     f"{share(p.missing_mean)} ± {share(p.missing_sd)}, {share(p.missing_max)}",
                     str(p.missing_over),
                     "–" if math.isnan(p.largest_gap) else f"{p.largest_gap:.3f}"))
    return _table_lines(head, body, markdown=markdown)


def pooled_markdown(runs: list[Calibration], pooled: list[PooledCheck], *,
                    planned: list[int] | None = None) -> str:
    """``pooled.md`` of :func:`calibrate_seeds`: the seeds, each run's rows passing, the pooled
    checks; ``planned``, the seeds asked for, names those not run (yet)."""
    seeds = [run.seed for run in runs]
    left = [v for v in (planned or []) if v not in seeds]
    checks = [run.checks() for run in runs]
    passing = [sum(r.ok for r in rows) for rows in checks]
    whole = sum(p == len(rows) for p, rows in zip(passing, checks, strict=True))
    lines = [f"# Calibration of the onboard belief over {len(runs)} seeds "
             f"({runs[0].maps} maps each)", "",
             f"`fewbeam calibrate` on the seeds {', '.join(map(str, seeds))}, one run each "
             "(`seed-S/`, with its own files and `summary.md`). "
             f"All rows pass on {whole} of the {len(runs)} runs."
             + (f" Not run (yet): {', '.join(map(str, left))}." if left else ""), "",
             "| seed | rows passing |", "|---|---|"]
    lines += [f"| {seed} | {p} of {len(rows)} |"
              for seed, p, rows in zip(seeds, passing, checks, strict=True)]
    lines += ["", "## The checks pooled over the runs", "",
              f"(a) the occupied cell-pings at p ≥ {CONFIDENT_P:g} of every run summed, and the "
              "lowest share of any run; (b) the missing obstacle-pings of every run summed, "
              "then each run's share (its mean, standard deviation and largest) and the runs "
              f"over {100 * TARGET_MISSING:g} %; (c) the largest worst-bin gap of any run. "
              "A map's pings are correlated, so a pooled share is the belief's expected rate "
              "and the spread what one run may show.", ""]
    lines += pooled_table(pooled, markdown=True)
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- files


def write_outputs(result: Calibration, out: str | Path) -> list[Path]:
    """Write the CSV files, the reliability diagram and the summary into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cal, bins, obs = [",".join(CALIBRATION_COLUMNS)], [",".join(BINS_COLUMNS)], [
        ",".join(OBSTACLES_COLUMNS)]
    for name, tally in result.tallies.items():
        grid = result.grids[name]
        for sector in range(grid.n_sectors):
            for band in range(n_bands(grid)):
                lo, hi = band_edges_m(grid, band)
                where = f"{name},{sector},{lo:g},{hi:.6g}"
                for k in range(N_BINS):
                    ix = sector, band, k
                    counts = (f"{where},{PROBABILITY_EDGES[k]:g},{PROBABILITY_EDGES[k + 1]:g},"
                              f"{tally.cell_pings[ix]},{tally.occupied[ix]}")
                    cal.append(counts)
                    sums = (tally.p_sum[ix], tally.p_squared_sum[ix], tally.p_occupied_sum[ix])
                    bins.append(counts + "".join(f",{float(v)!r}" for v in sums))
                shown, elsewhere, missing = tally.obstacles[sector, band]
                obs.append(f"{where},{shown + elsewhere + missing},{shown},{elsewhere},"
                           f"{missing}")
    files = []
    for filename, lines in ((CALIBRATION_CSV, cal), (OBSTACLES_CSV, obs), (BINS_CSV, bins)):
        (out / filename).write_text("\n".join(lines) + "\n")
        files.append(out / filename)
    files.append(reliability_figure(result, out / FIGURE_PNG))
    (out / SUMMARY_MD).write_text(summary_markdown(result))
    files.append(out / SUMMARY_MD)
    return files


def reliability_figure(result: Calibration, path: Path) -> Path:
    """Observed frequency against mean predicted probability per bin, 10–50 m, one panel per
    sonar and sector, on logit axes (the bins are log-spaced towards 0 and 1)."""
    names = list(result.tallies)
    columns = max(result.grids[n].n_sectors for n in names)
    fig, axes = plt.subplots(len(names), columns, figsize=(3.6 * columns, 3.4 * len(names)),
                             squeeze=False)
    floor, ceiling = 1e-7, 1.0 - 1e-7
    diagonal = np.logspace(-7, 0, 400)
    diagonal = np.unique(np.concatenate([diagonal, 1.0 - diagonal]))
    diagonal = diagonal[(diagonal > floor) & (diagonal < ceiling)]
    lo_m, hi_m = CHECK_BANDS_M
    for row, name in enumerate(names):
        grid, tally = result.grids[name], result.tallies[name]
        bands = _in_checked_bands(grid)
        for sector in range(columns):
            ax = axes[row, sector]
            if sector >= grid.n_sectors:
                ax.axis("off")
                continue
            n = tally.cell_pings[sector, bands].sum(axis=0)
            occ = tally.occupied[sector, bands].sum(axis=0)
            p = tally.p_sum[sector, bands].sum(axis=0)
            has = n > 0
            mean_p = np.clip(p[has] / n[has], floor, ceiling)
            observed = occ[has] / n[has]
            zero, one = observed <= floor, observed >= ceiling
            shown_y = np.clip(observed, floor, ceiling)
            ax.fill_between(diagonal, np.clip(diagonal - MAX_BIN_GAP, floor, ceiling),
                            np.clip(diagonal + MAX_BIN_GAP, floor, ceiling), color="0.85",
                            lw=0, label=f"±{MAX_BIN_GAP:g}")
            ax.plot(diagonal, diagonal, color="0.4", lw=0.8, ls="--", label="calibrated")
            ax.plot(mean_p, shown_y, color="C0", lw=0.8, alpha=0.6)
            inside = ~(zero | one)
            ax.plot(mean_p[inside], shown_y[inside], "o", color="C0", ms=4, label="observed")
            ax.plot(mean_p[zero], shown_y[zero], "v", mfc="none", color="C3", ms=5,
                    label="observed 0 (drawn at the edge)")
            ax.plot(mean_p[one], shown_y[one], "^", mfc="none", color="C3", ms=5,
                    label="observed 1 (drawn at the edge)")
            for k, (x_, y_, count) in enumerate(zip(mean_p, shown_y, n[has], strict=True)):
                ax.annotate(f"{count:.2g}", (x_, y_), textcoords="offset points",
                            xytext=(4, -9 if k % 2 else 4), fontsize=5.5, color="0.25")
            ax.set_xscale("logit")
            ax.set_yscale("logit")
            ax.set_xlim(floor, ceiling)
            ax.set_ylim(floor, ceiling)
            ax.tick_params(labelsize=6)
            ax.grid(alpha=0.3)
            ax.set_title(f"{name}, sector {_sector_label(grid, sector)}", fontsize=8)
            if sector == 0:
                ax.set_ylabel("observed frequency (occupied)", fontsize=7)
            if row == len(names) - 1:
                ax.set_xlabel("mean predicted probability", fontsize=7)
            if row == 0 and sector == 0:
                ax.legend(fontsize=6, loc="upper left")
    fig.suptitle(f"reliability of the belief, {lo_m:g}–{hi_m:g} m, {result.maps} maps "
                 f"(numbers: cell-pings per bin)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def summary_markdown(result: Calibration) -> str:
    """``summary.md``: episodes, Brier score and calibration error, the acceptance checks."""
    lo_m, hi_m = CHECK_BANDS_M
    lines = [f"# Calibration of the onboard belief ({result.maps} maps, seed {result.seed})", "",
             f"Each sonar's own policy (`auto`) on map 0–{result.maps - 1} of the density "
             f"experiment's 10-obstacle setting (the paper's default scenario) of `fewbeam "
             f"reproduce --seed {result.seed}`, scored at every ping against the true obstacles "
             f"at the true pose. A cell is occupied when it intersects an obstacle's disc grown "
             f"by one ring length. Ran in {duration(result.elapsed_s)}.", "",
             "| sonar | episodes | pings | " + " | ".join(o.value for o in Outcome) + " |",
             "|---|---|---|" + "---|" * len(Outcome)]
    for name, t in result.tallies.items():
        lines.append(f"| {name} | {t.episodes} | {t.pings} | "
                     + " | ".join(str(t.outcomes.get(o.value, 0)) for o in Outcome) + " |")
    lines += ["", "## Brier score and expected calibration error", "",
              "Per sonar and sector, over all ranges, over "
              f"{lo_m:g}–{hi_m:g} m, and per band of {lo_m:g}–{hi_m:g} m "
              "(N: cell-pings; ECE over the probability bins).", "",
              "| sonar | sector | ranges (m) | N | Brier | ECE |", "|---|---|---|---|---|---|"]
    for name, tally in result.tallies.items():
        grid = result.grids[name]
        checked = _in_checked_bands(grid)
        for sector in range(grid.n_sectors):
            groups = [("all", np.arange(n_bands(grid))), (f"{lo_m:g}–{hi_m:g}", checked)]
            groups += [("{:g}–{:g}".format(*band_edges_m(grid, b)), np.array([b]))
                       for b in checked]
            for label, bands in groups:
                n, brier, ece = scores(tally, sector, bands)
                lines.append(f"| {name} | {_sector_label(grid, sector)} | {label} | {n} | "
                             f"{brier:.3g} | {ece:.3g} |")
    lines += ["", "## Acceptance checks (issue 13)", "",
              f"(a) ≥ {TARGET_CONFIDENT_OCCUPIED:.0%} of the cell-pings at p ≥ {CONFIDENT_P:g} "
              f"occupied; (b) ≤ {TARGET_MISSING:.0%} of the obstacle-pings missing (no cell "
              f"of the grown disc, and none within {NEAR_M:g} m of the disc, at p ≥ "
              f"{SHOWN_P:g}); (c) every bin with ≥ {MIN_BIN_CELL_PINGS} cell-pings within "
              f"±{MAX_BIN_GAP:g} of its observed frequency (the worst such bin is shown). "
              "Sectors are numbered from starboard to port.", ""]
    rows = result.checks()
    lines += check_table(rows, markdown=True)
    passed = sum(r.ok for r in rows)
    lines += ["", f"{passed} of {len(rows)} (sonar, sector, band) rows pass all three checks.",
              "", f"Files: `{CALIBRATION_CSV}`, `{OBSTACLES_CSV}`, `{BINS_CSV}` (the bins with "
              f"the sums of p, p² and p over the occupied cells), `{FIGURE_PNG}`.", ""]
    return "\n".join(lines)


__all__ = ["BAND_M", "CALIBRATION_COLUMNS", "OBSTACLES_COLUMNS", "PROBABILITY_EDGES",
           "Calibration", "CheckRow", "PooledCheck", "Tally", "calibrate", "calibrate_seeds",
           "cell_distance_m", "check_calibration", "check_table", "obstacle_pings",
           "pool_checks", "pooled_markdown", "pooled_table", "probability_bin", "read_checks",
           "run_maps", "score_pings", "seed_directory"]
