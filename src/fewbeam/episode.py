"""One episode: the loop that steps time, compiled, written once (paper §IV).

At every ping interval:

1. simulate the ping from the *true* pose, obstacles and environment
   (:func:`fewbeam.sonar.ping_into`);
2. predict the belief with the *estimated* motion of the command just
   executed, and update it with the ping (:func:`fewbeam.onboard.update_belief`);
3. note each obstacle's first detection;
4. let the policy's rule decide, and quantise its command
   (:func:`fewbeam.avoidance.command_level`);
5. step the true vehicle with its navigation error
   (:func:`fewbeam.vehicle.advance`) and check for contact at every sub-step.

The episode ends at the goal line, on collision (centre distance < obstacle
radius + vehicle radius), on leaving the area, or at the time limit
(:class:`Outcome`).  :func:`run_episode` is the Python face of the compiled
loop (:func:`loop_source`, cached as :func:`episode_loop` for the built-in
rules); with ``record=True`` the same loop also writes what a figure is drawn
from (pose, belief, ping and action at every ping).
"""

from __future__ import annotations

import functools
import math
import os
import subprocess
import sys
import threading
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import NamedTuple

import numba
import numpy as np

from .avoidance import builtin_rule, command_level, decide, level_yaw_rate, policy_rule
from .jit import (
    FIRST_RUN_PARALLEL_S,
    FIRST_RUN_S,
    Kernel,
    cached_on_disk,
    compilation_notice,
    copy_into,
    inline,
    jit,
)
from .onboard import kernels, new_state, onboard_model, reset_state, update_belief
from .scenario import POLICIES, Scenario
from .sonar import Ping, obstacle_echoes, ping_into, preset
from .vehicle import advance
from .world import Obstacles, Pose, WorldConfig


class Outcome(StrEnum):
    """How an episode ended; every layer (loop, store, report) uses these members."""

    GOAL = "goal"               # reached the far edge of the area
    COLLISION = "collision"     # centre distance below obstacle radius + vehicle radius
    LEFT_AREA = "left_area"     # left the area sideways or backward: a failure too
    TIMEOUT = "timeout"         # still travelling at the time limit

    @property
    def code(self) -> int:
        """The integer the compiled loop returns for this outcome."""
        return list(Outcome).index(self)

    @classmethod
    def from_code(cls, code: int) -> Outcome:
        return _BY_CODE[code]


_BY_CODE = tuple(Outcome)
_GOAL, _COLLISION, _LEFT_AREA, _TIMEOUT = (o.code for o in Outcome)


class History(NamedTuple):
    """What the loop records at every ping when asked (arrays of ``capacity`` pings, else 0)."""

    time_s: np.ndarray          # (n,) time of the ping
    pose: np.ndarray            # (n, 3) true x, y, heading at the ping
    belief: np.ndarray          # (n, n_sectors, n_rings) after the update
    intensity: np.ndarray       # (n, n_beams, n_bins) the ping's received intensity, µPa²
    echo: np.ndarray            # (n, n_beams, n_bins) its mean obstacle echo, µPa²
    action: np.ndarray          # (n,) the action chosen
    positions: np.ndarray       # (n, substeps, 2) true x, y after every sub-step that followed


def new_history(scenario: Scenario, capacity: int) -> History:
    """Empty :class:`History` arrays for up to ``capacity`` pings (0: record nothing)."""
    n_beams, n_bins = scenario.simulator.background.shape
    substeps = scenario.vehicle.substeps_per_ping
    return History(np.zeros(capacity), np.zeros((capacity, 3)),
                   np.zeros((capacity, *scenario.grid.shape)),
                   np.zeros((capacity, n_beams, n_bins)), np.zeros((capacity, n_beams, n_bins)),
                   np.zeros(capacity, dtype=np.int64), np.zeros((capacity, substeps, 2)))


