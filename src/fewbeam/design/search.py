"""The design search: NSGA-II over layouts on paired maps, resumable, then the front on fresh maps.

Every candidate layout runs its own policy (``auto``) on the same ``maps``
paired maps (the map, sensor and navigation streams of :func:`~fewbeam.
campaign.runner.streams` under the name ``NAME-search``).  Its objectives are
its failures per 1000 maps (a collision or leaving the area) and its cost.

**Optuna** proposes the layouts (``NSGAIISampler``, one generation of
``population`` candidates at a time, ask-and-tell).  Its trials and the
episodes are in ``DIR/design.sqlite`` (SQLite: a trial a row, written when it
is proposed and when it is told; a candidate's whole row set of episodes at
once), and Optuna works on an in-memory copy of the trials (:func:`load_study`
says why).  Killed at any moment (``kill -9``), the same command resumes and
ends with the same front as a search that was never stopped:

* every proposal is a function of what is stored: the sampler of trial n is
  seeded by (seed, n), and a parameter drawn at random by (seed, n, its
  name), so a trial proposed again after a restart is the same;
* trials are asked a generation at a time and evaluated only when the whole
  generation is asked, so which trials a generation's parents come from
  does not depend on when the search stopped;
* a candidate's value is a function of its layout and the maps, stored once
  (a layout proposed twice is evaluated once).

Candidates run through the campaign runner's executors: local processes
(``workers``) or a Dask cluster (``scheduler``), with the same results.
Then the front's layouts, the reference layout and the other ``compare``
sonars run on ``fresh_maps`` maps the search never saw (``NAME-fresh``), as
an ordinary campaign in ``DIR/fresh`` (:func:`~fewbeam.campaign.runner.
run_campaign`), so that the report's intervals and tests carry no winner's
curse.
"""

from __future__ import annotations

import json
import math
import sqlite3
import time
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import __version__
from .._config import ConfigError, check_output_directory
from ..campaign.runner import (
    EpisodeProgress,
    dask_client,
    die_with_parent,
    progress_mode,
    run_on_dask,
    stop_pool,
    streams,
)
from ..sonar import load_sonar
from .spec import DesignSpec, layout_key

