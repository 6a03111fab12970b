"""``fewbeam calibrate``: the cell geometry against brute force, the tallies on known beliefs,
the command end to end on two maps, and its refusals."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from fewbeam.campaign import calibration as cal
from fewbeam.campaign.calibration import (
    BINS_COLUMNS,
    CALIBRATION_COLUMNS,
    OBSTACLES_COLUMNS,
    PROBABILITY_EDGES,
    STREAMS_EXPERIMENT,
    CheckRow,
    Tally,
    calibrate,
    calibrate_seeds,
    cell_distance_m,
    check_table,
    n_bands,
    obstacle_pings,
    pool_checks,
    pooled_table,
    probability_bin,
    read_checks,
    run_maps,
    score_pings,
)
from fewbeam.campaign.experiments import load_experiment
from fewbeam.campaign.runner import run_batch, streams
from fewbeam.cli import main
from fewbeam.episode import run_episode
from fewbeam.scenario import Scenario
from fewbeam.sonar import preset
from fewbeam.world import Obstacles


def _brute_distance(rho, phi, r_lo, r_hi, a_lo, a_hi, n=400):
    """Distance from a point to a dense polar sampling of the annular sector, and the
    sampling's worst error bound (half the diagonal of one sampling step)."""
    r, a = np.meshgrid(np.linspace(r_lo, r_hi, n), np.linspace(a_lo, a_hi, n))
    px, py = rho * math.cos(phi), rho * math.sin(phi)
    d = np.hypot(r * np.cos(a) - px, r * np.sin(a) - py).min()
    step = math.hypot((r_hi - r_lo) / (n - 1), r_hi * (a_hi - a_lo) / (n - 1))
    return d, 0.5 * step


def _random_cases(rng, count):
    for _ in range(count):
        r_lo = rng.choice([0.0, rng.uniform(0.0, 60.0)])
        r_hi = r_lo + rng.uniform(0.2, 15.0)
        width = rng.uniform(0.01, math.radians(170.0))
        a_lo = rng.uniform(-math.pi, math.pi - width)
        kind = rng.integers(4)
        if kind == 0:                        # inside or just around the cell
            rho = rng.uniform(max(r_lo - 3.0, 0.0), r_hi + 3.0)
            phi = rng.uniform(a_lo - 0.2, a_lo + width + 0.2)
        elif kind == 1:                      # anywhere, in any turn
            rho = rng.uniform(0.0, 2.5 * r_hi)
            phi = rng.uniform(-3.0 * math.pi, 3.0 * math.pi)
        elif kind == 2:                      # near a radial edge
            rho = rng.uniform(0.0, r_hi + 5.0)
            phi = (a_lo if rng.random() < 0.5 else a_lo + width) + rng.normal(0.0, 0.05)
        else:                                # behind the vehicle
            rho = rng.uniform(0.0, 30.0)
            phi = a_lo + width / 2 + math.pi + rng.normal(0.0, 0.3)
        yield rho, phi, r_lo, r_hi, a_lo, a_lo + width


def test_cell_distance_matches_a_dense_sampling_of_the_cell():
    rng = np.random.default_rng(13)
    for rho, phi, r_lo, r_hi, a_lo, a_hi in _random_cases(rng, 400):
        d = cell_distance_m(np.array([rho]), np.array([phi]), [r_lo, r_hi], [[a_lo, a_hi]])
        assert d.shape == (1, 1, 1)
        brute, tol = _brute_distance(rho, phi, r_lo, r_hi, a_lo, a_hi)
        # the sampled points are in the cell, so the exact distance is never larger
        assert brute - tol - 1e-9 <= d[0, 0, 0] <= brute + 1e-9, (rho, phi, r_lo, r_hi, a_lo,
                                                                  a_hi)


def test_disc_cell_intersection_matches_a_dense_sampling():
    """A disc of radius R intersects a cell iff some point of the cell is within R of its
    centre; checked on random discs against the sampled cell, away from tangency."""
    rng = np.random.default_rng(7)
    decided = 0
    for rho, phi, r_lo, r_hi, a_lo, a_hi in _random_cases(rng, 300):
        radius = rng.uniform(0.1, 6.0)
        d = cell_distance_m(rho, phi, [r_lo, r_hi], [[a_lo, a_hi]])[0, 0]
        brute, tol = _brute_distance(rho, phi, r_lo, r_hi, a_lo, a_hi)
        if abs(brute - radius) > tol + 1e-6:
            assert (d <= radius) == (brute <= radius)
            decided += 1
    assert decided > 250


