"""Run experiments: paired maps, derived seeds, batches on local processes, resumable storage.

Seeds derive from (campaign seed, experiment name, map id, stream) with
:class:`numpy.random.SeedSequence` — stream 0 draws the map, 1 the sonar
fluctuations, 2 the navigation noise — so every sonar and policy sees the same
map with the same noise streams (paired design), every setting of an
experiment reuses the same maps (for the density experiment the maps are
nested: the first n obstacles of a denser map are the sparser map), and the
results do not depend on the number of workers or the order in which batches
finish.  Only the driver writes to the store, one transaction per batch.

Batches are generated lazily, a chunk of map ids at a time, so the driver's
memory does not grow with the number of runs; a campaign whose rows could not
fit in one SQLite database, or on the disk that holds it, is refused before
anything is created.  Local workers exit when the driver dies, even by
SIGKILL.
"""

from __future__ import annotations

import ctypes
import math
import os
import shutil
import signal
import sqlite3
import sys
import threading
import time
import zlib
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from multiprocessing import get_context
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .. import __version__
from .._config import ConfigError, check_output_directory
from ..episode import run_episode, warm_up
from ..scenario import Scenario
from .experiments import BASELINES, Experiment, load_experiment
from .store import DB_NAME, Store


def streams(seed: int, experiment: str, map_id: int):
    """The (map, sensor, motion) generators of one map of one experiment."""
    key = zlib.crc32(experiment.encode())
    return tuple(np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(key, map_id, s)))
                 for s in range(3))


_EXPERIMENTS: dict[str, Experiment] = {}
_SCENARIOS: dict[tuple, Scenario] = {}


def _experiment(source: dict) -> Experiment:
    key = repr(sorted(source.items()))
    if key not in _EXPERIMENTS:
        _EXPERIMENTS[key] = load_experiment(source)
    return _EXPERIMENTS[key]


def scenario_for(experiment: Experiment, setting_index: int, sonar) -> Scenario:
    """The scenario of one sonar in one setting of an experiment (built once per process)."""
    key = (experiment.name, repr(experiment.source), setting_index, sonar.name)
    if key not in _SCENARIOS:
        s = experiment.settings[setting_index]
        _SCENARIOS[key] = Scenario.build(sonar, world=s.world, truth=s.truth, estimate=s.estimate,
                                         vehicle=s.vehicle, avoidance=s.avoidance)
    return _SCENARIOS[key]


def run_batch(source: dict, setting_index: int, map_ids: tuple[int, ...], seed: int) -> list:
    """Episode rows of some maps of one setting, every (sonar, policy) on every map."""
    experiment = _experiment(source)
    setting = experiment.settings[setting_index]
    scenarios = {s.name: scenario_for(experiment, setting_index, s) for s in experiment.sonars}
    first = experiment.sonars[0].name
    policies = {}
    for sonar, policy in experiment.combos:
        sc = scenarios[first if sonar == "-" else sonar]
        policies[(sonar, policy)] = (sc, sc.policy(policy))
    rows = []
    for map_id in map_ids:
        map_rng, _, _ = streams(seed, experiment.name, map_id)
        obstacles = scenarios[first].obstacles(map_rng)
        for (sonar, name), (sc, policy) in policies.items():
            _, sensor, motion = streams(seed, experiment.name, map_id)
            r = run_episode(sc, policy, obstacles, sensor, motion)
            detections = [None if math.isnan(d) else round(float(d), 3)
                          for d in r.first_detection_range_m]
            rows.append((experiment.name, setting_index, setting.label, map_id, sonar, name,
                         r.outcome, r.time_s, r.path_length_m, r.closest_approach_m,
                         int(r.interventions), int(r.pings), repr(detections)))
    return rows


def campaign_config(experiments: list[Experiment], runs: int | None) -> dict:
    """What determines a campaign's results (stored; a rerun must match it)."""
    return {"experiments": {e.name: e.resolved(runs) for e in experiments}}


MIN_BYTES_PER_EPISODE = 100
"""A lower bound on the database bytes of one stored episode (its row and its key's index
entry).  Measured on 100 000 stored rows: 133 B with no obstacle, 139 B with one obstacle's
detection range, 242 B with fifteen; the capacity check uses the bound, so it refuses only
campaigns that certainly cannot fit."""

CHUNK_MAPS = 10_000
"""Map ids looked up in the store at a time when generating batches (bounds the memory)."""


