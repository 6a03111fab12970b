"""SQLite storage of a campaign: one database per output directory, written by the driver only.

Tables:

``campaign``  one row: the resolved configuration (JSON), package version, seed.
``episodes``  one row per finished episode, keyed by
              (experiment, setting, map_id, sonar, policy).

The database is in WAL mode and every batch of episodes is one transaction,
so a campaign killed at any moment (SIGKILL included) keeps exactly the
batches it committed; rows are inserted with ``INSERT OR IGNORE`` on the key,
so a rerun can never store an episode twice.

``first_detection_range_m`` holds, per obstacle of the map, the range (m) at
which the vehicle first detected it, or none; it is stored as the Python
literal the runner wrote (``[None, 41.25]``) and exported as JSON
(``[null, 41.25]``).
"""

from __future__ import annotations

import ast
import csv
import json
import math
import sqlite3
import sys
from pathlib import Path
from typing import NamedTuple

from .._config import ConfigError

DB_NAME = "campaign.sqlite"

COLUMNS = ("experiment", "setting", "setting_label", "map_id", "sonar", "policy", "outcome",
           "time_s", "path_length_m", "closest_approach_m", "interventions", "pings",
           "first_detection_range_m")
"""Columns of the episode table, in order."""

OUTCOMES = ("goal", "collision", "left_area", "timeout")
"""The stored outcomes (the values of :class:`fewbeam.episode.Outcome`)."""

FAILURES = ("collision", "left_area")
"""Outcomes that count as a failure: a vehicle that leaves the area has not reached its goal
safely.  A timeout (still travelling at the time limit) is neither a failure nor a success."""


class OutcomeCounts(NamedTuple):
    """How the episodes of one (experiment, setting, sonar, policy) ended."""

    episodes: int
    goal: int
    collision: int
    left_area: int
    timeout: int
    goal_path_m: float
    """Mean path length over the episodes that reached the goal, m (NaN if none did)."""

    @property
    def failures(self) -> int:
        """Collisions and departures from the area (:data:`FAILURES`)."""
        return self.collision + self.left_area

_SCHEMA = """
CREATE TABLE IF NOT EXISTS campaign (
    id INTEGER PRIMARY KEY CHECK (id = 1),
    config TEXT NOT NULL,
    version TEXT NOT NULL,
    seed INTEGER NOT NULL
);
CREATE TABLE IF NOT EXISTS episodes (
    experiment TEXT NOT NULL,
    setting INTEGER NOT NULL,
    setting_label TEXT NOT NULL,
    map_id INTEGER NOT NULL,
    sonar TEXT NOT NULL,
    policy TEXT NOT NULL,
    outcome TEXT NOT NULL,
    time_s REAL NOT NULL,
    path_length_m REAL NOT NULL,
    closest_approach_m REAL NOT NULL,
    interventions INTEGER NOT NULL,
    pings INTEGER NOT NULL,
    first_detection_range_m TEXT NOT NULL,
    PRIMARY KEY (experiment, setting, map_id, sonar, policy)
);
"""


