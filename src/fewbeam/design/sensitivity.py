"""Global sensitivity of the failure rate to the choices the paper leaves open (SALib).

A sensitivity spec (TOML)::

    name = "open-choices"
    maps = 100                      # paired maps per sample point (the same maps at every point)
    sonars = ["single", "three"]    # the conclusion compares the first with the others
    trajectories = 10               # Morris: trajectories r (r·(k + 1) points)
    levels = 4                      # Morris: grid levels
    top = 4                         # parameters carried on to the Sobol stage [4, or all]
    sobol_samples = 32              # Sobol: Saltelli's base sample N (N·(top + 2) points)
    [parameters]                    # "path" = [low, high]
    "environment.depth_m" = [20.0, 100.0]
    "sonar.ping_interval_s" = [0.25, 1.0]
    "beams.side_vertical_width_deg" = [5.0, 30.0]
    [world] [environment] [estimate] [vehicle] [avoidance]   # the base setting

A path is ``section.key`` for a key of the experiment files' sections
(``environment`` sets the true sea and the vehicle's estimate of it, unless
``[estimate]`` fixes the key; ``estimate`` only the estimate), ``sonar.KEY``
for a transmit/receive setting every sonar shares (``ping_interval_s``,
``pulse_length_s``, ``source_level_db``, ``design_pfa``, ``design_pd``,
``frequency_hz``), or ``beams.KEY`` for every beam (``vertical_width_deg``,
``width_level_db``), the on-axis beam (``centre_vertical_width_deg``) or
the others (``side_vertical_width_deg``).

Every sample point runs every sonar's own policy on the same ``maps``
paired maps; its outputs are each sonar's failures per 1000 (a collision or
leaving the area) and the *benefit*, the first sonar's failures less the
second's per 1000: the paper's conclusion.  Morris's elementary effects
screen every parameter (μ* with a bootstrap interval); the ``top`` by the
benefit's μ* go on to Sobol indices (first order and total, with bootstrap
intervals), the others held at the base setting's values.  Both stages are
stored point by point in ``DIR/sensitivity.sqlite``: a killed run resumes.
"""

from __future__ import annotations

import copy
import json
import math
import sqlite3
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._config import ConfigError, check_output_directory, load_toml, named_spec
from ..campaign.experiments import SECTIONS, build_settings
from ..campaign.runner import EpisodeProgress, dask_client, progress_mode, streams
from ..sonar import load_sonar
from .search import EpisodeSink, Executor, bind_record, sonar_table
from .spec import whole_number

SONAR_KEYS = ("ping_interval_s", "pulse_length_s", "source_level_db", "design_pfa",
              "design_pd", "frequency_hz")
BEAM_KEYS = ("vertical_width_deg", "centre_vertical_width_deg", "side_vertical_width_deg",
             "width_level_db")

_TOP_KEYS = {"name", "description", "maps", "sonars", "trajectories", "levels", "top",
             "sobol_samples", "parameters", *SECTIONS}


@dataclass(frozen=True, eq=False)
class SensitivitySpec:
    """A loaded, validated sensitivity spec (see the module docstring)."""

    name: str
    description: str
    maps: int
    sonars: tuple
    names: tuple[str, ...]
    trajectories: int
    levels: int
    top: int
    sobol_samples: int
    parameters: tuple[tuple[str, float, float], ...]
    base: dict
    source: dict
    where: str = ""

    def problem(self, paths=None) -> dict:
        chosen = [p for p in self.parameters if paths is None or p[0] in paths]
        return {"num_vars": len(chosen), "names": [p[0] for p in chosen],
                "bounds": [[p[1], p[2]] for p in chosen]}

    def point(self, values: dict) -> tuple[dict, list[dict]]:
        """The setting's sections and the sonars' tables with ``values`` applied."""
        sections = copy.deepcopy(self.base)
        tables = [copy.deepcopy(t) for t in self.sonars]
        for path, value in values.items():
            head, _, key = path.partition(".")
            value = float(value)
            if head in SECTIONS:
                sections.setdefault(head, {})[key] = _typed(head, key, value)
            elif head == "sonar":
                for t in tables:
                    t[key] = value
            else:
                for t in tables:
                    for b in t["beams"]:
                        azimuth = b.get("azimuth_deg", math.degrees(b.get("azimuth_rad", 0.0)))
                        on_axis = abs(azimuth) < 1e-9
                        if key == "width_level_db":
                            b["width_level_db"] = value
                        elif (key == "vertical_width_deg"
                              or (key == "centre_vertical_width_deg" and on_axis)
                              or (key == "side_vertical_width_deg" and not on_axis)):
                            b.pop("vertical_width_rad", None)
                            b["vertical_width_deg"] = value
        return sections, tables


