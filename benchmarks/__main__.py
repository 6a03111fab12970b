"""All performance figures in one run: ``python -m benchmarks [--reproduce-runs N] [--maps N]``.

Prints, for the paper's default scenario (10 obstacles, radius 2 m, 5 kn) and
both presets, on the kernels in use (numba if installed; set
``FEWBEAM_PURE_NUMPY=1`` for the NumPy path):

* µs per simulated ping (``PingSimulator.ping``) and per onboard step
  (``OnboardSystem.step``: predict + update + decide), each called from
  Python, medians of repeated runs;
* the cost of each stage inside the compiled episode loop (timed in compiled
  loops over the same inputs, so without Python call overhead) and its share
  of a full episode-ping; "loop and vehicle" is what remains;
* episode-pings per second per core and the real-time factor, for the
  compiled loop and for the Python reference loop (the "before" of the
  compiled loop);
* the wall time and peak memory of ``fewbeam reproduce --runs N`` for all
  experiments (N = 100 by default) and of ``--runs 1`` (the fixed set-up:
  worker start, scenario builds, JIT compilation), extrapolated linearly to
  1000 runs.

Figures only: nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

from fewbeam import _engine, _kernels
from fewbeam.episode import Scenario, run_episode
from fewbeam.onboard import OnboardSystem
from fewbeam.sonar import ARC_POINTS, _strip_share, preset

from ._timing import median_us


def _compiled_stage_loops():
    """numba loops that repeat one stage of the compiled episode ``n`` times."""
    import numba

    @numba.njit
    def ping(n, sensor_rng, ox, oy, lateral, sag, share, x, y, heading, h_gain_sl, az_origin,
             az_step, absorption_per_m, r0, bin_length, m, background):
        n_beams, n_bins = background.shape
        for _ in range(n):
            echo = _kernels.echo_intensity(ox, oy, lateral, sag, share, x, y, heading,
                                           h_gain_sl, az_origin, az_step, absorption_per_m, r0,
                                           bin_length, n_bins, m)
            intensity = sensor_rng.standard_exponential((n_beams, n_bins))
            for b in range(n_beams):
                for k in range(n_bins):
                    intensity[b, k] *= background[b, k] + echo[b, k]

    @numba.njit
    def predict(n, onboard, level):
        bands, dst, src, offset, rotation, prior_entering = onboard.motion
        for _ in range(n):
            _kernels.factored_predict(bands, dst, src, offset, rotation[level], onboard.belief,
                                      prior_entering[level], onboard.scratch, onboard.predicted)

    @numba.njit
    def measurement(n, onboard, intensity):
        for _ in range(n):
            _engine.log_likelihood_ratio(intensity, onboard.llr, *onboard.measurement)

    @numba.njit
    def bayes(n, onboard):
        for _ in range(n):
            _kernels.bayes_update(onboard.belief, onboard.llr, onboard.log_odds_limit,
                                  onboard.scratch, onboard.predicted)

    @numba.njit
    def decide(n, onboard, heading):
        for _ in range(n):
            onboard.decide(heading)

    @numba.njit
    def step(n, onboard, intensity, heading):
        for _ in range(n):
            onboard.step(intensity, heading)

    return ping, predict, measurement, bayes, decide, step


def _loop_us(fn, *args, number: int = 2000, repeats: int = 7) -> float:
    fn(1, *args)
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(number, *args)
        runs.append((time.perf_counter() - t0) / number * 1e6)
    return statistics.median(runs)


def _episode_rate(sc, policy, maps: int, *, compiled: bool) -> tuple[float, int, float]:
    """Median µs per episode-ping over 3 runs of ``maps`` episodes, the pings, and µs of set-up.

    The maps and random streams are made before the clock starts (a campaign
    makes a map once for all its sonars and policies); the set-up figure is
    their cost per episode, printed apart.
    """
    t0 = time.perf_counter()
    obstacles = [sc.obstacles(m) for m in range(maps)]
    seeds = [(np.random.default_rng([m, 1]), np.random.default_rng([m, 2])) for m in range(maps)]
    setup_us = (time.perf_counter() - t0) / maps * 1e6
    run_episode(sc, policy, obstacles[0], np.random.default_rng(0), np.random.default_rng(1),
                compiled=compiled)                                      # warm-up (JIT)
    runs, pings = [], 0
    for _ in range(3):
        streams = [tuple(np.random.Generator(type(g.bit_generator)(g.bit_generator.seed_seq))
                         for g in pair) for pair in seeds]
        pings = 0
        t0 = time.perf_counter()
        for m in range(maps):
            pings += run_episode(sc, policy, obstacles[m], *streams[m], compiled=compiled).pings
        runs.append(time.perf_counter() - t0)
    return statistics.median(runs) / pings * 1e6, pings, setup_us


def stages(name: str, maps: int, python_maps: int) -> None:
    t0 = time.perf_counter()
    sc = Scenario.build(preset(name))
    build_s = time.perf_counter() - t0
    policy = sc.policy("auto")
    obstacles = sc.obstacles(0)
    rng = np.random.default_rng(0)
    pose = sc.world.start
    sim = sc.simulator
    intensity = sim.ping(pose, obstacles, rng).intensity
    onboard = OnboardSystem(sc, policy)
    onboard.step(intensity, 0.0)
    ping_us = median_us(lambda: sim.ping(pose, obstacles, rng))
    update_us = median_us(lambda: onboard.update(intensity))
    step_us = median_us(lambda: onboard.step(intensity, 0.0))
    print(f"{name:>6}: {sc.grid.size} cells ({sc.grid.n_sectors} x {sc.grid.n_rings}), "
          f"{sim.sonar.n_beams} beam(s) x {sim.range_m.size} bins, scenario build "
          f"{build_s:.2f} s")
    print(f"        called from Python: ping {ping_us:.1f} µs, onboard step (predict + update + "
          f"decide) {step_us:.1f} µs, of which predict + update {update_us:.1f} µs")

    per_ping, pings, setup_us = _episode_rate(sc, policy, maps, compiled=_engine.AVAILABLE)
    if _engine.AVAILABLE:
        ping_loop, predict, measurement, bayes, decide, step_loop = _compiled_stage_loops()
        lateral, sag = obstacles.visible_width_points(ARC_POINTS)
        system = onboard._system
        flat = np.ascontiguousarray(intensity)
        times = {
            "ping": _loop_us(ping_loop, np.random.default_rng(1), obstacles.x_m, obstacles.y_m,
                             lateral, sag, _strip_share(obstacles), pose.x_m, pose.y_m,
                             pose.heading_rad, sim._h_gain_sl, sim._az_origin, sim._az_step,
                             sim._absorption_per_m, float(sim.bin_edges_m[0]),
                             sim.bin_length_m, sim.sonar.samples_per_resolution,
                             np.ascontiguousarray(sim.background)),
            "predict": _loop_us(predict, system, sc.yaw_level(0.0)),
            "measurement": _loop_us(measurement, system, flat),
            "bayes": _loop_us(bayes, system),
            "decide": _loop_us(decide, system, 0.0),
        }
        onboard.reset()
        whole = _loop_us(step_loop, system, flat, 0.0)
        onboard.reset()
        print(f"        inside the compiled loop: onboard step {whole:.1f} µs (stages timed apart: "
              f"predict {times['predict']:.1f}, measurement {times['measurement']:.1f}, Bayes "
              f"{times['bayes']:.1f}, decide {times['decide']:.1f}); ping {times['ping']:.1f} µs")
        shares = {k: v / per_ping for k, v in times.items()}
        other = 1.0 - sum(shares.values())
        print(f"        episode-ping {per_ping:.1f} µs: "
              + ", ".join(f"{k} {100 * v:.0f} %" for k, v in shares.items())
              + f", loop and vehicle {100 * other:.0f} %")
    rate = 1e6 / per_ping
    print(f"        compiled loop: {rate:,.0f} episode-pings/s per core, real-time factor "
          f"{rate * sc.sonar.ping_interval_s:,.0f} ({maps} maps, {pings} pings, median of 3; "
          f"map and random streams {setup_us:.0f} µs per episode apart)"
          if _engine.AVAILABLE else
          f"        Python loop: {rate:,.0f} episode-pings/s per core, real-time factor "
          f"{rate * sc.sonar.ping_interval_s:,.0f} ({maps} maps, median of 3)")
    if _engine.AVAILABLE and python_maps:
        slow, _, _ = _episode_rate(sc, policy, python_maps, compiled=False)
        print(f"        Python reference loop: episode-ping {slow:.1f} µs, {1e6 / slow:,.0f} "
              f"episode-pings/s per core ({python_maps} maps)")


def _reproduce_wall(runs: int, workers: int) -> float:
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "fewbeam", "reproduce", "--runs", str(runs), "--workers",
               str(workers), "--out", out]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        return time.perf_counter() - t0


def reproduce(runs: int, workers: int) -> None:
    """Wall time of --runs 1 (set-up: processes, scenario builds, JIT) and --runs N; extrapolate."""
    setup = _reproduce_wall(1, workers)
    wall = _reproduce_wall(runs, workers)
    peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    per_run = (wall - setup) / max(runs - 1, 1)
    print(f"fewbeam reproduce, all experiments, --workers {workers}: --runs 1 {setup:.1f} s "
          f"(set-up), --runs {runs} {wall:.1f} s wall; peak RSS of a process {peak_mb:.0f} MB; "
          f"extrapolated to --runs 1000: {(setup + per_run * 999) / 60:.1f} min")


def main() -> int:
    parser = argparse.ArgumentParser(description="fewbeam performance figures")
    parser.add_argument("--maps", type=int, default=30, help="maps for the episode rate [30]")
    parser.add_argument("--python-maps", type=int, default=10,
                        help="maps for the Python reference loop's rate; 0 skips it [10]")
    parser.add_argument("--reproduce-runs", type=int, default=100, metavar="N",
                        help="runs per setting for the reproduce timing; 0 skips it [100]")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}, {os.cpu_count()} cores; "
          f"kernels: {'numba' if _kernels.AVAILABLE else 'pure NumPy'}")
    for name in ("single", "three"):
        stages(name, args.maps, args.python_maps)
    if args.reproduce_runs:
        reproduce(args.reproduce_runs, args.workers)
    return 0


if __name__ == "__main__":
    sys.exit(main())
