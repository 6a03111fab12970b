"""The ``fewbeam`` command line.

Subcommands::

    fewbeam demo [--out DIR] [--seed S]     one paired map: never-avoid, one beam, three beams
                                            (conical and fan side beams), oracle; figures
    fewbeam info [--sonar S]                what a sonar sees in an environment
    fewbeam experiments                     the paper's experiments shipped as data
    fewbeam reproduce [EXPERIMENT…] --runs N --workers K [--scheduler ADDRESS] --out DIR [--seed S]
    fewbeam run CONFIG.toml --out DIR       a user's experiment
    fewbeam report DIR                      DIR/report.md from the database
    fewbeam export DIR [--output FILE|-]    the episode table as CSV
    fewbeam calibrate [--sonar S …] [--maps N] [--seed S | --seeds LIST] [--workers K] [--out DIR]
                                            the belief scored against the true sea, on one
                                            seed or pooled over several
    fewbeam design SPEC.toml --out DIR [--workers K] [--scheduler ADDRESS] [--seed S]
                                            which few beams: a search over layouts, the front
                                            on fresh maps
    fewbeam sensitivity SPEC.toml --out DIR [--workers K] [--scheduler ADDRESS] [--seed S]
                                            which of the paper's open choices decide its
                                            conclusion: Morris, then Sobol indices
    fewbeam plot FIGURE [--sonar S] [--out FILE|DIR]
        FIGURE: beam-pattern (fig0), returns (fig9), background, polar-map (fig1),
                propagation (fig2), local-map (fig8)

``--sonar`` takes a preset name (``single``, ``three``, ``three-fan``) or a
TOML file; ``--environment`` a TOML file with an ``[environment]``-style table.

Bad input is refused before any work starts and before anything is created,
with ``fewbeam: error: …`` naming the option or key as the user wrote it, and
exit status 2.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

import numpy as np

from . import __version__
from ._config import ConfigError, build, check_output_directory, load_toml
from .sonar import PRESETS, load_sonar, simulator
from .world import Environment, Obstacles, Pose

DEMO_TARGET_STRENGTH_DB = -30.0
"""Target strength used by the demo scene: the paper's minimum obstacle TS."""

DESIGN_RANGE_M = 50.0
"""Range at which obstacles must be detectable (the paper's 50 m)."""


def _environment(path: str | None) -> Environment:
    if path is None:
        return Environment()
    data = load_toml(path, option="--environment")
    if "environment" in data:
        return build(Environment, data["environment"], where=str(path), prefix="environment.")
    return build(Environment, data, where=str(path))


def _demo_scene() -> tuple[Pose, Obstacles]:
    """Three 2 m obstacles: dead ahead at 40 m, 12° to port at 55 m, 20° to starboard at 70 m."""
    rng_m = np.array([40.0, 55.0, 70.0])
    bearing = np.radians([0.0, 12.0, -20.0])
    obstacles = Obstacles(rng_m * np.cos(bearing), rng_m * np.sin(bearing), 2.0,
                          DEMO_TARGET_STRENGTH_DB)
    return Pose(0.0, 0.0, 0.0), obstacles