_INTEGER_KEYS = {("world", "n_obstacles")}


def _typed(section: str, key: str, value: float):
    return int(round(value)) if (section, key) in _INTEGER_KEYS else value


def load_sensitivity(spec: str | Path | dict) -> SensitivitySpec:
    """A sensitivity spec from a TOML path or a table (refused with a message naming the key)."""
    if isinstance(spec, dict):
        return _build(spec, where=str(spec.get("name", "sensitivity")))
    return _build(load_toml(spec), where=str(spec))


def _build(data: dict, *, where: str) -> SensitivitySpec:
    name = named_spec(data, _TOP_KEYS, where=where)
    maps = whole_number(where, "maps", data.get("maps", 100), 1)
    trajectories = whole_number(where, "trajectories", data.get("trajectories", 10), 2)
    levels = whole_number(where, "levels", data.get("levels", 4), 2)
    if levels % 2:
        raise ConfigError(f"{where}: levels = {levels}: Morris's grid needs an even number")
    top = whole_number(where, "top", data["top"], 1) if "top" in data else None
    n = whole_number(where, "sobol_samples", data.get("sobol_samples", 32), 2)
    if n & (n - 1):
        raise ConfigError(f"{where}: sobol_samples = {n}: expected a power of 2 (Sobol' "
                          "sequences are balanced only there)")
    sonar_specs = data.get("sonars", ["single", "three"])
    if not isinstance(sonar_specs, list) or len(sonar_specs) < 2:
        raise ConfigError(f"{where}: sonars = {sonar_specs!r}: expected a list of at least two "
                          "sonars (the conclusion compares the first with the others)")
    sonars = [load_sonar(s) for s in sonar_specs]
    names = tuple(s.name for s in sonars)
    if len(set(names)) != len(names):
        raise ConfigError(f"{where}: sonars: names must be distinct, got {', '.join(names)}")
    params = data.get("parameters")
    if not isinstance(params, dict) or not params:
        raise ConfigError(f"{where}: [parameters]: an empty space; give \"path\" = [low, high] "
                          "for at least two parameters")
    parameters = []
    for path, bounds in params.items():
        label = f"parameters.{path!r}"
        head, _, key = path.partition(".")
        ok = ((head in SECTIONS and key) or (head == "sonar" and key in SONAR_KEYS)
              or (head == "beams" and key in BEAM_KEYS))
        if not ok:
            raise ConfigError(
                f"{where}: {label}: unknown parameter; expected \"section.key\" with section "
                f"one of {', '.join(SECTIONS)}, \"sonar.KEY\" with KEY one of "
                f"{', '.join(SONAR_KEYS)}, or \"beams.KEY\" with KEY one of "
                f"{', '.join(BEAM_KEYS)}")
        if (not isinstance(bounds, list) or len(bounds) != 2
                or any(isinstance(b, bool) or not isinstance(b, (int, float)) for b in bounds)):
            raise ConfigError(f"{where}: {label} = {bounds!r}: expected [low, high]")
        low, high = float(bounds[0]), float(bounds[1])
        if low >= high:
            raise ConfigError(f"{where}: {label} = {bounds!r}: inverted or empty bounds "
                              "(low ≥ high)")
        parameters.append((path, low, high))
    if len(parameters) < 2:
        raise ConfigError(f"{where}: [parameters]: at least two parameters are needed")
    if top is None:
        top = min(4, len(parameters))
    if top > len(parameters):
        raise ConfigError(f"{where}: top = {top}: more than the {len(parameters)} parameters")
    base = {key: data[key] for key in SECTIONS if key in data}
    build_settings(base, where=where)
    spec = SensitivitySpec(name, str(data.get("description", "")), maps,
                           tuple(sonar_table(s) for s in sonar_specs), names, trajectories,
                           levels, top, n, tuple(parameters), base,
                           json.loads(json.dumps(data, sort_keys=True, default=str)), where)
    for corner, pick in (("low", 1), ("high", 2)):          # every bound must be buildable
        sections, tables = spec.point({p[0]: p[pick] for p in parameters})
        build_settings(sections, where=f"{where} [parameters at their {corner} bounds]")
        for t in tables:
            try:
                load_sonar(t)
            except ConfigError as err:
                raise ConfigError(f"{where} [parameters at their {corner} bounds]: "
                                  f"{err}") from None
    return spec