def episodes_in(experiments: list[Experiment], runs: int | None = None) -> int:
    """Number of episodes a campaign has in all (stored or not)."""
    return sum((runs or e.runs) * len(e.settings) * len(e.combos) for e in experiments)


def check_campaign(experiments: list[Experiment], out: str | Path, *, runs: int | None = None,
                   workers: int = 1, seed: int = 0, runs_option: str = "runs") -> None:
    """Refuse a campaign that cannot run, before anything is created; messages name the input.

    Checks the numbers (``runs`` ≥ 1, ``workers`` ≥ 1, ``seed`` ≥ 0, whole),
    the output directory (a writable directory, or creatable), and that the
    episode rows fit: at least :data:`MIN_BYTES_PER_EPISODE` each, they must
    fit in SQLite's largest database and in the free space of the disk under
    ``out``.  ``runs_option`` is how the caller's user wrote ``runs``
    (``"--runs"`` for the command line).
    """
    if runs is not None:
        _check_whole(runs_option, runs, 1)
    _check_whole("workers", workers, 1)
    _check_whole("seed", seed, 0)
    check_output_directory(out)
    for e in experiments:
        _check_whole(f"{e.where or e.name}: runs", e.runs, 1)
    total = episodes_in(experiments, runs)
    stored = 0
    if (Path(out) / DB_NAME).is_file():
        with Store(out, create=False) as store:
            stored = store.count()
    need = (total - stored) * MIN_BYTES_PER_EPISODE
    with sqlite3.connect(":memory:") as con:
        sqlite_max = (con.execute("PRAGMA page_size").fetchone()[0]
                      * con.execute("PRAGMA max_page_count").fetchone()[0])
    where = next(p for p in Path(out).absolute().parents if p.exists())
    where = Path(out) if Path(out).exists() else where
    free = shutil.disk_usage(where).free
    if need <= min(sqlite_max, free):
        return
    big = max(experiments, key=lambda e: episodes_in([e], runs))
    n = runs or big.runs
    asked = f"{runs_option} {runs}" if runs is not None else f"{big.where or big.name}: runs = {n}"
    limits = []
    if need > sqlite_max:
        limits.append(f"SQLite's limit of {_size(sqlite_max)} for one database")
    if need > free:
        limits.append(f"the {_size(free)} free on the disk of {where}")
    raise ConfigError(
        f"{asked} asks for {total:.3g} episodes ({big.name}: {len(big.settings)} setting(s) × "
        f"{n} maps × {len(big.combos)} vehicles{', and more' if len(experiments) > 1 else ''}); "
        f"stored at ≥ {MIN_BYTES_PER_EPISODE} B each they need ≥ {_size(need)}, more than "
        + " and ".join(limits) + ". Ask for fewer runs.")