@inline
def _note_detections(detected, belief, x, y, heading, ox, oy, radius, sectors, cell_length_m):
    """Per obstacle not yet detected: the range of its near side if its cell is now p > 0.5."""
    n_sectors, n_rings = belief.shape
    ch, sh = math.cos(heading), math.sin(heading)
    for i in range(ox.size):
        if detected[i] == detected[i]:
            continue                            # already recorded (not NaN)
        dx, dy = ox[i] - x, oy[i] - y
        if dx * dx + dy * dy > (n_rings * cell_length_m + radius[i] + 1.0) ** 2:
            continue                            # out of the grid's range: cannot be detected
        forward, left = dx * ch + dy * sh, dy * ch - dx * sh
        rng_m = math.sqrt(forward * forward + left * left) - radius[i]
        ring = int(rng_m // cell_length_m)
        if rng_m < 0.0 or ring >= n_rings:
            continue
        azimuth = math.atan2(left, forward)
        j = -1
        while j + 1 < n_sectors and sectors[j + 1, 0] <= azimuth:
            j += 1
        if j >= 0 and azimuth < sectors[j, 1] and belief[j, ring] > 0.5:
            detected[i] = rng_m


def loop_source(rule):
    """The episode loop of a policy's compiled ``rule``, as the Python function numba compiles:
    :func:`episode_loop` (the built-in rules, cached) or a policy's own (:func:`loop_for`).

    ``rule`` is bound here rather than passed, so that the cached loop is one compiled
    function: a wrapper around a loop taking the rule cost its own re-optimisation of every
    callee on the first run (~4 s).
    """
    def run_loop(limits, motion, ping, obstacles, model, state, sectors, cell_length_m,
                 needs_sonar, history, sensor_rng, motion_rng, sound, predict, measure, explain):
        """One episode of a policy whose compiled rule is ``rule``; returns (outcome code, time,
        path, closest approach, interventions, pings, first detection range per obstacle).

        ``limits`` (:class:`~fewbeam.scenario.EpisodeLimits`), ``motion``
        (:class:`~fewbeam.vehicle.TrueMotion`), ``ping`` (the true sea's
        :class:`~fewbeam.sonar.PingTables`), ``obstacles``
        (:class:`~fewbeam.sonar.ObstacleEchoes`), ``model`` and ``state`` (the
        onboard step's, :mod:`fewbeam.onboard`; the state is overwritten),
        ``sectors`` (n_sectors, 2) the grid's sector edges, rad.  ``history`` is
        written where it has room (:func:`new_history`).  ``sound``, ``predict``,
        ``measure``, ``explain``: the ping, the predict and the LLR's two halves, called
        through their addresses (:func:`_kernels`; four arguments, not a tuple, which numba
        would type anew each call).
        """
        n_beams, n_bins = ping.background.shape
        # every field the loop reads, read once: not per ping (see onboard.update_belief)
        ox, oy = obstacles.x_m, obstacles.y_m
        n_obstacles = ox.size
        record = history.time_s.size > 0
        belief, predicted, llr, scratch = state.belief, state.predicted, state.llr, state.scratch
        llr_scratch, level = state.llr_scratch, state.level
        memory, p_actions, risk = state.memory, state.p_actions, state.risk
        motion_tables, layout, log_odds_limit = model.motion, model.llr, model.log_odds_limit
        policy, steering = model.policy, model.steering
        reset_state(model, state)
        x, y, heading = limits.start_x_m, limits.start_y_m, limits.start_heading_rad
        detected = np.full(n_obstacles, np.nan)
        contact = obstacles.radius_m + limits.vehicle_radius_m
        closest = math.inf
        path = 0.0
        interventions = 0
        t = 0.0
        pings = 0
        outcome = _TIMEOUT
        intensity = np.zeros((n_beams, n_bins))
        echo = np.zeros((n_beams, n_bins))
        positions = np.zeros((motion.substeps, 2))
        while t < limits.time_limit_s:
            if needs_sonar:
                sound(intensity, echo, ping, obstacles, x, y, heading, sensor_rng)
                update_belief(belief, predicted, llr, scratch, llr_scratch, level[0], motion_tables,
                              layout, log_odds_limit, intensity, predict, measure, explain)
                if n_obstacles:
                    _note_detections(detected, belief, x, y, heading, ox, oy, obstacles.radius_m,
                                     sectors, cell_length_m)
            choice = rule(policy, belief, heading, x, y, obstacles, memory, p_actions, risk)
            level[0] = command_level(steering, choice, heading)
            if choice:
                interventions += 1
            command = level_yaw_rate(level[0], steering.max_turn, steering.n_levels)
            if record:
                history.time_s[pings] = t
                history.pose[pings, 0] = x
                history.pose[pings, 1] = y
                history.pose[pings, 2] = heading
                copy_into(history.belief[pings], belief)
                copy_into(history.intensity[pings], intensity)
                copy_into(history.echo[pings], echo)
                history.action[pings] = choice
            x, y, heading, travelled = advance(positions, x, y, heading, command, motion,
                                                 limits.interval_s, motion_rng)
            if record:
                copy_into(history.positions[pings], positions)
            pings += 1
            for k in range(motion.substeps):
                px, py = positions[k, 0], positions[k, 1]
                for i in range(n_obstacles):
                    dx, dy = px - ox[i], py - oy[i]
                    reach = closest + contact[i]
                    if reach > 0.0 and dx * dx + dy * dy > reach * reach * (1.0 + 1e-9):
                        continue                    # farther than the closest approach so far
                    gap = math.hypot(dx, dy) - contact[i]
                    if gap < closest:
                        closest = gap
            path += travelled
            t += limits.interval_s
            if n_obstacles and closest < 0.0:
                outcome = _COLLISION
                break
            if x >= limits.length_m:
                outcome = _GOAL
                break
            if not (0.0 <= y <= limits.width_m) or x < 0.0:
                outcome = _LEFT_AREA
                break
        return outcome, t, path, closest, interventions, pings, detected
    return run_loop


episode_loop = jit(loop_source(builtin_rule))
"""The episode loop of the built-in rules (:func:`fewbeam.avoidance.decide`), cached on disk."""


@functools.cache
def loop_for(rule):
    """The episode loop of a policy's compiled ``rule``: the cached :func:`episode_loop` for the
    built-in rules, else one compiled for ``rule`` (once per process, not cached on disk)."""
    if rule is decide:
        return episode_loop
    return numba.njit(loop_source(rule))        # (not cached: every rule's loop has one name)


@dataclass
class EpisodeResult:
    """What happened in one episode, and (optionally) how.

    ``first_detection_range_m`` holds, per obstacle, the range at which the
    cell containing its near side was first believed occupied (p > 0.5), NaN
    if never (or if the policy uses no sonar).  ``history`` (``record=True``)
    has, per ping, ``time_s``, ``pose`` (Pose), ``belief`` (array, None
    without sonar), ``ping`` (:class:`~fewbeam.sonar.Ping`, None without
    sonar), ``action`` (name) and ``positions`` ((substeps, 2) after it).
    """

    outcome: Outcome
    time_s: float
    path_length_m: float
    closest_approach_m: float
    interventions: int
    pings: int
    first_detection_range_m: np.ndarray
    history: dict | None = None

    @property
    def collided(self) -> bool:
        return self.outcome is Outcome.COLLISION


def run_episode(scenario: Scenario, policy, obstacles: Obstacles,
                sensor_rng: np.random.Generator, motion_rng: np.random.Generator,
                *, record: bool = False) -> EpisodeResult:
    """Run one episode of ``policy`` in ``scenario`` on the map ``obstacles``.

    ``sensor_rng`` draws the sonar fluctuations, ``motion_rng`` the vehicle's
    navigation noise: separate streams so that the same map and seeds give the
    same episode, and sensor noise does not perturb the motion noise.
    ``record``: keep the history a figure is drawn from (same episode).
    """
    loop, head, model, state, tail, empty, compiled = _inputs(scenario, policy)
    if record:
        capacity = int(math.ceil(scenario.time_limit_s / scenario.sonar.ping_interval_s)) + 1
        history = new_history(scenario, capacity)
    else:
        history = empty
    code, t, path, closest, interventions, pings, detected = loop(
        *head, obstacle_echoes(obstacles), model, state, *tail, history, sensor_rng, motion_rng,
        *compiled)
    return EpisodeResult(Outcome.from_code(code), t, path, closest, interventions, pings,
                         detected, _history(history, pings, policy, scenario.simulator)
                         if record else None)


_INPUTS = weakref.WeakKeyDictionary()
"""Per policy object: its scenario and the loop's inputs (the state included, reused)."""

_INPUTS_LOCK = threading.Lock()


def _inputs(scenario: Scenario, policy) -> tuple:
    """The loop's inputs for ``policy`` in ``scenario``, built on the policy's first episode.

    The onboard state is reused by the policy's next episode (the loop resets
    it): a policy object runs one episode at a time, as its ``decide`` keeps
    an encounter's memory too.  Building them costs ~2 ms for three beams
    (1.9 ms measured, of which 1.5 ms types the kernels' signatures; 0.4 ms
    before them), once per policy object: a campaign's worker builds each of
    its policies once.
    """
    with _INPUTS_LOCK:
        held = _INPUTS.get(policy)
    if held is not None and held[0]() is scenario:
        return held[1]
    sim = scenario.simulator
    model, state = onboard_model(scenario, policy), new_state(scenario, policy)
    inputs = (loop_for(policy_rule(policy)),
              (scenario.limits(), scenario.vehicle.motion(), sim.tables), model, state,
              (np.ascontiguousarray(scenario.grid.sector_edges_rad),
               float(scenario.grid.cell_length_m), bool(policy.needs_sonar)),
              new_history(scenario, 0), _kernels(sim.tables, model, state))
    with _INPUTS_LOCK:
        _INPUTS[policy] = (weakref.ref(scenario), inputs)
    return inputs


def _kernels(tables, model, state) -> tuple[Kernel, Kernel, Kernel, Kernel]:
    """:func:`ping_into` for ``tables``, and :func:`~fewbeam.onboard.update_belief`'s predict
    and the LLR's two halves for ``model`` and ``state`` (:func:`~fewbeam.onboard.kernels`), as
    :class:`~fewbeam.jit.Kernel` objects: each is compiled (or loaded) once and not optimised
    again inside the loop (§8 of docs/model.md)."""
    intensity = np.zeros(tables.background.shape)
    sound = Kernel.of(ping_into, intensity, intensity, tables, obstacle_echoes(Obstacles.none()),
                      0.0, 0.0, 0.0, np.random.default_rng(0))
    return (sound, *kernels(model, state, intensity))


def _history(history: History, pings: int, policy, sim) -> dict:
    """The recorded arrays as per-ping lists, as figures read them."""
    sonar = policy.needs_sonar
    return {"time_s": history.time_s[:pings].tolist(),
            "pose": [Pose(*p) for p in history.pose[:pings].tolist()],
            "belief": [history.belief[k].copy() if sonar else None for k in range(pings)],
            "ping": [Ping(sim.range_m, history.intensity[k].copy(), history.echo[k].copy(),
                          sim.background) if sonar else None for k in range(pings)],
            "action": [policy.actions[a].name for a in history.action[:pings]],
            "positions": [history.positions[k].copy() for k in range(pings)]}


def _warm_up_scenario() -> Scenario:
    return Scenario.build(preset("single"), world=WorldConfig(n_obstacles=0))


def _compile_loop(scenario: Scenario, policy) -> None:
    """Compile (or load) ``policy``'s episode loop and its ping and predict kernels without
    running it: everything but the LLR's two halves, which the loop calls through their
    addresses."""
    loop, head, model, state, tail, empty, compiled = _inputs(scenario, policy)
    rng = np.random.default_rng(0)
    args = (*head, obstacle_echoes(scenario.obstacles(0)), model, state, *tail, empty, rng, rng,
            *compiled)
    loop.compile(tuple(numba.typeof(a) for a in args))
    for kernel in compiled[:-_LLR_HALVES]:
        kernel.__wrapper_address__()


_LLR_HALVES = 2
"""The loop's last kernels (:func:`_kernels`): the LLR's cell stage and its explanation."""


def _compile_llr(half: int) -> None:
    """Compile one half of the warm-up scenario's LLR (0: the cell stage, 1: the explanation)
    into the on-disk cache: what one helper process of :func:`warm_up` does."""
    sc = _warm_up_scenario()
    _inputs(sc, sc.policy("auto"))[-1][half - _LLR_HALVES].__wrapper_address__()


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else \
        (os.cpu_count() or 1)


class _LLRHelper:
    """Two more processes, each compiling one half of the LLR (together more than half of the
    first run's compilation) into the on-disk cache while this one compiles the rest.

    Started by :func:`~fewbeam.jit.compilation_notice` once it sees that the warm-up compiles
    rather than loads the cache, and only with two cores or more and an on-disk cache (without
    one, what they compiled is lost); :meth:`wait` ends them, after which nothing starts them.
    If one fails, this process compiles its half itself.
    """

    def __init__(self):
        self._processes = []
        self._started = False
        self._closed = False
        self._lock = threading.Lock()

    def start(self) -> None:
        with self._lock:
            if (self._closed or self._started or _cores() < 2
                    or not cached_on_disk(episode_loop)):   # (what it compiled would be lost)
                return
            self._started = True
            root = str(Path(__file__).resolve().parents[1])      # where fewbeam is imported from
            env = dict(os.environ, PYTHONPATH=os.pathsep.join(
                [root] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else [])))
            for half in reversed(range(_LLR_HALVES)):          # the longer, the explanation, first
                try:
                    self._processes.append(subprocess.Popen(
                        [sys.executable, "-c", "from fewbeam.episode import _compile_llr; "
                         f"_compile_llr({half})"], stdin=subprocess.DEVNULL,
                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env))
                except OSError:
                    pass

    def wait(self, *, kill: bool = False) -> None:
        """Wait for the helpers to end (``kill``: end them first); none starts after this."""
        with self._lock:
            self._closed = True
            processes = list(self._processes)
        for process in processes:
            if kill:
                process.kill()
            process.wait()