def cmd_demo(args) -> int:
    """One paired map, run with one beam and with three; figures and a summary."""
    from .episode import run_episode, warm_up
    from .scenario import Scenario

    out = check_output_directory(args.out)
    env = _environment(args.environment)
    warm_up()
    plots = _plots()
    results, scenarios = {}, {}
    for name in ("single", "three", "three-fan"):
        sc = Scenario.build(load_sonar(name), truth=env)
        scenarios[name] = sc
        print(sc.simulator.describe())
        print(f"  grid: {sc.grid.n_sectors} sector(s) " + ", ".join(
            f"[{math.degrees(lo):+.1f}°, {math.degrees(hi):+.1f}°]"
            for lo, hi in sc.grid.sector_edges_rad) + f" × {sc.grid.n_rings} rings of "
              f"{sc.grid.cell_length_m:.3f} m")
        plots.beam_pattern(sc.simulator, out / f"beam-pattern-{name}.png",
                           target_strength_db=sc.target_strength_db,
                           design_range_m=sc.world.design_range_m)
    obstacles = scenarios["single"].obstacles(args.seed)
    print(f"\nmap seed {args.seed}: {obstacles.count} obstacles of radius "
          f"{obstacles.radius_m[0]:g} m, TS {obstacles.target_strength_db[0]:.1f} dB")
    runs = (("never avoid", "single", "never-avoid"), ("single beam", "single", "auto"),
            ("three beams", "three", "auto"), ("three fan beams", "three-fan", "auto"),
            ("oracle", "single", "oracle"))
    for label, sonar_name, policy in runs:
        sc = scenarios[sonar_name]
        pol = sc.policy(policy)
        result = run_episode(sc, pol, obstacles, np.random.default_rng([args.seed, 1]),
                             np.random.default_rng([args.seed, 2]), record=True)
        results[label] = (sc, pol, result)
        print(f"  {label:>15} ({pol.name}): {result.outcome} after {result.time_s:.1f} s, "
              f"{result.path_length_m:.1f} m, closest approach {result.closest_approach_m:.2f} m, "
              f"{result.interventions} intervention(s)")
    paths = {label: np.vstack([[sc.world.start.x_m, sc.world.start.y_m]]
                              + r.history["positions"])
             for label, (sc, _, r) in results.items()}
    outcomes = {label: r.outcome for label, (_, _, r) in results.items()}
    sc3, _, r3 = results["three beams"]
    turn = next((k for k, a in enumerate(r3.history["action"]) if a != "straight"), None)
    instant = max(turn - 1, 0) if turn is not None else len(r3.history["action"]) // 2
    pose = r3.history["pose"][instant]
    files = [
        plots.sample_run(sc3.world, obstacles, paths, out / "fig6-sample-run.png",
                         outcomes=outcomes, marker=(pose.x_m, pose.y_m),
                         marker_label="three beams: just before\nits first turn (fig8, fig9)",
                         title=f"demo map {args.seed}: every vehicle's path"),
        plots.local_map(sc3.grid, r3.history["belief"][instant], out / "fig8-local-map.png",
                        title=f"three-beam local map at t = {r3.history['time_s'][instant]:.1f} s",
                        max_range_m=60.0),
        plots.returns(sc3.simulator, r3.history["ping"][instant], out / "fig9-returns.png",
                      title=f"three-beam returns at t = {r3.history['time_s'][instant]:.1f} s"),
        plots.polar_grid(sc3.grid, out / "fig1-polar-map.png", highlight=(1, 4)),
    ]
    print("\nwrote " + ", ".join(str(f) for f in files) + f" and beam patterns in {out}/")
    return 0


def cmd_info(args) -> int:
    sim = simulator(load_sonar(args.sonar), _environment(args.environment))
    print(sim.describe())
    cut = sim.cutoff_angles(args.target_strength, args.design_range)
    for beam, (lo, hi) in zip(sim.sonar.beams, cut, strict=True):
        if np.isfinite(lo) and np.isfinite(hi):
            print(f"  cut-off {beam.name:>9}: [{math.degrees(lo):+.2f}°, {math.degrees(hi):+.2f}°]")
        else:
            print(f"  cut-off {beam.name:>9}: none: a {args.target_strength:g} dB obstacle at "
                  f"{args.design_range:g} m stays below this beam's detection threshold even on "
                  "its axis")
    if not np.any(np.isfinite(cut)):
        print(f"no beam detects a {args.target_strength:g} dB obstacle at {args.design_range:g} m:"
              " this sonar's map would have no sector", file=sys.stderr)
    return 0


def cmd_plot(args) -> int:
    sonar = load_sonar(args.sonar)
    out = _figure_path(args.out, f"{args.figure}-{sonar.name}.png")
    sim = simulator(sonar, _environment(args.environment))
    if args.figure in ("polar-map", "propagation", "local-map"):
        path = _plot_grid_figure(args, sim, out)
    elif args.figure == "beam-pattern":
        path = _plots().beam_pattern(sim, out, target_strength_db=args.target_strength,
                                     design_range_m=args.design_range)
    elif args.figure == "returns":
        pose, obstacles = _demo_scene()
        ping = sim.ping(pose, obstacles, np.random.default_rng(args.seed))
        path = _plots().returns(sim, ping, out)
    else:
        path = _plots().background(sim, out)
    print(f"wrote {path}")
    return 0


def _figure_path(out: str | None, default: str) -> Path:
    """Where ``plot`` writes: ``--out`` as a file, or ``default`` inside ``--out`` DIR.

    A name without a figure format's extension gets ``.png``; the parent
    directory must exist or be creatable.
    """
    if out is None:
        path = Path(default)
    elif Path(out).is_dir():
        path = Path(out) / default
    else:
        path = Path(out)
        if path.suffix.lower().lstrip(".") not in _plots().FORMATS:
            path = path.with_name(path.name + ".png")
    check_output_directory(path.parent, label=f"--out {out}: directory {path.parent}")
    return path


