"""All performance figures in one run: ``python -m benchmarks [--reproduce-runs N] [--maps N]``.

Prints, for the paper's default scenario (10 obstacles, radius 2 m, 5 kn) and
both presets:

* µs per simulated ping (``PingSimulator.ping``) and per onboard step
  (``OnboardSystem.step``: predict + update + decide), each called from
  Python, medians of repeated runs;
* the onboard step as one compiled call per ping in a compiled loop (what a
  vehicle's compiled code pays), and each stage timed apart in compiled loops
  over the same inputs, with its share of a full episode-ping; "loop and
  vehicle" is what remains;
* episode-pings per second per core and the real-time factor;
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

import numba
import numpy as np

from fewbeam.episode import run_episode
from fewbeam.mapping.llr import llr_into
from fewbeam.mapping.motion import predict_level_into
from fewbeam.mapping.update import bayes_update_into
from fewbeam.onboard import OnboardSystem, new_state, onboard_decide, onboard_model, onboard_update
from fewbeam.scenario import Scenario
from fewbeam.sonar import obstacle_echoes, ping_into, preset

from ._timing import median_us


@numba.njit
def _ping_loop(n, intensity, echo, tables, obstacles, x, y, heading, rng):
    for _ in range(n):
        ping_into(intensity, echo, tables, obstacles, x, y, heading, rng)


@numba.njit
def _predict_loop(n, model, state, level):
    for _ in range(n):
        predict_level_into(state.predicted, model.motion, level, state.belief, state.scratch)


@numba.njit
def _measurement_loop(n, model, state, intensity):
    for _ in range(n):
        llr_into(state.llr, intensity, state.belief, model.llr, state.llr_scratch)


@numba.njit
def _bayes_loop(n, model, state):
    for _ in range(n):
        bayes_update_into(state.predicted, state.belief, state.llr, model.log_odds_limit,
                          state.scratch)


@numba.njit
def _decide_loop(n, model, state, heading, x, y, obstacles):
    for _ in range(n):
        onboard_decide(model, state, heading, x, y, obstacles)


@numba.njit
def _step_loop(n, model, state, intensity, heading, x, y, obstacles):
    for _ in range(n):
        onboard_update(model, state, intensity)
        onboard_decide(model, state, heading, x, y, obstacles)


def _loop_us(fn, *args, number: int = 2000, repeats: int = 7) -> float:
    fn(1, *args)
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(number, *args)
        runs.append((time.perf_counter() - t0) / number * 1e6)
    return statistics.median(runs)


def _episode_rate(sc, policy, maps: int) -> tuple[float, int, float]:
    """Median µs per episode-ping over 3 runs of ``maps`` episodes, the pings, and µs of set-up.

    The maps and random streams are made before the clock starts (a campaign
    makes a map once for all its sonars and policies); the set-up figure is
    their cost per episode, printed apart.
    """
    t0 = time.perf_counter()
    obstacles = [sc.obstacles(m) for m in range(maps)]
    seeds = [(np.random.default_rng([m, 1]), np.random.default_rng([m, 2])) for m in range(maps)]
    setup_us = (time.perf_counter() - t0) / maps * 1e6
    run_episode(sc, policy, obstacles[0], np.random.default_rng(0), np.random.default_rng(1))
    runs, pings = [], 0
    for _ in range(3):
        streams = [tuple(np.random.Generator(type(g.bit_generator)(g.bit_generator.seed_seq))
                         for g in pair) for pair in seeds]
        pings = 0
        t0 = time.perf_counter()
        for m in range(maps):
            pings += run_episode(sc, policy, obstacles[m], *streams[m]).pings
        runs.append(time.perf_counter() - t0)
    return statistics.median(runs) / pings * 1e6, pings, setup_us


def stages(name: str, maps: int) -> None:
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

    per_ping, pings, setup_us = _episode_rate(sc, policy, maps)
    model, state = onboard_model(sc, policy), new_state(sc, policy)
    echoes, nowhere = obstacle_echoes(obstacles), obstacle_echoes(obstacles.none())
    flat = np.ascontiguousarray(intensity)
    onboard_update(model, state, flat)
    straight = onboard_decide(model, state, 0.0, pose.x_m, pose.y_m, nowhere)
    level = int(state.level[0])
    times = {
        "ping": _loop_us(_ping_loop, np.zeros_like(flat), np.zeros_like(flat), sim.tables,
                         echoes, pose.x_m, pose.y_m, pose.heading_rad, np.random.default_rng(1)),
        "predict": _loop_us(_predict_loop, model, state, level),
        "measurement": _loop_us(_measurement_loop, model, state, flat),
        "bayes": _loop_us(_bayes_loop, model, state),
        "decide": _loop_us(_decide_loop, model, state, 0.0, pose.x_m, pose.y_m, nowhere),
    }
    state = new_state(sc, policy)
    whole = _loop_us(_step_loop, model, state, flat, 0.0, pose.x_m, pose.y_m, nowhere)
    print(f"        inside a compiled loop: onboard step {whole:.1f} µs (stages timed apart: "
          f"predict {times['predict']:.1f}, measurement {times['measurement']:.1f}, Bayes "
          f"{times['bayes']:.1f}, decide {times['decide']:.1f}; action {straight}); "
          f"ping {times['ping']:.1f} µs")
    shares = {k: v / per_ping for k, v in times.items()}
    other = 1.0 - sum(shares.values())
    if other >= 0.0:
        print(f"        episode-ping {per_ping:.1f} µs: "
              + ", ".join(f"{k} {100 * v:.0f} %" for k, v in shares.items())
              + f", loop and vehicle {100 * other:.0f} %")
    else:   # the joint explanation's cost follows the ping: one repeated ping, no shares
        print(f"        episode-ping {per_ping:.1f} µs (the stages, timed on one ping repeated "
              f"on a belief it saturates, take {sum(times.values()):.1f} µs, more than an "
              f"episode's mean ping: no shares)")
    rate = 1e6 / per_ping
    print(f"        {rate:,.0f} episode-pings/s per core, real-time factor "
          f"{rate * sc.sonar.ping_interval_s:,.0f} ({maps} maps, {pings} pings, median of 3; "
          f"map and random streams {setup_us:.0f} µs per episode apart)")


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
    parser.add_argument("--reproduce-runs", type=int, default=100, metavar="N",
                        help="runs per setting for the reproduce timing; 0 skips it [100]")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}, numba {numba.__version__}, "
          f"{os.cpu_count()} cores")
    for name in ("single", "three"):
        stages(name, args.maps)
    if args.reproduce_runs:
        reproduce(args.reproduce_runs, args.workers)
    return 0


if __name__ == "__main__":
    sys.exit(main())
