"""The vehicle's own software: one call per ping turns a ping into a yaw-rate command.

The onboard step is what would run on the vehicle's computer — predict the
local map with the yaw rate last commanded (motion model), update it with the
new ping (measurement model, Bayes), choose an action (the policy's compiled
rule) and record the command that executes it.  It knows only what the
vehicle knows: the ping, its own heading estimate and, where its navigation
gives one, its position in the area (the expected-loss rule keeps the
vehicle inside it); for the oracle baseline, the truth it is handed.

It is written once, as the compiled :func:`onboard_update` and
:func:`onboard_decide`, on an :class:`OnboardModel` (constant for a scenario
and a policy) and an :class:`OnboardState` (the belief and the memory of one
vehicle).  The episode loop (:mod:`fewbeam.episode`) calls them every ping;
:class:`OnboardSystem` is a thin Python face over the same two functions.

>>> from fewbeam.scenario import Scenario
>>> from fewbeam.sonar import preset
>>> sc = Scenario.build(preset("three"))
>>> onboard = OnboardSystem(sc, sc.policy("auto"))
>>> ping = sc.simulator.ping(sc.world.start, sc.obstacles(0), np.random.default_rng(0))
>>> onboard.step(ping.intensity, 0.0)        # nothing near yet: straight on
0
>>> onboard.belief.shape == sc.grid.shape
True
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numba
import numba.experimental
import numpy as np

from .avoidance import (
    Policy,
    PolicyConstants,
    Steering,
    command_level,
    decide,
    policy_rule,
)
from .jit import Kernel, copy_into, inline, jit
from .mapping.coverage import coverage, coverage_tables
from .mapping.llr import LLRLayout, LLRScratch, llr_into, llr_kernels
from .mapping.motion import MotionTables, predict_level_into
from .mapping.update import LOG_ODDS_LIMIT, bayes_update_into
from .scenario import Scenario
from .sonar import ObstacleEchoes, obstacle_echoes
from .world import Obstacles


class OnboardModel(NamedTuple):
    """What the onboard step knows that does not change during an episode."""

    motion: MotionTables        # the motion model of every commanded yaw-rate level
    llr: LLRLayout              # the measurement model, laid out for the compiled LLR
    log_odds_limit: float       # |log-odds| of a cell is clamped here
    policy: PolicyConstants     # the rule's constants
    steering: Steering          # how an action becomes a quantised yaw-rate command
    initial: np.ndarray         # (n_sectors, n_rings) the belief at launch


class OnboardState(NamedTuple):
    """One vehicle's evolving state and working arrays (:func:`new_state`)."""

    belief: np.ndarray          # (n_sectors, n_rings) occupancy probability
    predicted: np.ndarray       # scratch: the predicted belief
    llr: np.ndarray             # scratch: the ping's log-likelihood ratios
    scratch: np.ndarray         # scratch of the belief's shape
    llr_scratch: LLRScratch
    p_actions: np.ndarray       # (A,) scratch
    risk: np.ndarray            # (A,) the last decision's per-action figures
    memory: np.ndarray          # (1,) the policy's memory: the side of the current encounter
    level: np.ndarray           # (1,) int: the yaw-rate level last commanded, −1 before any


def onboard_model(scenario: Scenario, policy: Policy) -> OnboardModel:
    """The onboard step's constants for ``policy`` in ``scenario`` (layouts shared, built once)."""
    layout, _ = scenario.measurement.layout()
    initial = np.ascontiguousarray(scenario.initial_belief(), dtype=float)
    return OnboardModel(scenario.motion_tables(), layout, float(LOG_ODDS_LIMIT),
                        policy.constants(), scenario.steering(policy), initial)


def new_state(scenario: Scenario, policy: Policy) -> OnboardState:
    """A fresh :class:`OnboardState` (the initial belief, no command yet), arrays of its own."""
    _, llr_scratch = scenario.measurement.layout()
    initial = np.ascontiguousarray(scenario.initial_belief(), dtype=float)
    n_actions = len(policy.actions)
    return OnboardState(initial.copy(), initial.copy(), np.zeros_like(initial),
                        np.zeros_like(initial), llr_scratch, np.zeros(n_actions),
                        np.zeros(n_actions), np.zeros(1), np.full(1, -1, dtype=np.int64))


@jit
def reset_state(model, state):
    """Back to the initial belief, no command executed, no encounter remembered."""
    copy_into(state.belief, model.initial)
    state.level[0] = -1
    state.memory[0] = 0.0


def kernels(model: OnboardModel, state: OnboardState, intensity: np.ndarray
            ) -> tuple[Kernel, Kernel, Kernel]:
    """:func:`predict_level_into` and the two halves of :func:`llr_into`
    (:func:`~fewbeam.mapping.llr.llr_kernels`) for the types of ``model``, ``state`` and a
    ping's ``intensity``, as :class:`~fewbeam.jit.Kernel` objects: what the episode loop gives
    :func:`update_belief`, so that compiling the loop does not optimise them again."""
    return (Kernel.of(predict_level_into, state.predicted, model.motion, 0, state.belief,
                      state.scratch),
            *llr_kernels(state.llr, intensity, state.belief, model.llr, state.llr_scratch))