def _check_whole(name: str, value, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(f"{name} = {value!r}: expected a whole number ≥ {minimum}")


def _size(n_bytes: float) -> str:
    for unit, size in (("PB", 1e15), ("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if n_bytes >= size:
            return f"{n_bytes / size:.3g} {unit}"
    return f"{n_bytes:.0f} B"


def run_campaign(experiments: list[Experiment], out: str | Path, *, runs: int | None = None,
                 workers: int = 1, seed: int = 0, batch_size: int | None = None,
                 progress: bool | None = None, scheduler=None, progress_every_s: float = 10.0,
                 scheduler_timeout_s: float = 5.0, runs_option: str = "runs") -> Path:
    """Run (or resume) experiments into ``out``; returns the database path.

    ``runs`` overrides every experiment's number of paired maps per setting.
    ``workers`` local processes (1: in this process).  ``scheduler``: a Dask
    distributed scheduler address (or a ``Cluster``/``Client``) to run the
    batches on instead — same seeds, same storage, same results; its workers
    need fewbeam installed; an address where no scheduler answers within
    ``scheduler_timeout_s`` is refused.  ``progress``: None shows a bar on a
    terminal and otherwise a line every ``progress_every_s`` seconds on
    standard error (done/total, rate, time left); True always the bar; False
    nothing.  Everything is checked (:func:`check_campaign`) and the scheduler
    reached before the output directory or database is created.
    """
    check_campaign(experiments, out, runs=runs, workers=workers, seed=seed,
                   runs_option=runs_option)
    client, own_client = (None, False)
    if scheduler is not None:
        client, own_client = dask_client(scheduler, scheduler_timeout_s)
    try:
        store = Store(out)
        try:
            store.bind(campaign_config(experiments, runs), version=__version__, seed=seed)
            total = stored = 0
            for e in experiments:
                n, per_map = runs or e.runs, len(e.combos)
                for s in e.settings:
                    done = store.count_done_maps(e.name, s.index, per_map)
                    total += n * per_map
                    stored += done * per_map
            tasks = _batches(experiments, store, runs, workers, seed, batch_size)
            if client is None and stored < total:
                warm_up()               # compile once here: the workers load the cache
            with EpisodeProgress(total, stored, mode=progress_mode(progress),
                                 every_s=progress_every_s) as bar:
                if client is not None:
                    run_on_dask(tasks, client, store, bar)
                elif workers == 1:
                    for task in tasks:
                        rows = run_batch(*task)
                        store.insert(rows)
                        bar.update(len(rows))
                else:
                    run_on_processes(tasks, workers, store, bar)
        finally:
            store.close()
    finally:
        if own_client:
            client.close()
    return Path(out) / DB_NAME


def _batches(experiments, store: Store, runs, workers: int, seed: int,
             batch_size: int | None) -> Iterator[tuple]:
    """The batches still to run, in key order, generated a chunk of map ids at a time."""
    for e in experiments:
        n, per_map = runs or e.runs, len(e.combos)
        for s in e.settings:
            remaining = n - store.count_done_maps(e.name, s.index, per_map)
            if remaining <= 0:
                continue
            size = batch_size or max(1, min(25, math.ceil(remaining / (4 * workers))))
            for start in range(0, n, CHUNK_MAPS):
                stop = min(n, start + CHUNK_MAPS)
                done = store.done_maps(e.name, s.index, per_map, start=start, stop=stop)
                todo = [m for m in range(start, stop) if m not in done]
                for k in range(0, len(todo), size):
                    yield (e.source, s.index, tuple(todo[k:k + size]), seed)


def progress_mode(progress: bool | None) -> str:
    """How :class:`EpisodeProgress` shows: ``progress`` None gives a bar on a terminal and
    lines otherwise; True always the bar; False nothing."""
    if progress is False:
        return "off"
    return "bar" if progress or sys.stderr.isatty() else "lines"


class EpisodeProgress:
    """Progress on standard error: a tqdm bar on a terminal, else a line every ``every_s``.

    ``total`` may be an estimate (a design search runs generations until it has its distinct
    layouts): where more episodes come in, the total grows with them."""

    def __init__(self, total: int, stored: int, *, mode: str, every_s: float,
                 stream=None, clock=time.monotonic):
        self.total, self.done, self.mode = total, stored, mode
        self.stored = stored
        self.todo = total - stored
        self.every_s, self.clock = every_s, clock
        self.stream = stream or sys.stderr
        self.start = self.last = clock()
        self.bar = None
        if mode == "bar":
            self.bar = tqdm(total=self.todo, unit="episode", smoothing=0.05, file=self.stream)
        elif mode == "lines":
            already = f" ({stored} of {total} already stored)" if stored else ""
            self._print(f"{self.todo} episodes to run{already}; a line every {every_s:g} s")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close(finished=exc[0] is None)

    def _print(self, text: str) -> None:
        print(f"fewbeam: {text}", file=self.stream, flush=True)

    def update(self, n: int) -> None:
        self.done += n
        if self.done > self.total:              # an estimate, exceeded
            self.total = self.done
            self.todo = self.total - self.stored
            if self.bar is not None:
                self.bar.total = self.todo
        if self.bar is not None:
            self.bar.update(n)
        elif self.mode == "lines":
            now = self.clock()
            if now - self.last >= self.every_s:
                self.last = now
                ran = self.done - self.stored
                rate = ran / max(now - self.start, 1e-9)
                left = (self.total - self.done) / rate if rate > 0 else float("inf")
                self._print(f"{self.done}/{self.total} episodes "
                            f"({100.0 * self.done / max(self.total, 1):.0f} %), "
                            f"{rate:.3g} episodes/s, about {duration(left)} left")

    def close(self, *, finished: bool = True) -> None:
        if self.bar is not None:
            self.bar.close()
        elif self.mode == "lines" and finished:
            self._print(f"{self.done}/{self.total} episodes; ran {self.done - self.stored} in "
                        f"{duration(self.clock() - self.start)}")


def duration(seconds: float) -> str:
    """A human duration: ``"42 s"``, ``"3 min 05 s"``, ``"2 h 03 min"``, ``"4 d 07 h"``.

    >>> [duration(s) for s in (0.4, 42, 185, 7380, 369_000, 3.2e9)]
    ['< 1 s', '42 s', '3 min 05 s', '2 h 03 min', '4 d 06 h', '101 years']
    """
    if not math.isfinite(seconds):
        return "an unknown time"
    if seconds < 1.0:
        return "< 1 s"
    s = int(round(seconds))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    if s < 86400:
        return f"{s // 3600} h {s % 3600 // 60:02d} min"
    if s < 365 * 86400:
        return f"{s // 86400} d {s % 86400 // 3600:02d} h"
    return f"{seconds / (365.25 * 86400):.3g} years"


def dask_client(scheduler, timeout_s: float):
    """(client, whether we own it): connect to a scheduler address, failing within timeout_s."""
    try:
        from dask.distributed import Client
    except ImportError:
        raise ConfigError("--scheduler needs Dask: pip install \"fewbeam[dask]\"") from None
    if isinstance(scheduler, Client):
        return scheduler, False
    try:
        return Client(scheduler, timeout=f"{timeout_s}s"), True
    except (OSError, TimeoutError) as err:
        raise ConfigError(f"--scheduler {scheduler}: no Dask scheduler answered within "
                          f"{timeout_s:g} s ({err})") from None
    except ValueError as err:
        raise ConfigError(f"--scheduler {scheduler}: not a scheduler address ({err})") from None


def run_on_dask(tasks, client, store, bar, fn=None) -> None:
    """Run ``fn(*task)`` (default :func:`run_batch`) for every task on a Dask client, storing
    each result's rows as it arrives."""
    from dask.distributed import as_completed

    fn = fn or run_batch

    window = max(4, 2 * sum(client.nthreads().values()))
    running = as_completed()
    for task in tasks:
        running.add(client.submit(fn, *task, pure=False))
        if running.count() >= window:
            break
    for future in running:
        rows = future.result()
        store.insert(rows)
        bar.update(len(rows))
        task = next(tasks, None)
        if task is not None:
            running.add(client.submit(fn, *task, pure=False))


def run_on_processes(tasks, workers, store, bar, fn=None) -> None:
    """Run ``fn(*task)`` (default :func:`run_batch`) for every task on ``workers`` local
    processes, storing each result's rows as it arrives."""
    fn = fn or run_batch
    context = get_context("spawn")
    env = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)          # one thread per worker process: the cores are the workers
    try:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=context,
                                   initializer=die_with_parent, initargs=(os.getpid(),))
        try:
            pending = set()
            while True:
                while len(pending) < 2 * workers:
                    task = next(tasks, None)
                    if task is None:
                        break
                    pending.add(pool.submit(fn, *task))
                if not pending:
                    break
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in finished:
                    rows = future.result()
                    store.insert(rows)
                    bar.update(len(rows))
        except BaseException:
            stop_pool(pool)        # Ctrl-C or an error: do not wait for the batches in flight
            raise
        pool.shutdown(wait=True)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel what is queued and end the workers now (they write nothing; a rerun redoes
    their batches).  Waiting for them, as leaving the executor's ``with`` does, could take a
    batch's time, or hang when only the driver received the interrupt."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout=5.0)


PARENT_POLL_S = 0.5
"""How often a worker's watchdog checks that the process that started it is alive, s."""

_PR_SET_PDEATHSIG = 1


def die_with_parent(parent_pid: int) -> None:
    """Make this worker process exit when ``parent_pid`` (the campaign driver) dies.

    On Linux the kernel sends SIGKILL when the parent exits
    (``prctl(PR_SET_PDEATHSIG)``); everywhere, a daemon thread checks every
    :data:`PARENT_POLL_S` that the parent is still ``os.getppid()`` and
    exits the process when it is not (the parent died and the worker was
    re-parented).  Workers write nothing, so exiting at any moment loses at
    most their unfinished batch, which a rerun does again.
    """
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):   # pragma: no cover - no prctl: the watchdog remains
            pass
    if os.getppid() != parent_pid:          # the parent died before we got here
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True,
                     name="fewbeam-parent-watchdog").start()


def _watch_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


__all__ = ["BASELINES", "EpisodeProgress", "campaign_config", "check_campaign", "dask_client",
           "die_with_parent", "episodes_in", "progress_mode", "run_batch", "run_campaign",
           "run_on_dask", "run_on_processes", "scenario_for", "stop_pool", "streams"]