# ----------------------------------------------------------------------- in the workers

def evaluate_point(stage: str, index: int, sections: dict, table: dict, name: str, maps: int,
                   seed: int) -> list:
    """One sonar at one sample point on the paired maps: ``[(stage, index, sonar, rows)]``,
    a row (map, outcome, blind) per map.

    Where the sonar's grid cannot be built — no beam detects the design target at
    the design range there (a wide vertical beam near the surface, say), or two
    beams' sectors cannot be separated — the vehicle runs without avoidance
    (``never-avoid``, whose episode depends only on the world, the vehicle and
    the map), what a vehicle whose sonar is unusable there would do; its rows
    say ``blind``.
    """
    from ..episode import run_episode
    from ..scenario import Scenario

    sonar = load_sonar(table)
    s = build_settings(sections, where=name)[0]
    blind = 0
    try:
        sc = Scenario.build(sonar, world=s.world, truth=s.truth, estimate=s.estimate,
                            vehicle=s.vehicle, avoidance=s.avoidance)
        policy = sc.policy("auto")
    except ValueError:
        blind = 1
        sc = Scenario.build(load_sonar("single"), world=s.world, vehicle=s.vehicle,
                            avoidance=s.avoidance)
        policy = sc.policy("never-avoid")
    rows = []
    for map_id in range(maps):
        map_rng, sensor, motion = streams(seed, f"{name}-sensitivity", map_id)
        outcome = run_episode(sc, policy, sc.obstacles(map_rng), sensor, motion).outcome
        rows.append((map_id, outcome.value, blind))
    return [(stage, index, sonar.name, rows)]


# ----------------------------------------------------------------------- the store

_SCHEMA = """
CREATE TABLE IF NOT EXISTS sensitivity (
    id INTEGER PRIMARY KEY CHECK (id = 1), spec TEXT NOT NULL, version TEXT NOT NULL,
    seed INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS episodes (
    stage TEXT NOT NULL, point INTEGER NOT NULL, sonar TEXT NOT NULL, map_id INTEGER NOT NULL,
    outcome TEXT NOT NULL, blind INTEGER NOT NULL, PRIMARY KEY (stage, point, sonar, map_id));
"""


class _Store:
    def __init__(self, directory: Path):
        directory.mkdir(parents=True, exist_ok=True)
        self.connection = sqlite3.connect(directory / "sensitivity.sqlite")
        self.connection.executescript(_SCHEMA)

    def bind(self, spec: dict, seed: int, where: Path) -> None:
        bind_record(self.connection, "sensitivity", spec, seed, where=where,
                    what="a sensitivity run")

    def insert(self, rows) -> None:
        with self.connection:
            for stage, index, sonar, episodes in rows:
                self.connection.executemany(
                    "INSERT OR IGNORE INTO episodes VALUES (?, ?, ?, ?, ?, ?)",
                    [(stage, index, sonar, m, o, b) for m, o, b in episodes])

    def done(self, stage: str, index: int, sonar: str, maps: int) -> bool:
        return self.connection.execute(
            "SELECT COUNT(*) FROM episodes WHERE stage = ? AND point = ? AND sonar = ?",
            (stage, index, sonar)).fetchone()[0] >= maps

    def failures(self, stage: str) -> dict:
        """{(point, sonar): (failures, maps)}: collisions and departures from the area."""
        rows = self.connection.execute(
            "SELECT point, sonar, SUM(outcome IN ('collision', 'left_area')), COUNT(*) "
            "FROM episodes WHERE stage = ? GROUP BY point, sonar", (stage,)).fetchall()
        return {(p, s): (int(f), int(n)) for p, s, f, n in rows}

    def invalid_points(self, stage: str) -> int:
        return int(self.connection.execute(
            "SELECT COUNT(DISTINCT point) FROM episodes WHERE stage = ? AND blind = 1",
            (stage,)).fetchone()[0])

    def episodes(self) -> int:
        return int(self.connection.execute("SELECT COUNT(*) FROM episodes").fetchone()[0])

    def close(self) -> None:
        self.connection.close()