@inline
def llr_whole(out, intensity, belief, layout, scratch, explain):
    """:func:`llr_into`, called as :func:`update_belief` calls the cell stage of
    :func:`kernels` (``explain`` is not used: ``llr_into`` explains the ping itself)."""
    llr_into(out, intensity, belief, layout, scratch)


@inline
def update_belief(belief, predicted, llr, scratch, llr_scratch, level, motion, layout,
                  log_odds_limit, intensity, predict, measure, explain):
    """Predict ``belief`` with yaw-rate level ``level`` (none if < 0), then the Bayes update
    with one ping's ``intensity`` (n_beams, n_bins), µPa²; the other arrays are scratch.
    ``predict``, ``measure`` and ``explain`` are :func:`predict_level_into`,
    :func:`llr_whole` and None, or the :class:`~fewbeam.jit.Kernel` objects of
    :func:`kernels` (the predict and the LLR's two halves).  Inlined as numba IR (a few
    lines), so that a caller that passes the functions themselves calls them directly: passed
    through a compiled call, a function is a run-time global, and its caller cannot be cached.

    Takes the pieces of a model and a state rather than the named tuples: the
    episode loop reads them out once per episode, because reading a tuple of
    arrays out of another inside the loop costs reference counts every ping
    (~0.4 µs per ping, as much as a decision).
    """
    source = belief
    if level >= 0:
        predict(predicted, motion, level, belief, scratch)
        source = predicted
    measure(llr, intensity, source, layout, llr_scratch, explain)
    bayes_update_into(belief, source, llr, log_odds_limit, scratch)


@inline
def update_state_with(model, state, intensity, predict, measure, explain):
    """:func:`update_belief` of ``state`` with ``model``, one ping's ``intensity`` and the
    predict and LLR ``predict``, ``measure``, ``explain`` (the functions, or their
    :func:`kernels`)."""
    update_belief(state.belief, state.predicted, state.llr, state.scratch, state.llr_scratch,
                  state.level[0], model.motion, model.llr, model.log_odds_limit, intensity,
                  predict, measure, explain)


@inline
def update_state(model, state, intensity):
    """:func:`update_belief` of ``state`` with ``model`` and one ping's ``intensity``."""
    update_state_with(model, state, intensity, predict_level_into, llr_whole, None)


@jit
def onboard_update(model, state, intensity):
    """:func:`update_state`, called from Python or from other compiled code."""
    update_state(model, state, intensity)


@inline
def decide_with(rule, model, state, heading, x, y, obstacles):
    """The action ``rule`` chooses for the current belief and heading; records its yaw level.

    ``x``, ``y`` are the vehicle's position in the area (the expected-loss rule
    weighs leaving it; NaN: unknown) and ``obstacles``
    (:class:`~fewbeam.sonar.ObstacleEchoes`) the truth, read only by the oracle.
    """
    choice = rule(model.policy, state.belief, heading, x, y, obstacles, state.memory,
                  state.p_actions, state.risk)
    state.level[0] = command_level(model.steering, choice, heading)
    return choice


@jit
def onboard_decide(model, state, heading, x, y, obstacles):
    """:func:`decide_with` the built-in rules (:func:`fewbeam.avoidance.decide`)."""
    return decide_with(decide, model, state, heading, x, y, obstacles)


class _Compiled:
    """The onboard step as one compiled object, so that a call from Python unboxes one
    object (~2 µs) rather than the ~50 arrays of a model and a state (~9 µs).  It holds the
    predict and the LLR's two halves as :func:`kernels` (called through their addresses,
    unboxed once, when it is built): called directly, they were optimised again inside its
    methods, 47–54 s of every process's first step (5.8–6.0 s since; the step itself the
    same, 2026-12-24)."""

    def __init__(self, model, state, nowhere, predict, measure, explain):
        self.model = model
        self.state = state
        self.nowhere = nowhere
        self.predict = predict
        self.measure = measure
        self.explain = explain

    def reset(self):
        reset_state(self.model, self.state)

    def update(self, intensity):
        update_state_with(self.model, self.state, intensity, self.predict, self.measure,
                          self.explain)

    def decide(self, heading, x, y):
        return decide_with(decide, self.model, self.state, heading, x, y, self.nowhere)

    def step(self, intensity, heading, x, y):
        update_state_with(self.model, self.state, intensity, self.predict, self.measure,
                          self.explain)
        return decide_with(decide, self.model, self.state, heading, x, y, self.nowhere)


class _CustomRule:
    """The onboard step of a policy with a rule of its own (compiled once per process)."""

    def __init__(self, model, state, nowhere, rule):
        self.model, self.state, self.nowhere = model, state, nowhere
        self.decide_now = custom_decide(rule)

    def reset(self):
        reset_state(self.model, self.state)

    def update(self, intensity):
        onboard_update(self.model, self.state, intensity)

    def decide(self, heading, x, y):
        return self.decide_now(self.model, self.state, heading, x, y, self.nowhere)

    def step(self, intensity, heading, x, y):
        onboard_update(self.model, self.state, intensity)
        return self.decide_now(self.model, self.state, heading, x, y, self.nowhere)