DB_NAME = "design.sqlite"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS design (
    id INTEGER PRIMARY KEY CHECK (id = 1),
    spec TEXT NOT NULL,
    version TEXT NOT NULL,
    seed INTEGER NOT NULL
);
CREATE TABLE IF NOT EXISTS layouts (
    key TEXT PRIMARY KEY,
    sonar TEXT NOT NULL,
    invalid TEXT
);
CREATE TABLE IF NOT EXISTS trials (
    number INTEGER PRIMARY KEY,
    state TEXT NOT NULL,
    params TEXT NOT NULL,
    distributions TEXT NOT NULL,
    objective_values TEXT,
    user_attrs TEXT NOT NULL,
    system_attrs TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS episodes (
    key TEXT NOT NULL,
    map_id INTEGER NOT NULL,
    outcome TEXT NOT NULL,
    time_s REAL NOT NULL,
    path_length_m REAL NOT NULL,
    PRIMARY KEY (key, map_id)
);
"""


@dataclass(frozen=True)
class Evaluation:
    """How one layout did on the search's maps."""

    key: str
    maps: int
    collisions: int
    left_area: int
    timeouts: int

    @property
    def failures(self) -> int:
        return self.collisions + self.left_area

    @property
    def failures_per_1000(self) -> float:
        return 1000.0 * self.failures / self.maps


def bind_record(connection, table: str, spec: dict, seed: int, *, where, what: str) -> None:
    """Store (spec, version, seed) in ``table``'s one row, or refuse a database that holds
    another spec or seed: a rerun resumes only the same work."""
    text = json.dumps(spec, sort_keys=True)
    row = connection.execute(f"SELECT spec, seed FROM {table}").fetchone()
    if row is None:
        with connection:
            connection.execute(f"INSERT INTO {table} VALUES (1, ?, ?, ?)",
                               (text, __version__, seed))
    elif row[0] != text or row[1] != seed:
        raise ConfigError(f"--out {where}: holds {what} of another "
                          f"{'seed' if row[0] == text else 'spec'} (stored seed {row[1]}); give "
                          "a new directory, or the same spec and seed to resume")


class DesignStore:
    """``DIR/design.sqlite``: the layouts met and their episodes on the search's maps."""

    def __init__(self, directory: str | Path):
        Path(directory).mkdir(parents=True, exist_ok=True)
        self.path = Path(directory) / DB_NAME
        self.connection = sqlite3.connect(self.path)
        self.connection.executescript(_SCHEMA)

    def close(self) -> None:
        self.connection.close()

    def bind(self, spec: dict, *, seed: int) -> None:
        """Record what the search is; refuse a directory that holds another search."""
        bind_record(self.connection, "design", spec, seed, where=self.path.parent,
                    what="a design search")

    def insert(self, rows: list[tuple]) -> None:
        """One candidate's result: (key, sonar repr, invalid reason or None, episode rows)."""
        with self.connection:
            for key, sonar, invalid, episodes in rows:
                self.connection.execute("INSERT OR IGNORE INTO layouts VALUES (?, ?, ?)",
                                        (key, sonar, invalid))
                self.connection.executemany(
                    "INSERT OR IGNORE INTO episodes VALUES (?, ?, ?, ?, ?)",
                    [(key, *e) for e in episodes])

    def done(self, key: str, maps: int) -> bool:
        row = self.connection.execute(
            "SELECT invalid, (SELECT COUNT(*) FROM episodes WHERE key = ?) FROM layouts "
            "WHERE key = ?", (key, key)).fetchone()
        return row is not None and (row[0] is not None or row[1] >= maps)

    def invalid(self, key: str) -> str | None:
        row = self.connection.execute("SELECT invalid FROM layouts WHERE key = ?",
                                      (key,)).fetchone()
        return None if row is None else row[0]

    def evaluation(self, key: str) -> Evaluation:
        n, c, left, t = self.connection.execute(
            "SELECT COUNT(*), SUM(outcome = 'collision'), SUM(outcome = 'left_area'), "
            "SUM(outcome = 'timeout') FROM episodes WHERE key = ?", (key,)).fetchone()
        return Evaluation(key, int(n), int(c or 0), int(left or 0), int(t or 0))

    def episodes(self) -> int:
        return int(self.connection.execute("SELECT COUNT(*) FROM episodes").fetchone()[0])

    # -- the search's trials: Optuna's, stored whole (one row a trial) --------------------

    def add_trial(self, trial) -> None:
        """Store a trial Optuna has just proposed (all its parameters), as running."""
        from optuna.distributions import distribution_to_json

        with self.connection:
            self.connection.execute(
                "INSERT INTO trials VALUES (?, ?, ?, ?, NULL, ?, ?)",
                (trial.number, trial.state.name, json.dumps(trial.params),
                 json.dumps({k: distribution_to_json(d) for k, d in trial.distributions.items()}),
                 json.dumps(trial.user_attrs), json.dumps(trial.system_attrs)))

    def tell(self, number: int, state, values=None) -> None:
        with self.connection:
            self.connection.execute(
                "UPDATE trials SET state = ?, objective_values = ? WHERE number = ?",
                (state.name, None if values is None else json.dumps(list(values)), number))

    def trials(self) -> list:
        """Every stored trial as an Optuna ``FrozenTrial``, by number."""
        from optuna.distributions import json_to_distribution
        from optuna.trial import TrialState, create_trial

        out = []
        for number, state, params, dists, values, user, system in self.connection.execute(
                "SELECT * FROM trials ORDER BY number"):
            out.append(create_trial(
                state=TrialState[state], values=None if values is None else json.loads(values),
                params=json.loads(params),
                distributions={k: json_to_distribution(d) for k, d in json.loads(dists).items()},
                user_attrs=json.loads(user), system_attrs=json.loads(system)))
            if number != len(out) - 1:          # numbers are the study's order: no gap
                raise ConfigError(f"{self.path}: trial {number} follows trial "
                                  f"{len(out) - 2}: the search's record is damaged")
        return out


# ----------------------------------------------------------------------- in the workers

_SCENARIOS: dict = {}
_SCENARIOS_KEPT = 8


def evaluate_layout(scenario: dict, name: str, table: dict, maps: int, seed: int) -> list:
    """Run one layout's own policy on the search's maps: ``[(key, sonar, invalid, rows)]``.

    A layout the models cannot be built for (beams too close for their sectors
    to be separated, a beam that cannot detect at the design range) is stored
    as invalid, with the reason, and runs nothing.
    """
    from ..campaign.experiments import build_settings
    from ..episode import run_episode
    from ..scenario import Scenario

    sonar = load_sonar(table)
    key = layout_key(sonar)
    try:
        sc = _SCENARIOS.get(key)
        if sc is None:
            s = build_settings(scenario, where=name)[0]
            sc = Scenario.build(sonar, world=s.world, truth=s.truth, estimate=s.estimate,
                                vehicle=s.vehicle, avoidance=s.avoidance)
            while len(_SCENARIOS) >= _SCENARIOS_KEPT:
                _SCENARIOS.pop(next(iter(_SCENARIOS)))
            _SCENARIOS[key] = sc
        policy = sc.policy("auto")
    except ValueError as err:
        return [(key, repr(sonar), str(err) or type(err).__name__, [])]
    rows = []
    for map_id in range(maps):
        map_rng, sensor, motion = streams(seed, f"{name}-search", map_id)
        r = run_episode(sc, policy, sc.obstacles(map_rng), sensor, motion)
        rows.append((map_id, r.outcome.value, float(r.time_s), float(r.path_length_m)))
    return [(key, repr(sonar), None, rows)]


# ----------------------------------------------------------------------- the sampler


def _derived_seed(*parts) -> int:
    return zlib.crc32(json.dumps(parts).encode()) & 0x7FFFFFFF


def seeded_sampler(seed: int, population: int, space: dict):
    """NSGA-II whose every draw is a function of the stored trials, the trial and the seed.

    Optuna's own samplers keep one random stream for the whole search, so a
    search restarted after a kill would propose other layouts than one never
    stopped.  This one builds the sampler of trial n afresh, seeded by
    (seed, n), and draws a parameter that NSGA-II leaves to random sampling
    (the first generation, a mutation) with a seed of (seed, n, its name).
    """
    import optuna
    from optuna.trial import TrialState

    searched = {name: d for name, d in space.items() if not d.single()}

    class SeededNSGAII(optuna.samplers.BaseSampler):
        def _inner(self, trial):
            return optuna.samplers.NSGAIISampler(population_size=population,
                                                 seed=_derived_seed(seed, trial.number))

        def infer_relative_search_space(self, study, trial):
            # Optuna's intersection of the finished trials' spaces, which every trial here
            # shares (all parameters, every time): computed over all trials at every
            # proposal it took 38 s of a 1300-trial search
            if not any(t.state == TrialState.COMPLETE
                       for t in study.get_trials(deepcopy=False)):
                return {}
            return searched

        def sample_relative(self, study, trial, search_space):
            return self._inner(trial).sample_relative(study, trial, search_space)

        def sample_independent(self, study, trial, param_name, param_distribution):
            rs = optuna.samplers.RandomSampler(seed=_derived_seed(seed, trial.number, param_name))
            return rs.sample_independent(study, trial, param_name, param_distribution)

        def before_trial(self, study, trial):
            self._inner(trial).before_trial(study, trial)

        def after_trial(self, study, trial, state, values):
            self._inner(trial).after_trial(study, trial, state, values)

    return SeededNSGAII()


def load_study(directory, *, sampler=None):
    """The search's trials in ``DIR`` as an (in-memory) Optuna study, for Optuna's own tools
    (``optuna.visualization.plot_pareto_front(load_study(DIR))``, say).

    Trials are stored in ``DIR/design.sqlite``, a row each, rather than in Optuna's RDB
    storage: the sampler reads the trials many times a proposal, which from that storage
    took 0.12 s a trial and writing one 45 ms (measured: 164 s of a 1300-trial search's
    driver, against its workers' ~900 s). The study here has the same trials, numbers,
    states and attributes.
    """
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(directions=["minimize", "minimize"],
                                sampler=sampler or optuna.samplers.RandomSampler(seed=0))
    store = DesignStore(directory)
    try:
        for t in store.trials():
            study.add_trial(t)
    finally:
        store.close()
    return study


def _suggest(trial, spec: DesignSpec) -> dict:
    """Every parameter of the space for ``trial`` (stored ones are returned as stored)."""
    from optuna.distributions import CategoricalDistribution, IntDistribution

    params = {}
    for name, d in spec.space.parameters().items():
        if isinstance(d, IntDistribution):
            params[name] = trial.suggest_int(name, d.low, d.high)
        elif isinstance(d, CategoricalDistribution):
            params[name] = trial.suggest_categorical(name, d.choices)
        else:
            params[name] = trial.suggest_float(name, d.low, d.high, step=d.step)
    return params


class Executor:
    """Where candidates run: one pool of local processes for the whole search, this process,
    or a Dask client.  ``run(tasks, sink, fn)`` stores each ``fn(*task)`` as it arrives
    (``fn`` must be importable by name: the workers are spawned)."""

    def __init__(self, workers: int, client):
        self.client, self.pool = client, None
        if client is None and workers > 1:
            import os
            from concurrent.futures import ProcessPoolExecutor
            from multiprocessing import get_context

            for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
                os.environ.setdefault(k, "1")
            self.pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"),
                                            initializer=die_with_parent,
                                            initargs=(os.getpid(),))

    def run(self, tasks: list, sink, fn=None) -> None:
        from concurrent.futures import FIRST_COMPLETED, wait

        fn = fn or evaluate_layout
        if self.client is not None:
            run_on_dask(iter(tasks), self.client, sink, _NoBar(), fn=fn)
        elif self.pool is None:
            for task in tasks:
                sink.insert(fn(*task))
        else:
            pending = {self.pool.submit(fn, *task) for task in tasks}
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in finished:
                    sink.insert(future.result())

    def close(self, *, failed: bool = False) -> None:
        if self.pool is not None:
            if failed:
                stop_pool(self.pool)
            else:
                self.pool.shutdown(wait=True)