def _other_llr_kinds(scenarios, own) -> list[Kernel]:
    """The halves of the LLR of the ``scenarios``' own policies whose kind (fused or blocked,
    joint or pairwise; :func:`~fewbeam.mapping.llr.llr_kernel`) is not one of ``own``'s (the
    LLR halves of the default one), one per kind."""
    kinds = {(kernel.dispatcher, kernel.signature()) for kernel in own}
    found = []
    for sc in scenarios:
        for kernel in _inputs(sc, sc.policy("auto"))[-1][-_LLR_HALVES:]:
            if (kernel.dispatcher, kernel.signature()) not in kinds:
                kinds.add((kernel.dispatcher, kernel.signature()))
                found.append(kernel)
    return found


def warm_up(also: Sequence[Scenario] = ()) -> None:
    """Compile the episode loop of the built-in rules, or load it from the on-disk cache.

    The first run on a machine compiles (:data:`fewbeam.jit.FIRST_RUN_S`) and
    says so while it does; a campaign calls this before it starts its workers,
    so that they load the cache instead of each compiling it again.  With two
    cores or more, two more processes compile the LLR's two halves meanwhile
    (:class:`_LLRHelper`; :data:`fewbeam.jit.FIRST_RUN_PARALLEL_S`).

    ``also``: scenarios whose sonars may need other kinds of the LLR kernel (a design
    search's layouts); this process compiles those kinds while the helpers compile the
    default one's halves, rather than after them (the blocked kind of a 4-beam layout: 12 s).
    """
    sc = _warm_up_scenario()
    helper = _LLRHelper()
    expected = FIRST_RUN_S if _cores() < 2 else FIRST_RUN_PARALLEL_S
    with compilation_notice(on_compiling=helper.start, expected_s=expected):
        try:
            for name in ("auto", "oracle"):
                _compile_loop(sc, sc.policy(name))
            for kernel in _other_llr_kinds(also, _inputs(sc, sc.policy("auto"))[-1][-_LLR_HALVES:]):
                kernel.__wrapper_address__()
            helper.wait()
        except BaseException:           # (an interrupt while waiting, too) ends the helper
            helper.wait(kill=True)
            raise
        for name in ("auto", "oracle"):
            run_episode(sc, sc.policy(name), sc.obstacles(0), np.random.default_rng(0),
                        np.random.default_rng(1), record=True)


__all__ = ["POLICIES", "EpisodeResult", "History", "Outcome", "episode_loop", "loop_for",
           "loop_source", "new_history", "run_episode", "warm_up"]