@functools.cache
def custom_decide(rule):
    """:func:`onboard_decide` for a policy's own ``rule`` (compiled, not cached on disk)."""
    def decide_now(model, state, heading, x, y, obstacles):
        return decide_with(rule, model, state, heading, x, y, obstacles)
    return numba.njit(decide_now)


@functools.cache
def _compiled_class(model_type, state_type, nowhere_type, predict_type, measure_type,
                    explain_type):
    return numba.experimental.jitclass([("model", model_type), ("state", state_type),
                                        ("nowhere", nowhere_type), ("predict", predict_type),
                                        ("measure", measure_type),
                                        ("explain", explain_type)])(_Compiled)


class OnboardSystem:
    """Predict, update and decide, once per ping, for one scenario and one sonar policy.

    Parameters
    ----------
    scenario : the :class:`~fewbeam.scenario.Scenario` (grid, models, tables).
    policy : a policy of that scenario that uses the sonar
        (``scenario.policy("auto")``, ``"expected-loss"``, ``"single-beam-reaction"``).

    Its ``step`` is one compiled call: :func:`onboard_update` then
    :func:`onboard_decide`, the functions the episode loop calls.  The first
    system of a process compiles its object (~6 s); the functions themselves
    come from the on-disk cache.
    """

    def __init__(self, scenario: Scenario, policy: Policy):
        if not policy.needs_sonar:
            raise ValueError(f"policy {policy.name!r} uses no sonar: it has no onboard step")
        self.scenario = scenario
        self.policy = policy
        model, state = onboard_model(scenario, policy), new_state(scenario, policy)
        nowhere = obstacle_echoes(Obstacles.none())
        rule = policy_rule(policy)
        self._shape = scenario.simulator.background.shape
        if rule is decide:
            compiled = kernels(model, state, np.zeros(self._shape))
            cls = _compiled_class(numba.typeof(model), numba.typeof(state), numba.typeof(nowhere),
                                  *(numba.typeof(k) for k in compiled))
            self._system = cls(model, state, nowhere, *compiled)
        else:
            self._system = _CustomRule(model, state, nowhere, rule)
        self._state = state
        self._tables = coverage_tables(scenario.grid, scenario.measurement.obstacle_radius_m)

    def reset(self) -> None:
        """Back to the initial belief, with no command executed yet."""
        self._system.reset()

    @property
    def belief(self) -> np.ndarray:
        """Occupancy probability per cell, shape (n_sectors, n_rings) (the live array): the
        filtered evidence of each cell's own echoes, which the decision reads."""
        return self._state.belief

    def coverage(self) -> np.ndarray:
        """P(part of an obstacle covers the cell), shape (n_sectors, n_rings), a new array:
        the belief with the bodies behind believed faces and across sector edges
        (:mod:`fewbeam.mapping.coverage`)."""
        return coverage(self._state.belief, *self._tables)

    @property
    def yaw_rate_command_rad_s(self) -> float | None:
        """The yaw rate commanded by the last step (quantised), rad/s; None before the first."""
        level = int(self._state.level[0])
        if level < 0:
            return None
        return self.scenario.level_yaw_rate(level)

    def step(self, intensity: np.ndarray, heading_rad: float, x_m: float = math.nan,
             y_m: float = math.nan) -> int:
        """One ping: :meth:`update`, then :meth:`decide`; returns the chosen action's index.

        ``intensity`` is the ping's received intensity per beam and bin,
        shape (n_beams, n_bins), µPa²; ``heading_rad`` the vehicle's heading
        estimate (the goal is along +x); ``x_m``, ``y_m`` its position in the
        area as its navigation estimates it (NaN: unknown, and the expected-loss
        rule then does not weigh leaving the area).
        """
        return self._system.step(self._ping(intensity), float(heading_rad), float(x_m),
                                 float(y_m))

    def update(self, intensity: np.ndarray) -> None:
        """Predict the map with the last command (if any), then the Bayes update with a ping."""
        self._system.update(self._ping(intensity))

    def _ping(self, intensity) -> np.ndarray:
        """``intensity`` as the compiled step takes it: float64, C-contiguous, writeable (a
        copy where it is not), of this sonar's shape (ValueError if not)."""
        ping = np.require(intensity, dtype=float, requirements=("C", "W"))
        if ping.shape != self._shape:
            raise ValueError(f"a ping's intensity has shape {ping.shape}; this sonar's pings "
                             f"are {self._shape} (beams, range bins)")
        return ping

    def decide(self, heading_rad: float, x_m: float = math.nan, y_m: float = math.nan) -> int:
        """Choose an action for the current map, heading and position (see :meth:`step`) and
        record its yaw-rate command."""
        return self._system.decide(float(heading_rad), float(x_m), float(y_m))


__all__ = ["ObstacleEchoes", "OnboardModel", "OnboardState", "OnboardSystem", "kernels",
           "new_state", "onboard_decide", "onboard_model", "onboard_update", "reset_state"]