# ----------------------------------------------------------------------- the analysis


@dataclass(frozen=True)
class SensitivityResult:
    directory: Path
    morris: dict            # output -> SALib's Morris dict (names, mu_star, mu_star_conf, …)
    sobol: dict             # output -> SALib's Sobol dict (S1, S1_conf, ST, ST_conf)
    top: list
    noise_floor: dict       # output -> μ* that map noise alone gives (see noise_mu_star)
    points: tuple[int, int]
    invalid: tuple[int, int]
    elapsed_s: float


def outputs(spec: SensitivitySpec, failures: dict, n_points: int) -> dict:
    """{output name: (n_points,) array}: failures per 1000 of each sonar, and the benefit."""
    out = {}
    for s in spec.names:
        out[f"{s} failures"] = np.array([1000.0 * failures[(i, s)][0] / failures[(i, s)][1]
                                         for i in range(n_points)])
    first = spec.names[0]
    for other in spec.names[1:]:
        out[f"benefit {first} - {other}"] = out[f"{first} failures"] - out[f"{other} failures"]
    return out


def noise_mu_star(y: np.ndarray, maps: int, levels: int, *, paired_with=None) -> float:
    """The μ* that map noise alone would give an output of binomial rates per 1000.

    An elementary effect is (Y(x + Δe_i) − Y(x))/Δ with Δ = levels/(2(levels − 1)) on the
    unit scale; two points' estimates from ``maps`` maps each carry independent binomial
    noise of variance σ² = p(1 − p)/maps (×10⁶ per 1000²; for a difference of two
    sonars, the sum, an upper bound since their maps are paired), so a parameter with no
    effect has E|EE| = √(2σ²)·√(2/π)/Δ.
    """
    delta = levels / (2.0 * (levels - 1))
    p = np.clip(np.mean(y) / 1000.0, 0.0, 1.0)
    var = 1e6 * p * (1.0 - p) / maps
    if paired_with is not None:
        q = np.clip(np.mean(paired_with) / 1000.0, 0.0, 1.0)
        var += 1e6 * q * (1.0 - q) / maps
    return float(math.sqrt(2.0 * var) * math.sqrt(2.0 / math.pi) / delta)