def _plot_grid_figure(args, sim, out: Path) -> Path:
    """The detection-model figures: the grid (fig1), propagation (fig2), a local map (fig8)."""
    from .mapping import bayes_update
    from .mapping.motion import rotation_operator, translation_operator
    from .scenario import Scenario

    sc = Scenario.build(sim.sonar, truth=sim.environment)
    grid = sc.grid
    plots = _plots()
    if args.figure == "polar-map":
        return plots.polar_grid(grid, out, highlight=(grid.n_sectors // 2, 4))
    if args.figure == "propagation":
        centre = grid.n_sectors // 2
        ring = int(8.0 / grid.cell_length_m)
        before = np.zeros(grid.shape)
        before[centre, ring] = 1.0
        interval = sim.sonar.ping_interval_s
        moved = translation_operator(grid, interval, sc.vehicle.surge_m_s,
                                     sc.vehicle.assumed_surge_std_m_s) @ before.ravel()
        # a turn of one sector's width over one interval, to show the angular overlap
        width = float(grid.sector_widths_rad[centre])
        turned = rotation_operator(grid, interval, 0.5 * width / interval) @ before.ravel()
        return plots.propagation(grid, before, moved.reshape(grid.shape),
                                 turned.reshape(grid.shape), out, max_range_m=12.0,
                                 title=f"{sim.sonar.name}: one ping interval at "
                                       f"{sc.vehicle.surge_m_s:.2f} m/s (left) and a turn of "
                                       "half a sector (right)")
    pose, obstacles = _demo_scene()
    belief = sc.initial_belief()
    rng = np.random.default_rng(args.seed)
    for _ in range(10):
        ping = sim.ping(pose, obstacles, rng)
        belief = bayes_update(belief, sc.measurement.llr_from_intensity(ping.intensity))
    return plots.local_map(grid, belief, out, max_range_m=80.0,
                           title=f"{sim.sonar.name}: local map after 10 pings of the demo scene")


def cmd_experiments(args) -> int:
    from .campaign.experiments import builtin_names, load_experiment

    for name in builtin_names():
        e = load_experiment(name)
        print(f"{name:>8}: {e.description} — {len(e.settings)} settings × {e.runs} paired runs")
    return 0


def _campaign(experiments, args) -> int:
    import time

    from .campaign.report import write_report
    from .campaign.runner import check_campaign, run_campaign

    check_campaign(experiments, args.out, runs=args.runs, workers=args.workers, seed=args.seed,
                   runs_option="--runs")
    t0 = time.perf_counter()
    run_campaign(experiments, args.out, runs=args.runs, workers=args.workers, seed=args.seed,
                 scheduler=args.scheduler, runs_option="--runs")
    report = write_report(args.out)
    print(f"campaign done in {time.perf_counter() - t0:.1f} s; report: {report}")
    return 0


def cmd_reproduce(args) -> int:
    from .campaign.experiments import builtin_names, load_experiment

    names = args.experiments or list(builtin_names())
    for name in names:
        if names.count(name) > 1:
            raise ConfigError(f"EXPERIMENT {name} is given twice")
    return _campaign([load_experiment(n) for n in names], args)


def cmd_run(args) -> int:
    from .campaign.experiments import load_experiment

    return _campaign([load_experiment(args.config)], args)


def cmd_report(args) -> int:
    from .campaign.report import write_report

    print(f"wrote {write_report(args.directory)}")
    return 0


def cmd_calibrate(args) -> int:
    """Score every sonar's belief against the true sea on paired maps; files and a table."""
    from .campaign.calibration import (
        calibrate,
        calibrate_seeds,
        check_calibration,
        check_table,
        pooled_table,
    )

    sonars = args.sonar or list(PRESETS)
    if args.seeds is None:
        check_calibration(sonars, args.out, maps=args.maps, seed=args.seed,
                          workers=args.workers)
        result = calibrate(sonars, args.out, maps=args.maps, seed=args.seed,
                           workers=args.workers)
        rows = result.checks()
        print(f"calibrated {len(result.tallies)} sonar(s) on {args.maps} maps in "
              f"{result.elapsed_s:.1f} s; acceptance checks (issue 13), 10–50 m:")
        for line in check_table(rows, markdown=False):
            print("  " + line)
        print(f"{sum(r.ok for r in rows)} of {len(rows)} rows pass; wrote "
              + ", ".join(str(f) for f in result.files))
        return 0

    def one_seed(result) -> None:
        rows = result.checks()
        print(f"seed {result.seed}: {sum(r.ok for r in rows)} of {len(rows)} rows pass "
              f"({result.elapsed_s:.1f} s)", flush=True)

    print(f"calibrating on {len(args.seeds)} seed(s), {args.maps} maps each: "
          f"{_seed_text(args.seeds)}", flush=True)
    runs, pooled, file = calibrate_seeds(sonars, args.out, seeds=args.seeds, maps=args.maps,
                                         workers=args.workers, on_seed=one_seed)
    whole = sum(all(r.ok for r in run.checks()) for run in runs)
    print(f"acceptance checks (issue 13), 10–50 m, pooled over {len(runs)} seeds of "
          f"{args.maps} maps; all rows pass on {whole} of them:")
    for line in pooled_table(pooled, markdown=False):
        print("  " + line)
    print(f"wrote {file} and a directory seed-S per seed")
    return 0


def cmd_design(args) -> int:
    """Search beam layouts (NSGA-II) on paired maps; the front on fresh maps; a report."""
    import time

    from .design import load_design
    from .design.report import run_design
    from .design.search import check_design

    spec = load_design(args.spec)
    check_design(spec, args.out, workers=args.workers, seed=args.seed)
    t0 = time.perf_counter()
    report = run_design(spec, args.out, workers=args.workers, seed=args.seed,
                        scheduler=args.scheduler)
    print(f"design search done in {time.perf_counter() - t0:.1f} s; report: {report}")
    return 0


def cmd_sensitivity(args) -> int:
    """Morris screening of the open parameters, then Sobol indices of the top few; a report."""
    import time

    from .design.sensitivity import load_sensitivity, run_sensitivity

    spec = load_sensitivity(args.spec)
    check_output_directory(args.out)
    t0 = time.perf_counter()
    result = run_sensitivity(spec, args.out, workers=args.workers, seed=args.seed,
                             scheduler=args.scheduler)
    print(f"sensitivity done in {time.perf_counter() - t0:.1f} s; top by the benefit's μ*: "
          + ", ".join(result.top) + f"; report: {Path(args.out) / 'report.md'}")
    return 0


def cmd_export(args) -> int:
    from .campaign.store import Store

    with Store(args.directory, create=False) as store:
        store.stored_config()                 # refuses a database that holds no campaign
        output = args.output or str(Path(args.directory) / "episodes.csv")
        if output != "-":
            target = Path(output)
            if target.is_dir():
                raise ConfigError(f"--output {output}: is a directory; name a file (or - for "
                                  "standard output)")
            if not target.parent.is_dir():
                raise ConfigError(f"--output {output}: no such directory {target.parent}")
        path = store.export_csv(output)
    if path != "-":
        print(f"wrote {path}", file=sys.stderr)
    return 0


def _plots():
    from . import plots  # matplotlib is imported only by commands that draw

    return plots


def _whole(minimum: int):
    """An argparse type: a whole number ≥ ``minimum``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{value} is not a whole number ≥ {minimum}")
        return value

    return parse


def _seed_list(text: str) -> list[int]:
    """An argparse type: seeds as ranges and commas, "14-53" or "0-4,13"."""
    seeds: list[int] = []
    for part in text.split(","):
        first, dash, last = part.strip().partition("-")
        try:
            lo = int(first)
            hi = int(last) if dash else lo
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{part.strip()!r} is not a seed or a range of seeds such as 14-53") from None
        if lo < 0 or hi < lo:
            raise argparse.ArgumentTypeError(
                f"{part.strip()!r}: seeds are whole numbers ≥ 0, a range low-high")
        seeds += range(lo, hi + 1)
    return seeds                        # (a seed given twice: refused by calibrate_seeds)


def _seed_text(seeds: list[int]) -> str:
    """Seeds as ranges and commas again: [0, 1, 2, 13] → "0-2,13"."""
    parts, start = [], 0
    for k in range(1, len(seeds) + 1):
        if k == len(seeds) or seeds[k] != seeds[k - 1] + 1:
            lo, hi = seeds[start], seeds[k - 1]
            parts.append(str(lo) if lo == hi else f"{lo}-{hi}")
            start = k
    return ",".join(parts)


def _number(low: float, high: float, unit: str, *, low_open: bool = False):
    """An argparse type: a number in [low, high] (or (low, high])."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not (low < value if low_open else low <= value) or not value <= high:
            left = "(" if low_open else "["
            raise argparse.ArgumentTypeError(
                f"{value:g}{unit} is outside the allowed range {left}{low:g}, {high:g}]{unit}")
        return value

    return parse


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fewbeam",
        description="How much safer is a small AUV whose forward-looking sonar has a few beams "
                    "instead of one? Sonar physics, onboard detection and avoidance, paired "
                    "Monte Carlo campaigns.")
    parser.add_argument("--version", action="version", version=f"fewbeam {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    presets = ", ".join(PRESETS)

    def common(p, *, sonar=True, cutoffs=True, seed="random seed, ≥ 0 [1]"):
        if sonar:
            p.add_argument("--sonar", default="three",
                           help=f"preset name ({presets}) or a sonar TOML file [three]")
        p.add_argument("--environment", metavar="TOML",
                       help="environment TOML file (defaults: docs/model.md)")
        if cutoffs:
            p.add_argument("--target-strength", type=_number(-80.0, 40.0, " dB"),
                           default=DEMO_TARGET_STRENGTH_DB, metavar="DB",
                           help="obstacle target strength for cut-offs, dB [-30]")
            p.add_argument("--design-range", type=_number(0.0, 10000.0, " m", low_open=True),
                           default=DESIGN_RANGE_M, metavar="M",
                           help="range at which obstacles must be detectable, m [50]")
        p.add_argument("--seed", type=_whole(0), default=1, help=seed)

    p = sub.add_parser(
        "demo", help="one random map run by five vehicles; the paper's figures",
        description="One random map of the paper's scenario (10 obstacles of radius 2 m, 5 kn) "
                    "run by five vehicles: never-avoid, the single-beam sonar, the two "
                    "three-beam layouts (three: conical side beams; three-fan: fan side beams) "
                    "and the oracle. Prints what happened to each and writes fig6 (every path), "
                    "fig8 (the three-beam local map before its first turn), fig9 (its returns "
                    "then), fig1 (the polar map) and the beam patterns (fig0) to --out.")
    common(p, sonar=False, cutoffs=False,
           seed="the map and its noise: another seed, another map; ≥ 0 [1]")
    p.add_argument("--out", default="fewbeam-demo", metavar="DIR",
                   help="output directory [fewbeam-demo]")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("info", help="describe a sonar in an environment")
    common(p)
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("plot", help="draw one figure")
    p.add_argument("figure", choices=("beam-pattern", "returns", "background", "polar-map",
                                      "propagation", "local-map"),
                   help="beam-pattern (fig0), returns (fig9), background, polar-map (fig1), "
                        "propagation (fig2), local-map (fig8)")
    common(p)
    p.add_argument("--out", metavar="FILE|DIR",
                   help="figure file (PNG unless another format's extension is given), or a "
                        "directory for FIGURE-SONAR.png [./FIGURE-SONAR.png]")
    p.set_defaults(func=cmd_plot)
    p = sub.add_parser("experiments", help="list the paper's experiments shipped as data")
    p.set_defaults(func=cmd_experiments)

    def campaign_options(p):
        p.add_argument("--runs", type=_whole(1), default=None, metavar="N",
                       help="paired maps per setting, ≥ 1 [the experiment's own: 1000 for the "
                            "paper's]")
        p.add_argument("--workers", type=_whole(1), default=os.cpu_count() or 1, metavar="K",
                       help="local worker processes [all cores]")
        p.add_argument("--seed", type=_whole(0), default=0, help="campaign seed, ≥ 0 [0]")
        p.add_argument("--scheduler", metavar="ADDRESS",
                       help="run on a Dask distributed cluster (pip install \"fewbeam[dask]\")")
        p.add_argument("--out", required=True, metavar="DIR",
                       help="output directory: database, report, figures")

    p = sub.add_parser("reproduce", help="run the paper's experiments (all by default)")
    p.add_argument("experiments", nargs="*", metavar="EXPERIMENT",
                   help="density, height, radius, surge, yaw [all]")
    campaign_options(p)
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("run", help="run an experiment described in a TOML file")
    p.add_argument("config", metavar="CONFIG.toml")
    campaign_options(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser(
        "calibrate", help="score the onboard belief against the true obstacles",
        description="Run each sonar's own policy on N paired maps of the paper's default "
                    "scenario (those of the density experiment's 10-obstacle setting) and score "
                    "the belief at every ping against the true obstacles at the true pose. "
                    "Writes calibration.csv, obstacles.csv, bins.csv, reliability.png and "
                    "summary.md (Brier score, calibration error, issue 13's acceptance checks) "
                    "into --out, a new or empty directory; with --seeds, those files for each "
                    "seed in --out/seed-S, and the checks pooled over the seeds in "
                    "--out/pooled.md, written again as each seed ends.")
    p.add_argument("--sonar", nargs="+", action="extend", metavar="S",
                   help=f"preset names ({presets}) or sonar TOML files [every preset]")
    p.add_argument("--maps", type=_whole(1), default=200, metavar="N",
                   help="paired maps per sonar, ≥ 1 [200]")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--seed", type=_whole(0), default=0,
                       help="campaign seed: the maps of fewbeam reproduce --seed S, ≥ 0 [0]")
    which.add_argument("--seeds", type=_seed_list, metavar="LIST",
                       help="several campaign seeds, as ranges and commas (14-53, or 0-4,13): "
                            "one run per seed in DIR/seed-S, then the checks pooled over "
                            "them in DIR/pooled.md")
    p.add_argument("--workers", type=_whole(1), default=1, metavar="K",
                   help="local worker processes [1]")
    p.add_argument("--out", default="fewbeam-calibration", metavar="DIR",
                   help="output directory, new or empty [fewbeam-calibration]")
    p.set_defaults(func=cmd_calibrate)

    def spec_options(p, *, seed: str):
        """The arguments of the commands that read a spec: design and sensitivity."""
        p.add_argument("spec", metavar="SPEC.toml")
        p.add_argument("--workers", type=_whole(1), default=os.cpu_count() or 1, metavar="K",
                       help="local worker processes [all cores]")
        p.add_argument("--seed", type=_whole(0), default=0, help=seed)
        p.add_argument("--scheduler", metavar="ADDRESS",
                       help="run on a Dask distributed cluster (pip install \"fewbeam[dask]\")")
        p.add_argument("--out", required=True, metavar="DIR",
                       help="output directory: databases, report, figures")

    p = sub.add_parser(
        "design", help="search sonar layouts: which few beams, and what each extra one buys",
        description="Search the layouts of a design spec (beam count, azimuths, widths, "
                    "family, frequency) with Optuna's NSGA-II on the same paired maps for "
                    "every candidate, minimising failures per 1000 and cost; re-evaluate the "
                    "Pareto front beside the compared sonars on fresh maps; write "
                    "DIR/report.md. A killed search resumes where it stopped when the same "
                    "command is run again.")
    spec_options(p, seed="search seed: the sampler and the maps, ≥ 0 [0]")
    p.set_defaults(func=cmd_design)

    p = sub.add_parser(
        "sensitivity", help="rank the paper's open parameters by their effect on its conclusion",
        description="Screen every parameter of a sensitivity spec with Morris's elementary "
                    "effects (SALib) on paired maps, then estimate Sobol indices with "
                    "bootstrap intervals for the top few; write DIR/report.md, ranking.csv and "
                    "the figures. A killed run resumes when the same command is run again.")
    spec_options(p, seed="seed of the samples and the maps, ≥ 0 [0]")
    p.set_defaults(func=cmd_sensitivity)

    p = sub.add_parser("report", help="write DIR/report.md from a campaign database")
    p.add_argument("directory", metavar="DIR")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("export", help="write the episode table of a campaign as CSV")
    p.add_argument("directory", metavar="DIR")
    p.add_argument("--format", choices=("csv",), default="csv")
    p.add_argument("--output", metavar="FILE",
                   help="where to write; - for standard output [DIR/episodes.csv]")
    p.set_defaults(func=cmd_export)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, ValueError) as err:
        print(f"fewbeam: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:         # `fewbeam export DIR --output - | head`: the reader left
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except OSError as err:          # a file-system error no check foresaw (disk full, …)
        where = f"{err.filename}: " if err.filename else ""
        print(f"fewbeam: error: {where}{err.strerror or err}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, SystemError) as err:
        # Ctrl-C inside a compiled numba call surfaces as a SystemError caused by it
        if not isinstance(err, KeyboardInterrupt) and not isinstance(err.__cause__,
                                                                     KeyboardInterrupt):
            raise
        print("fewbeam: interrupted; the same command resumes a campaign", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