class Store:
    """The campaign database in ``directory``.

    ``create=True`` (what a campaign does) creates the directory and the
    database if needed; ``create=False`` (what ``report`` and ``export`` do)
    opens an existing campaign and creates nothing: a directory without one is
    a :class:`ConfigError` that says so.
    """

    def __init__(self, directory: str | Path, *, create: bool = True):
        self.directory = Path(directory)
        self.path = self.directory / DB_NAME
        if not create:
            _require_campaign(self.directory)
        else:
            self.directory.mkdir(parents=True, exist_ok=True)
        try:
            if create:
                self.connection = sqlite3.connect(self.path)
            else:   # mode=rw: never creates the file
                self.connection = sqlite3.connect(f"{self.path.resolve().as_uri()}?mode=rw",
                                                  uri=True)
            self.connection.execute("PRAGMA journal_mode=WAL")
            self.connection.execute("PRAGMA synchronous=NORMAL")
            self.connection.executescript(_SCHEMA)
        except sqlite3.DatabaseError as err:
            raise ConfigError(f"{self.path}: not a campaign database ({err})") from None

    def close(self) -> None:
        self.connection.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- configuration ---------------------------------------------------------------

    def bind(self, config: dict, *, version: str, seed: int) -> None:
        """Record the campaign's configuration, or refuse one that differs from the stored one."""
        text = json.dumps(config, sort_keys=True)
        row = self.connection.execute("SELECT config, seed FROM campaign").fetchone()
        if row is None:
            with self.connection:
                self.connection.execute(
                    "INSERT INTO campaign (id, config, version, seed) VALUES (1, ?, ?, ?)",
                    (text, version, seed))
            return
        stored, stored_seed = json.loads(row[0]), row[1]
        differences = _differences(stored, config)
        if stored_seed != seed:
            differences.insert(0, f"seed: stored {stored_seed}, now {seed}")
        if differences:
            shown = "; ".join(differences[:5])
            more = f" (and {len(differences) - 5} more)" if len(differences) > 5 else ""
            raise ConfigError(f"{self.path} holds a campaign with a different configuration: "
                              f"{shown}{more}. Use another --out directory.")

    def stored_config(self) -> tuple[dict, str, int]:
        row = self.connection.execute("SELECT config, version, seed FROM campaign").fetchone()
        if row is None:
            raise ConfigError(f"{self.path} holds no campaign")
        return json.loads(row[0]), row[1], row[2]

    # -- episodes ----------------------------------------------------------------------

    def done_maps(self, experiment: str, setting: int, rows_per_map: int, *,
                  start: int = 0, stop: int | None = None) -> set[int]:
        """Map ids in [start, stop) of a setting whose every (sonar, policy) row is stored."""
        cursor = self.connection.execute(
            "SELECT map_id FROM episodes WHERE experiment = ? AND setting = ? AND map_id >= ? "
            "AND map_id < ? GROUP BY map_id HAVING COUNT(*) >= ?",
            (experiment, setting, start, 2 ** 63 - 1 if stop is None else stop, rows_per_map))
        return {r[0] for r in cursor}

    def count_done_maps(self, experiment: str, setting: int, rows_per_map: int) -> int:
        """How many maps of a setting have every (sonar, policy) row stored."""
        return self.connection.execute(
            "SELECT COUNT(*) FROM (SELECT map_id FROM episodes WHERE experiment = ? AND "
            "setting = ? GROUP BY map_id HAVING COUNT(*) >= ?)",
            (experiment, setting, rows_per_map)).fetchone()[0]

    def insert(self, rows: list[tuple]) -> None:
        """Insert one batch of episode rows in one transaction (duplicates ignored)."""
        marks = ", ".join("?" * len(COLUMNS))
        with self.connection:
            self.connection.executemany(
                f"INSERT OR IGNORE INTO episodes ({', '.join(COLUMNS)}) VALUES ({marks})", rows)

    def episodes(self, experiment: str | None = None) -> list[dict]:
        """Episode rows (as dicts), ordered by their key."""
        query = f"SELECT {', '.join(COLUMNS)} FROM episodes"
        args: tuple = ()
        if experiment is not None:
            query += " WHERE experiment = ?"
            args = (experiment,)
        query += " ORDER BY experiment, setting, map_id, sonar, policy"
        return [dict(zip(COLUMNS, r, strict=True))
                for r in self.connection.execute(query, args)]

    def count(self) -> int:
        return self.connection.execute("SELECT COUNT(*) FROM episodes").fetchone()[0]

    # -- aggregates for the report (bounded memory, whatever the campaign's size) ------

    def settings(self) -> list[tuple[str, int, str, int]]:
        """(experiment, setting, label, maps) of every setting with stored episodes."""
        return self.connection.execute(
            "SELECT experiment, setting, setting_label, COUNT(DISTINCT map_id) FROM episodes "
            "GROUP BY experiment, setting ORDER BY experiment, setting").fetchall()

    def outcome_counts(self) -> dict[tuple[str, int, str, str], OutcomeCounts]:
        """{(experiment, setting, sonar, policy): :class:`OutcomeCounts`}."""
        rows = self.connection.execute(
            "SELECT experiment, setting, sonar, policy, COUNT(*), "
            + ", ".join(f"SUM(outcome = '{o}')" for o in OUTCOMES)
            + ", AVG(CASE WHEN outcome = 'goal' THEN path_length_m END) "
            "FROM episodes GROUP BY experiment, setting, sonar, policy")
        return {(e, s, sonar, policy): OutcomeCounts(
                    int(n), *(int(k) for k in by_outcome),
                    math.nan if goal_path is None else float(goal_path))
                for e, s, sonar, policy, n, *by_outcome, goal_path in rows}

    def paired_counts(self, experiment: str, first: tuple[str, str], second: tuple[str, str],
                      *, events: tuple[str, ...] = ("collision",)
                      ) -> dict[int, tuple[int, int, int, int]]:
        """Per setting, the paired 2×2 table of two (sonar, policy) on the same maps.

        A map counts as an event for a vehicle when its outcome is one of
        ``events`` (collisions by default; :data:`FAILURES` for failures).
        Returns {setting: (both, only first, only second, neither)}.
        """
        unknown = set(events) - set(OUTCOMES)
        if not events or unknown:
            raise ValueError(f"events = {events!r}: expected outcomes among {', '.join(OUTCOMES)}")
        marks = ", ".join("?" * len(events))
        rows = self.connection.execute(
            "SELECT setting, SUM(x AND y), SUM(x AND NOT y), SUM(NOT x AND y), "
            "SUM(NOT x AND NOT y) FROM ("
            f"SELECT a.setting AS setting, a.outcome IN ({marks}) AS x, "
            f"b.outcome IN ({marks}) AS y "
            "FROM episodes AS a JOIN episodes AS b ON b.experiment = a.experiment "
            "AND b.setting = a.setting AND b.map_id = a.map_id AND b.sonar = ? AND b.policy = ? "
            "WHERE a.experiment = ? AND a.sonar = ? AND a.policy = ?) GROUP BY setting",
            (*events, *events, *second, experiment, *first))
        return {s: tuple(int(v) for v in counts) for s, *counts in rows}

    def first_differing_map(self, experiment: str, setting: int, reference: tuple[str, str],
                            others: list[tuple[str, str]]) -> int | None:
        """The smallest map id of a setting on which ``reference`` and any of ``others`` (each a
        (sonar, policy)) ended differently, or None if they never did (or nothing is stored)."""
        if not others:
            return None
        which = " OR ".join("(b.sonar = ? AND b.policy = ?)" for _ in others)
        row = self.connection.execute(
            "SELECT MIN(a.map_id) FROM episodes AS a JOIN episodes AS b "
            "ON b.experiment = a.experiment AND b.setting = a.setting AND b.map_id = a.map_id "
            "WHERE a.experiment = ? AND a.setting = ? AND a.sonar = ? AND a.policy = ? "
            f"AND ({which}) AND b.outcome != a.outcome",
            (experiment, setting, *reference, *[v for combo in others for v in combo])
        ).fetchone()
        return None if row is None or row[0] is None else int(row[0])

    def outcomes(self, experiment: str, setting: int, map_ids: range
                 ) -> dict[int, dict[tuple[str, str], str]]:
        """{map_id: {(sonar, policy): outcome}} for some maps of one setting."""
        out: dict[int, dict[tuple[str, str], str]] = {}
        for map_id, sonar, policy, outcome in self.connection.execute(
                "SELECT map_id, sonar, policy, outcome FROM episodes WHERE experiment = ? AND "
                "setting = ? AND map_id >= ? AND map_id < ? ORDER BY map_id",
                (experiment, setting, map_ids.start, map_ids.stop)):
            out.setdefault(map_id, {})[(sonar, policy)] = outcome
        return out

    # -- export --------------------------------------------------------------------------

    def export_csv(self, path: str | Path) -> Path | str:
        """Write the episode table as CSV to ``path``, or to standard output for ``"-"``.

        One row per episode, in key order, with a header of :data:`COLUMNS`;
        ``first_detection_range_m`` is a JSON list with one number (m) or
        ``null`` per obstacle.  A file is written whole or not at all (it is
        written beside its place and renamed).
        """
        if str(path) == "-":
            self._write_csv(sys.stdout)
            sys.stdout.flush()
            return "-"
        path = Path(path)
        partial = path.with_name(f".{path.name}.partial")
        try:
            with partial.open("w", newline="") as fh:
                self._write_csv(fh)
            partial.replace(path)
        finally:
            partial.unlink(missing_ok=True)
        return path

    def _write_csv(self, fh) -> None:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(COLUMNS)
        last = len(COLUMNS) - 1
        for row in self.connection.execute(
                f"SELECT {', '.join(COLUMNS)} FROM episodes "
                "ORDER BY experiment, setting, map_id, sonar, policy"):
            row = list(row)
            row[last] = detections_json(row[last])
            writer.writerow(row)