def run_sensitivity(spec: SensitivitySpec, out, *, workers: int = 1, seed: int = 0,
                    scheduler=None, progress: bool | None = None) -> SensitivityResult:
    """Morris screening of every parameter, then Sobol indices of the top few; resumable."""
    from SALib.analyze import morris as morris_analyze
    from SALib.analyze import sobol as sobol_analyze
    from SALib.sample import morris as morris_sample
    from SALib.sample import sobol as sobol_sample

    for option, value, low in (("--workers", workers, 1), ("--seed", seed, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ConfigError(f"{option} = {value!r}: expected a whole number ≥ {low}")
    check_output_directory(out)
    t0 = time.perf_counter()
    directory = Path(out)
    client, own = (None, False)
    if scheduler is not None:
        client, own = dask_client(scheduler, 5.0)
    store = _Store(directory)
    executor = None
    try:
        store.bind(spec.source, seed, directory)
        if client is None:
            from ..episode import warm_up

            warm_up()
        executor = Executor(workers, client)
        problem = spec.problem()
        xm = morris_sample.sample(problem, spec.trajectories, num_levels=spec.levels, seed=seed)
        sobol_n = spec.sobol_samples * (spec.top + 2)
        total = (len(xm) + sobol_n) * spec.maps * len(spec.names)
        with EpisodeProgress(total, store.episodes(), mode=progress_mode(progress),
                             every_s=10.0) as bar:
            sink = EpisodeSink(store, bar)

            def run(stage: str, x: np.ndarray, names: list[str]) -> dict:
                tasks = []
                for i, row in enumerate(x):
                    sections, tables = spec.point(dict(zip(names, row, strict=True)))
                    for table, sname in zip(tables, spec.names, strict=True):
                        if not store.done(stage, i, sname, spec.maps):
                            tasks.append((stage, i, sections, table, spec.name, spec.maps,
                                          seed))
                executor.run(tasks, sink, fn=evaluate_point)
                return outputs(spec, store.failures(stage), len(x))

            ym = run("morris", xm, problem["names"])
            benefit = f"benefit {spec.names[0]} - {spec.names[1]}"
            morris = {k: morris_analyze.analyze(problem, xm, y, num_resamples=1000,
                                                conf_level=0.95, num_levels=spec.levels,
                                                seed=seed)
                      for k, y in ym.items()}
            order = np.argsort(-np.asarray(morris[benefit]["mu_star"]), kind="stable")
            top = [problem["names"][i] for i in order[:spec.top]]
            problem_top = spec.problem(set(top))
            xs = sobol_sample.sample(problem_top, spec.sobol_samples, calc_second_order=False,
                                     seed=seed)
            ys = run("sobol", xs, problem_top["names"])
            sobol = {k: _sobol(sobol_analyze, problem_top, y, seed) for k, y in ys.items()}
        floors = {}
        for k, y in ym.items():
            if k.startswith("benefit"):
                other = k.split(" - ")[1]
                floors[k] = noise_mu_star(ym[f"{spec.names[0]} failures"], spec.maps,
                                          spec.levels, paired_with=ym[f"{other} failures"])
            else:
                floors[k] = noise_mu_star(y, spec.maps, spec.levels)
        executor.close()
        executor = None
        result = SensitivityResult(directory, morris, sobol, top, floors, (len(xm), len(xs)),
                                   (store.invalid_points("morris"), store.invalid_points("sobol")),
                                   time.perf_counter() - t0)
    finally:
        if executor is not None:
            executor.close(failed=True)
        store.close()
        if own:
            client.close()
    write_sensitivity_report(spec, result, problem_top, seed=seed)
    return result


def _sobol(sobol_analyze, problem: dict, y: np.ndarray, seed: int) -> dict:
    """Sobol indices of one output; NaN (undefined) where every point gave the same value."""
    if not np.std(y) > 0.0:
        nan = np.full(problem["num_vars"], np.nan)
        return {"S1": nan, "S1_conf": nan, "ST": nan, "ST_conf": nan}
    return sobol_analyze.analyze(problem, y, calc_second_order=False, num_resamples=1000,
                                 conf_level=0.95, seed=seed)


def write_sensitivity_report(spec: SensitivitySpec, result: SensitivityResult, problem_top,
                             *, seed: int) -> Path:
    """``DIR/report.md``, ``DIR/ranking.csv``, ``DIR/morris.png`` and ``DIR/sobol.png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = result.directory
    benefit = f"benefit {spec.names[0]} - {spec.names[1]}"
    m = result.morris[benefit]
    order = np.argsort(-np.asarray(m["mu_star"]), kind="stable")
    floor = result.noise_floor[benefit]
    bounds = {p[0]: (p[1], p[2]) for p in spec.parameters}
    lines = [f"# fewbeam sensitivity report: {spec.name}", "",
             *([spec.description, ""] if spec.description else []),
             f"Campaign seed {seed}. {len(spec.parameters)} parameters; every sample point runs "
             f"{', '.join(spec.names)} on the same {spec.maps} paired maps "
             f"(`{spec.name}-sensitivity`). Morris: {spec.trajectories} trajectories, "
             f"{spec.levels} levels, {result.points[0]} points; Sobol: the top {spec.top} by "
             f"the benefit's μ*, N = {spec.sobol_samples}, {result.points[1]} points, the others "
             f"at the base setting. Points at which a sonar's grid could not be built (no beam "
             f"detects the design target at the design range, or two beams' sectors cannot be "
             f"separated), where that sonar's vehicle runs without avoidance: "
             f"{result.invalid[0]} and {result.invalid[1]}. "
             f"{result.elapsed_s:.0f} s.", "",
             f"**The benefit** is {spec.names[0]}'s failures per 1000 less "
             f"{spec.names[1]}'s (a collision or leaving the area): the paper's conclusion. "
             f"μ* is the mean absolute elementary effect (failures per 1000 over the whole "
             f"range), with a bootstrap 95 % interval. **Map noise alone gives μ* ≈ "
             f"{floor:.1f}** (binomial noise of {spec.maps} maps per point, "
             f"`noise_mu_star`): a parameter whose interval reaches below that is not told "
             f"apart from noise.", "",
             "## Morris screening (every parameter)", "",
             "![Morris](morris.png)", "",
             "| rank | parameter | range | μ* benefit [95 % CI] | σ benefit | "
             + " | ".join(f"μ* {s} failures" for s in spec.names) + " |",
             "|" + "---|" * (5 + len(spec.names))]
    csv = ["rank,parameter,low,high,mu_star_benefit,mu_star_benefit_conf,sigma_benefit,"
           + ",".join(f"mu_star_{s}" for s in spec.names)
           + ",S1_benefit,S1_benefit_conf,ST_benefit,ST_benefit_conf"]
    sob = result.sobol.get(benefit)
    for rank, i in enumerate(order, start=1):
        name = m["names"][i]
        lo, hi = bounds[name]
        per_sonar = [result.morris[f"{s} failures"]["mu_star"][i] for s in spec.names]
        lines.append(f"| {rank} | `{name}` | {lo:g}–{hi:g} | {m['mu_star'][i]:.1f} "
                     f"[{max(0.0, m['mu_star'][i] - m['mu_star_conf'][i]):.1f}, "
                     f"{m['mu_star'][i] + m['mu_star_conf'][i]:.1f}] | {m['sigma'][i]:.1f} | "
                     + " | ".join(f"{v:.1f}" for v in per_sonar) + " |")
        s1 = st = s1c = stc = ""
        if name in problem_top["names"]:
            j = problem_top["names"].index(name)
            s1, s1c, st, stc = (f"{sob[k][j]:.4g}" for k in ("S1", "S1_conf", "ST", "ST_conf"))
        csv.append(f"{rank},{name},{lo:g},{hi:g},{m['mu_star'][i]:.4g},"
                   f"{m['mu_star_conf'][i]:.4g},{m['sigma'][i]:.4g},"
                   + ",".join(f"{v:.4g}" for v in per_sonar) + f",{s1},{s1c},{st},{stc}")
    lines += ["", "## Sobol indices (the top parameters)", "", "![Sobol](sobol.png)", "",
              "| parameter | output | S1 [95 % CI] | ST [95 % CI] |", "|---|---|---|---|"]
    for k, s in result.sobol.items():
        for j, name in enumerate(problem_top["names"]):
            lines.append(f"| `{name}` | {k} | {s['S1'][j]:.2f} ± {s['S1_conf'][j]:.2f} | "
                         f"{s['ST'][j]:.2f} ± {s['ST_conf'][j]:.2f} |")
    lines += ["", "S1: the share of the output's variance a parameter explains alone; ST: with "
              "its interactions (Saltelli's estimators; intervals by bootstrap). Map noise "
              "adds variance no parameter explains, so the indices of a noisy output sum to "
              "well below 1.", ""]
    (d / "ranking.csv").write_text("\n".join(csv) + "\n")
    fig, ax = plt.subplots(figsize=(6.8, 4.6))
    ax.errorbar(m["mu_star"], m["sigma"], xerr=m["mu_star_conf"], fmt="o", ms=4, color="C0",
                ecolor="0.6", lw=0.8)
    for i, name in enumerate(m["names"]):
        ax.annotate(name, (m["mu_star"][i], m["sigma"][i]), fontsize=6,
                    textcoords="offset points", xytext=(3, 3))
    ax.axvline(floor, color="C3", ls="--", lw=0.8, label=f"map noise alone (μ* ≈ {floor:.1f})")
    ax.set_xlabel(f"μ* of the benefit ({spec.names[0]} − {spec.names[1]} failures per 1000)")
    ax.set_ylabel("σ (non-linearity, interactions)")
    ax.set_title(f"{spec.name}: Morris screening", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(d / "morris.png", dpi=130)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6.8, 3.6))
    x = np.arange(len(problem_top["names"]))
    ax.bar(x - 0.18, sob["S1"], 0.36, yerr=sob["S1_conf"], label="S1", color="C0",
           ecolor="0.4", capsize=3)
    ax.bar(x + 0.18, sob["ST"], 0.36, yerr=sob["ST_conf"], label="ST", color="C1",
           ecolor="0.4", capsize=3)
    ax.set_xticks(x, problem_top["names"], fontsize=7, rotation=15)
    ax.set_ylabel("Sobol index of the benefit")
    ax.set_title(f"{spec.name}: Sobol indices (95 % bootstrap intervals)", fontsize=9)
    ax.axhline(0.0, color="0.3", lw=0.6)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(d / "sobol.png", dpi=130)
    plt.close(fig)
    path = d / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


__all__ = ["BEAM_KEYS", "SONAR_KEYS", "SensitivityResult", "SensitivitySpec", "evaluate_point",
           "load_sensitivity", "noise_mu_star", "outputs", "run_sensitivity"]