# ----------------------------------------------------------------------- the driver


@dataclass(frozen=True)
class SearchResult:
    """What a finished search found (every figure from the two databases)."""

    directory: Path
    trials: int
    evaluated: int
    invalid: int
    front: list                 # [(key, table, cost, Evaluation)] sorted by cost
    points: list                # every distinct layout evaluated, the same tuples
    baselines: dict             # name -> (table or preset, cost, Evaluation)
    elapsed_s: float


def check_design(spec: DesignSpec, out, *, workers: int, seed: int) -> None:
    """Refuse a search that cannot run, before anything is created."""
    for name, value, low in (("--workers", workers, 1), ("--seed", seed, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ConfigError(f"{name} = {value!r}: expected a whole number ≥ {low}")
    check_output_directory(out)
    try:
        import optuna  # noqa: F401
    except ImportError:                 # pragma: no cover - a dependency
        raise ConfigError("fewbeam design needs Optuna: pip install optuna") from None


MAX_TRIALS_PER_CANDIDATE = 4
"""A search stops after this many trials per asked candidate even if too few of its layouts
could be built (a space of mostly inseparable beams); the report says so."""


def run_search(spec: DesignSpec, out, *, workers: int = 1, seed: int = 0, scheduler=None,
               progress: bool | None = None, scheduler_timeout_s: float = 5.0) -> SearchResult:
    """Run (or resume) the search of ``spec`` into ``out``; the front on the search's maps."""
    from optuna.trial import TrialState

    check_design(spec, out, workers=workers, seed=seed)
    t0 = time.perf_counter()
    client, own = (None, False)
    if scheduler is not None:
        client, own = dask_client(scheduler, scheduler_timeout_s)
    directory = Path(out)
    store = DesignStore(directory)
    executor = None
    keys: dict[str, tuple] = {}

    def built(table: dict) -> tuple:
        """(key, sonar) of a layout's table, built once."""
        text = json.dumps(table, sort_keys=True)
        if text not in keys:
            sonar = load_sonar(table)
            keys[text] = (layout_key(sonar), sonar)
        return keys[text]

    def key_of(table: dict) -> str:
        return built(table)[0]

    try:
        store.bind({"spec": spec.source, "format": 1}, seed=seed)
        study = load_study(directory, sampler=seeded_sampler(seed, spec.population,
                                                            spec.space.parameters()))
        _warm_up(spec, client)
        executor = Executor(workers, client)
        generations = math.ceil(spec.candidates / spec.population)
        total = (generations * spec.population + len(spec.compare)) * spec.maps  # an estimate
        with EpisodeProgress(total, store.episodes(), mode=progress_mode(progress),
                             every_s=10.0) as bar:
            waiting: dict[str, list] = {}

            def tell(number: int, table) -> None:
                key = key_of(table)
                if store.invalid(key) is not None:
                    study.tell(number, state=TrialState.FAIL)
                    store.tell(number, TrialState.FAIL)
                    return
                values = [store.evaluation(key).failures_per_1000,
                          spec.cost_of(built(table)[1])]
                study.tell(number, values)
                store.tell(number, TrialState.COMPLETE, values)

            def stored(rows) -> None:          # a candidate's rows are in: tell its trials
                for key, *_ in rows:
                    for number, table in waiting.pop(key, []):
                        tell(number, table)

            sink = EpisodeSink(store, bar, then=stored)

            def evaluate(tables: list[dict]) -> None:
                todo, seen = [], set()
                for table in tables:
                    key = key_of(table)
                    if key not in seen and not store.done(key, spec.maps):
                        seen.add(key)
                        todo.append((spec.scenario, spec.name, table, spec.maps, seed))
                # the costliest first (an episode's cost grows with the beams), so that the
                # workers finish a generation together rather than one waiting on the last
                todo.sort(key=lambda task: -len(task[2]["beams"]))
                executor.run(todo, sink)

            baselines = {s.name: sonar_table(src) for s, src in
                         zip(spec.compare, spec.compare_source, strict=True)}
            evaluate(list(baselines.values()))
            limit = MAX_TRIALS_PER_CANDIDATE * spec.candidates
            while True:
                trials = study.get_trials(deepcopy=False)
                running = [t for t in trials if t.state == TrialState.RUNNING]
                complete = {key_of(spec.layout(t.params)) for t in trials
                            if t.state == TrialState.COMPLETE}
                if not running and (len(complete) >= spec.candidates or len(trials) >= limit):
                    break
                # A generation is asked whole before any of it runs, also after a restart: a
                # trial stored as running (stored with all its parameters) is taken up again.
                batch = [(t.number, spec.layout(t.params)) for t in running]
                while (len(trials) + len(batch) - len(running)) % spec.population or not batch:
                    trial = study.ask()
                    table = spec.layout(_suggest(trial, spec))
                    trial.set_user_attr("layout", key_of(table))
                    store.add_trial(study.get_trials(deepcopy=False)[trial.number])
                    batch.append((trial.number, table))
                for number, table in batch:
                    if store.done(key_of(table), spec.maps):
                        tell(number, table)
                    else:
                        waiting.setdefault(key_of(table), []).append((number, table))
                evaluate([table for _, table in batch])
                assert not waiting, "every candidate of a generation is evaluated"
        executor.close()
        executor = None
        return _result(spec, study, store, directory, baselines, time.perf_counter() - t0)
    finally:
        if executor is not None:
            executor.close(failed=True)
        store.close()
        if own:
            client.close()


def _result(spec, study, store, directory, baselines, elapsed) -> SearchResult:
    from optuna.trial import TrialState

    trials = study.get_trials(deepcopy=False)
    keys = {}
    for t in trials:
        if t.state == TrialState.COMPLETE:
            table = spec.layout(t.params)
            keys.setdefault(layout_key(load_sonar(table)), (table, t.values))
    invalid = {t.user_attrs.get("layout") for t in trials if t.state == TrialState.FAIL}
    points = [(key, table, float(values[1]), store.evaluation(key))
              for key, (table, values) in keys.items()]
    front = pareto_front(points)
    base = {}
    for name, table in baselines.items():
        key = layout_key(load_sonar(table))
        base[name] = (table, spec.cost_of(load_sonar(table)), store.evaluation(key))
    return SearchResult(directory, len(trials), len(keys) + len(invalid), len(invalid), front,
                        points, base, elapsed)


def pareto_front(points: list) -> list:
    """The points no other point beats on both failures and cost, by cost then failures.

    Of layouts with equal objectives, the first met is kept.

    >>> from fewbeam.design.search import Evaluation as E
    >>> pts = [("a", {}, 1.0, E("a", 100, 9, 0, 0)), ("b", {}, 3.0, E("b", 100, 2, 0, 0)),
    ...        ("c", {}, 3.0, E("c", 100, 4, 0, 0)), ("d", {}, 5.0, E("d", 100, 2, 1, 0))]
    >>> [p[0] for p in pareto_front(pts)]
    ['a', 'b']
    """
    front = []
    for p in sorted(points, key=lambda p: (p[2], p[3].failures, p[0])):
        if not front or p[3].failures < front[-1][3].failures:
            front.append(p)
    return front


class EpisodeSink:
    """The store, and the progress counted in episodes as each candidate's rows arrive;
    ``then(rows)`` after they are stored."""

    def __init__(self, store: DesignStore, bar, then=None):
        self.store, self.bar, self.then = store, bar, then

    def insert(self, rows) -> None:
        self.store.insert(rows)
        self.bar.update(sum(len(r[3]) for r in rows))
        if self.then is not None:
            self.then(rows)


class _NoBar:
    def update(self, n: int) -> None:
        pass


def sonar_table(source) -> dict:
    """The sonar table (JSON-able) of a ``compare`` entry: a preset's or a file's own TOML, or
    the table given, so that the sonar built from it is the very same."""
    from importlib import resources

    from .._config import load_toml
    from ..sonar import PRESETS

    if isinstance(source, dict):
        return json.loads(json.dumps(source))
    if source in PRESETS:
        path = resources.files("fewbeam") / "data" / "sonars" / f"{source}.toml"
        with resources.as_file(path) as real:
            return load_toml(real)
    return load_toml(source)


def _warm_up(spec: DesignSpec, client) -> None:
    """Compile (or load) the loop and the LLR kinds the space's beam counts use, here, before
    the workers start, so that they load the on-disk cache instead of compiling it each."""
    if client is not None:
        return
    from ..episode import run_episode, warm_up
    from ..jit import compilation_notice
    from ..scenario import Scenario
    from ..world import WorldConfig

    scenarios = []
    for n in range(spec.space.beams[0], spec.space.beams[1] + 1):
        params = {"beams": n}
        for k in range(1, n // 2 + 1):            # spread the pairs over the azimuth range
            span = spec.space.azimuth
            params[f"pair{k}_azimuth_deg"] = span.low + (span.high - span.low) * k / (n // 2 + 1)
        try:
            scenarios.append(Scenario.build(load_sonar(spec.layout(params)),
                                            world=WorldConfig(n_obstacles=0)))
        except ValueError:
            continue
    warm_up(also=scenarios)                         # their other LLR kinds beside the helper
    for sc in scenarios:
        with compilation_notice():                  # silent when the cache holds the kinds
            run_episode(sc, sc.policy("auto"), sc.obstacles(0), np.random.default_rng(0),
                        np.random.default_rng(1))


__all__ = ["DB_NAME", "DesignStore", "EpisodeSink", "Evaluation", "Executor", "SearchResult",
           "bind_record", "check_design", "evaluate_layout", "load_study", "pareto_front",
           "run_search", "seeded_sampler", "sonar_table"]