def test_cell_distance_over_a_whole_grid_broadcasts():
    grid = Scenario.build(preset("three")).grid
    rho, phi = np.array([[30.0, 5.0], [70.0, 20.0]]), np.radians([[-12.0, 0.0], [15.0, 90.0]])
    d = cell_distance_m(rho, phi, grid.ring_edges_m, grid.sector_edges_rad)
    assert d.shape == (2, 2, *grid.shape)
    sector, ring = grid.locate(rho, phi)
    for i in range(2):
        for j in range(2):
            if sector[i, j] >= 0:
                assert d[i, j, sector[i, j], ring[i, j]] == 0.0
    assert sector[1, 1] == -1                   # 90° to port: in no sector
    port_edge = grid.sector_edges_rad[-1, 1]
    assert d[1, 1].min() == pytest.approx(20.0 * math.sin(math.pi / 2 - port_edge))


def test_probability_bins_are_half_open_and_include_one():
    p = np.array([0.0, 1e-10, 1e-6, 0.5, 0.99, 0.999, 1.0 - 1e-10, 1.0])
    assert probability_bin(p).tolist() == [0, 0, 1, 5, 7, 8, 8, 8]
    assert PROBABILITY_EDGES.size == 10


def _one_obstacle(grid, belief_at):
    """Tally of one ping at the origin heading +x, an obstacle of 2 m dead ahead at 30 m, and
    a belief of 1e-6 except 0.9 in the cells ``belief_at`` lists (sector, range m)."""
    obstacles = Obstacles(np.array([30.0]), np.array([0.0]), 2.0, -30.0)
    belief = np.full(grid.shape, 1e-6)
    for sector, range_m in belief_at:
        belief[sector, int(range_m // grid.cell_length_m)] = 0.9
    tally = Tally.empty(grid)
    score_pings(tally, grid, obstacles, np.zeros((1, 3)), belief[None])
    return tally


def test_each_obstacle_ping_is_categorised_where_its_nearest_point_lies():
    """``obstacle_pings``, which ``score_pings`` counts and diagnostics read one by one: the
    obstacle of ``_one_obstacle`` on three pings with the three beliefs of the test below."""
    grid = Scenario.build(preset("three")).grid
    obstacles = Obstacles(np.array([30.0]), np.array([0.0]), 2.0, -30.0)
    beliefs = np.full((3,) + grid.shape, 1e-6)
    for k, range_m in enumerate((28.1, 35.0, 45.0)):
        beliefs[k, 1, int(range_m // grid.cell_length_m)] = 0.9
    o = obstacle_pings(grid, obstacles, np.zeros((3, 3)), beliefs)
    assert o.category[:, 0].tolist() == [cal.SHOWN, cal.ELSEWHERE, cal.MISSING]
    assert o.counted.all() and (o.sector == 1).all()
    assert (o.ring == int(28.0 // grid.cell_length_m)).all()
    np.testing.assert_allclose(o.nearest_m, 28.0)
    np.testing.assert_allclose(o.azimuth_rad, 0.0)
    assert o.touches.shape == (3, 1) + grid.shape
    assert not o.touches[..., 0, :].any()              # the side sectors: beyond the grown disc
    assert o.touches[0, 0, 1, o.ring[0, 0]]


def test_an_obstacle_is_shown_elsewhere_only_or_missing():
    grid = Scenario.build(preset("three")).grid
    centre, band = 1, 2                     # nearest point at 28 m: centre sector, 20–30 m
    shown = _one_obstacle(grid, [(centre, 28.1)])
    elsewhere = _one_obstacle(grid, [(centre, 35.0)])       # 3 m beyond its far side
    # 13 m beyond it, and a side sector 5 m off its centre at 60 m
    missing = _one_obstacle(grid, [(centre, 45.0), (0, 60.0)])
    assert shown.obstacles[centre, band].tolist() == [1, 0, 0]
    assert elsewhere.obstacles[centre, band].tolist() == [0, 1, 0]
    assert missing.obstacles.sum() == 1 and missing.obstacles[centre, band].tolist() == [0, 0, 1]
    # occupied: the cells within 2 m + one ring length of the centre, only in the centre sector
    # (the side sectors start 6.9° off the bow: 3.6 m away at 30 m, beyond the grown 2.4 m)
    rings = np.flatnonzero(np.abs(grid.ring_centres_m - 30.0)
                           <= 2.0 + grid.cell_length_m + grid.cell_length_m / 2)
    assert shown.occupied.sum() == rings.size
    assert shown.occupied[centre].sum() == rings.size
    assert shown.cell_pings.sum() == grid.size
    # the one cell at 0.9 is occupied, in bin [0.9, 0.99)
    assert shown.occupied[centre, band, 6] == 1 and shown.cell_pings[centre, band, 6] == 1
    assert shown.p_occupied_sum[centre, band, 6] == pytest.approx(0.9)


def test_the_maps_and_noise_are_the_campaigns():
    """Each calibrated episode is the density experiment's 10-obstacle episode of that map."""
    experiment = load_experiment(STREAMS_EXPERIMENT)
    setting = next(s.index for s in experiment.settings if s.world.n_obstacles == 10)
    rows = run_batch(experiment.source, setting, (0, 1, 2), 0)
    stored = sorted(row[6] for row in rows if row[4] == "single" and row[5] == "auto")
    tally = run_maps("single", (0, 1, 2), 0)
    assert sum(tally.outcomes.values()) == 3
    assert sorted(o for o, k in tally.outcomes.items() for _ in range(k)) == sorted(
        str(o) for o in stored)


def _read(path: Path) -> tuple[list[str], list[dict]]:
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        return reader.fieldnames, list(reader)


def test_calibrate_end_to_end(tmp_path, capsys):
    out = tmp_path / "calib"
    assert main(["calibrate", "--sonar", "single", "--maps", "2", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "(a) occupied at p ≥ 0.99" in printed and "rows pass" in printed
    assert sorted(p.name for p in out.iterdir()) == ["bins.csv", "calibration.csv",
                                                    "obstacles.csv", "reliability.png",
                                                    "summary.md"]
    grid = Scenario.build(preset("single")).grid
    columns, cal = _read(out / "calibration.csv")
    assert tuple(columns) == CALIBRATION_COLUMNS
    assert len(cal) == grid.n_sectors * n_bands(grid) * (PROBABILITY_EDGES.size - 1)
    assert all(0 <= int(r["occupied"]) <= int(r["cell_pings"]) for r in cal)
    assert {r["sonar"] for r in cal} == {"single"}
    pings = 0
    sc = Scenario.build(preset("single"))
    for m in range(2):
        map_rng, sensor, motion = streams(0, STREAMS_EXPERIMENT, m)
        pings += run_episode(sc, sc.policy("auto"), sc.obstacles(map_rng), sensor, motion).pings
    assert sum(int(r["cell_pings"]) for r in cal) == pings * grid.size
    columns, obs = _read(out / "obstacles.csv")
    assert tuple(columns) == OBSTACLES_COLUMNS
    assert len(obs) == grid.n_sectors * n_bands(grid)
    for r in obs:
        assert (int(r["shown"]) + int(r["elsewhere_only"]) + int(r["missing"])
                == int(r["obstacle_pings"]))
    assert sum(int(r["obstacle_pings"]) for r in obs) > 0
    columns, bins = _read(out / "bins.csv")
    assert tuple(columns) == BINS_COLUMNS
    for b, c in zip(bins, cal, strict=True):
        n = int(c["cell_pings"])
        assert [b[k] for k in CALIBRATION_COLUMNS] == [c[k] for k in CALIBRATION_COLUMNS]
        if n:
            assert float(c["p_lo"]) <= float(b["p_sum"]) / n <= float(c["p_hi"])
    summary = (out / "summary.md").read_text()
    assert "Brier" in summary and "Acceptance checks" in summary
    assert (out / "reliability.png").stat().st_size > 10_000
    # the checks read back from the files are the ones printed, row for row
    table = check_table(read_checks(out), markdown=False)
    assert len(table) == 1 + grid.n_sectors * 4
    assert all(line in printed for line in table[1:])


def test_the_checks_read_back_from_the_files_are_the_runs(tmp_path):
    result = calibrate(["three"], tmp_path, maps=3, seed=0, progress=False)
    rows = result.checks()
    assert sum(r.obstacle_pings > 0 for r in rows) >= 6        # every count is exercised
    assert sum(r.missing > 0 for r in rows) + sum(r.confident > 0 for r in rows) > 0
    assert read_checks(tmp_path) == rows
    lines = (tmp_path / "bins.csv").read_text().splitlines()
    del lines[next(k for k, line in enumerate(lines) if line.split(",")[2] == "10")]
    (tmp_path / "bins.csv").write_text("\n".join(lines) + "\n")     # a checked bin lost
    with pytest.raises(ValueError, match="bins for"):
        read_checks(tmp_path)


def _row(sector, missing, obstacle_pings, *, confident=(0, 0), gap=(0.05, 3)):
    return CheckRow("three", sector, 40.0, 50.0, confident[0], confident[1], obstacle_pings,
                    missing, gap[0], gap[1])


def test_pooled_checks_sum_the_runs_and_give_their_spread():
    runs = [[_row(0, 10, 1000, confident=(100, 95)), _row(1, 0, 0)],
            [_row(0, 30, 1000, confident=(100, 85), gap=(0.2, 4)), _row(1, 1, 10)],
            [_row(0, 20, 500, gap=(float("nan"), -1))]]
    pooled = {p.sector: p for p in pool_checks(runs)}
    a = pooled[0]
    assert (a.runs, a.passing, a.missing, a.obstacle_pings, a.missing_over) == (3, 1, 60, 2500, 2)
    assert a.missing_mean == pytest.approx((0.01 + 0.03 + 0.04) / 3)
    assert a.missing_sd == pytest.approx(np.std([0.01, 0.03, 0.04], ddof=1))
    assert a.missing_max == pytest.approx(0.04)
    assert a.lowest_confident == pytest.approx(0.85)
    assert (a.confident_occupied, a.confident) == (180, 200)     # the third run has none
    assert a.largest_gap == pytest.approx(0.2)           # the run with no bin that full left out
    b = pooled[1]                                         # one run with no obstacle-ping
    assert (b.runs, b.passing, b.missing, b.obstacle_pings, b.missing_over) == (2, 1, 1, 10, 1)
    assert b.missing_mean == pytest.approx(0.1) and math.isnan(b.missing_sd)
    assert math.isnan(b.lowest_confident)


def test_calibrating_several_seeds_pools_the_runs_of_each(tmp_path, capsys):
    out = tmp_path / "seeds"
    assert main(["calibrate", "--sonar", "single", "--maps", "1", "--seeds", "3-4,7",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "calibrating on 3 seed(s), 1 maps each: 3-4,7" in printed
    assert sorted(p.name for p in out.iterdir()) == ["pooled.md", "seed-3", "seed-4", "seed-7"]
    runs = [read_checks(out / f"seed-{s}") for s in (3, 4, 7)]
    alone = calibrate(["single"], tmp_path / "alone", maps=1, seed=4, progress=False)
    assert runs[1] == alone.checks()                # each seed's run is that seed's own run
    assert (out / "seed-4" / "bins.csv").read_bytes() == (
        tmp_path / "alone" / "bins.csv").read_bytes()
    assert runs[0] != runs[1]                       # and the seeds' maps differ
    for seed, rows in zip((3, 4, 7), runs, strict=True):
        assert f"seed {seed}: {sum(r.ok for r in rows)} of 4 rows pass" in printed
    pooled = pool_checks(runs)                      # the files' rows, pooled, are those shown
    assert all(line in printed for line in pooled_table(pooled, markdown=False))
    text = (out / "pooled.md").read_text()
    assert "\n".join(pooled_table(pooled, markdown=True)) in text
    assert "seeds 3, 4, 7" in text and "Not run" not in text


def test_a_campaign_of_seeds_stopped_part_way_keeps_the_seeds_it_finished(tmp_path,
                                                                          monkeypatch):
    calls = []
    real = cal.calibrate

    def stop_at_the_second(*args, **kwargs):
        calls.append(kwargs["seed"])
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(cal, "calibrate", stop_at_the_second)
    with pytest.raises(KeyboardInterrupt):
        calibrate_seeds(["single"], tmp_path / "a", seeds=range(5, 8), maps=1, progress=False)
    assert calls == [5, 6]
    text = (tmp_path / "a" / "pooled.md").read_text()
    assert "seeds 5, one run each" in text and "Not run (yet): 6, 7." in text
    one = pool_checks([read_checks(tmp_path / "a" / "seed-5")])
    assert "\n".join(pooled_table(one, markdown=True)) in text
    assert all(math.isnan(p.missing_sd) for p in one)   # one run: no spread
    assert all("± –," in line for line in pooled_table(one, markdown=False)[1:])


@pytest.mark.parametrize(("seeds", "message"), [
    ("3-1", "'3-1': seeds are whole numbers ≥ 0, a range low-high"),
    ("two", "'two' is not a seed or a range of seeds"),
    ("-2", "'-2' is not a seed"),
])
def test_bad_seed_lists_are_refused_by_the_parser(tmp_path, capsys, seeds, message):
    with pytest.raises(SystemExit) as exit_:
        main(["calibrate", "--seeds", seeds, "--out", str(tmp_path / "x")])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "--seeds" in err and message in err, err


def test_a_seed_given_twice_is_refused_before_any_work(tmp_path, capsys):
    out = tmp_path / "x"
    assert main(["calibrate", "--seeds", "0-2,2", "--out", str(out)]) == 2
    assert "fewbeam: error: --seeds: seed 2 is given twice" in capsys.readouterr().err
    assert not out.exists()


def test_one_seed_or_several_not_both(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["calibrate", "--seed", "1", "--seeds", "2", "--out", str(tmp_path / "x")])
    assert "not allowed with argument" in capsys.readouterr().err


def test_several_seeds_refuse_what_one_seed_refuses(tmp_path):
    with pytest.raises(cal.ConfigError, match="seed 5 is given twice"):
        calibrate_seeds(["single"], tmp_path / "a", seeds=[5, 5], maps=1)
    for bad in ([], [-1], [1.5], None):
        with pytest.raises(cal.ConfigError, match="--seeds"):
            calibrate_seeds(["single"], tmp_path / "a", seeds=bad, maps=1)
    with pytest.raises(cal.ConfigError, match="--sonar five"):
        calibrate_seeds(["five"], tmp_path / "a", seeds=[1], maps=1)
    with pytest.raises(cal.ConfigError, match="--maps"):
        calibrate_seeds(["single"], tmp_path / "a", seeds=[1], maps=0)
    full = tmp_path / "full"
    full.mkdir()
    (full / "notes.txt").write_text("mine")
    with pytest.raises(cal.ConfigError, match="is not empty"):
        calibrate_seeds(["single"], full, seeds=[1], maps=1)
    assert not (tmp_path / "a").exists()


@pytest.mark.parametrize(("argv", "message"), [
    (["--sonar", "five"], "--sonar five: sonar 'five' is neither a preset"),
    (["--sonar", "single", "single"], "--sonar single: sonar 'single' is given twice"),
    (["--sonar", "missing.toml"], "--sonar missing.toml:"),
])
def test_bad_sonars_are_refused_before_any_work(tmp_path, capsys, argv, message):
    out = tmp_path / "calib"
    assert main(["calibrate", *argv, "--maps", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("fewbeam: error: ") and message in err
    assert not out.exists()


@pytest.mark.parametrize("maps", ["0", "-3", "two"])
def test_maps_below_one_are_refused(tmp_path, capsys, maps):
    with pytest.raises(SystemExit) as exit_:
        main(["calibrate", "--maps", maps, "--out", str(tmp_path / "x")])
    assert exit_.value.code == 2
    assert "--maps" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_unusable_output_directories_are_refused(tmp_path, capsys, unwritable):
    full = tmp_path / "full"
    full.mkdir()
    (full / "notes.txt").write_text("mine")
    a_file = tmp_path / "file"
    a_file.write_text("")
    for out, message in ((full, "is not empty"), (a_file, "is a file, not a directory"),
                         (unwritable / "x", "cannot be created")):
        assert main(["calibrate", "--sonar", "single", "--maps", "1", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"fewbeam: error: --out {out}: ") and message in err, err
    assert sorted(p.name for p in full.iterdir()) == ["notes.txt"]