def detections_json(stored: str) -> str:
    """The stored detection ranges as a JSON list of numbers and nulls.

    >>> detections_json("[None, 41.25, 7.0]")
    '[null, 41.25, 7.0]'
    """
    return json.dumps(ast.literal_eval(stored))


def _require_campaign(directory: Path) -> None:
    hint = (f"`fewbeam reproduce --out {directory}` or `fewbeam run FILE.toml --out {directory}` "
            "makes one")
    if not directory.exists():
        raise ConfigError(f"{directory}: no such directory; {hint}")
    if not directory.is_dir():
        raise ConfigError(f"{directory}: is a file, not a campaign directory")
    if not (directory / DB_NAME).is_file():
        raise ConfigError(f"{directory}: holds no campaign (no {DB_NAME}); {hint}")


def _differences(stored, current, path: str = "") -> list[str]:
    """Human-readable differences between two JSON-like values."""
    if isinstance(stored, dict) and isinstance(current, dict):
        out = []
        for key in sorted(set(stored) | set(current)):
            here = f"{path}.{key}" if path else str(key)
            if key not in stored:
                out.append(f"{here}: not stored, now {current[key]!r}")
            elif key not in current:
                out.append(f"{here}: stored {stored[key]!r}, now absent")
            else:
                out.extend(_differences(stored[key], current[key], here))
        return out
    if stored != current:
        return [f"{path}: stored {stored!r}, now {current!r}"]
    return []
