"""The vehicle's own software: one call per ping turns a ping into a yaw-rate command.

:class:`OnboardSystem` is what would run on the vehicle's computer — predict
the local map with the yaw rate last commanded (motion model), update it with
the new ping (measurement model, Bayes), choose an action (the policy) and
record the command that executes it — for one :class:`~fewbeam.episode.Scenario`
and one sonar policy.  It knows only what the vehicle knows: the ping and its
own heading estimate.

With numba installed the step is one compiled call (:mod:`fewbeam._engine`);
otherwise it runs the pure-NumPy functions.  Both give the same decisions.

>>> from fewbeam.episode import Scenario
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

import numpy as np

from . import _engine
from ._kernels import PolicyConstants
from .avoidance import (
    HEADING_ERROR_STEP_RAD,
    ExpectedLossPolicy,
    NeverAvoidPolicy,
    OraclePolicy,
    Policy,
    SingleBeamReactionPolicy,
    yaw_rate_command,
)
from .mapping import bayes_update
from .mapping.update import LOG_ODDS_LIMIT
from .world import Pose


class OnboardSystem:
    """Predict, update and decide, once per ping, for one scenario and one sonar policy.

    Parameters
    ----------
    scenario : the :class:`~fewbeam.episode.Scenario` (grid, models, tables).
    policy : a policy of that scenario that uses the sonar
        (``scenario.policy("auto")``, ``"expected-loss"``, ``"single-beam-reaction"``).
    compiled : use the compiled step (needs numba); None: when available.
    """

    def __init__(self, scenario, policy: Policy, *, compiled: bool | None = None):
        if not policy.needs_sonar:
            raise ValueError(f"policy {policy.name!r} uses no sonar: it has no onboard step")
        if compiled is None:
            compiled = _engine.AVAILABLE
        if compiled and not _engine.AVAILABLE:
            raise RuntimeError("the compiled onboard step needs numba: "
                               "pip install \"fewbeam[fast]\"")
        self.scenario = scenario
        self.policy = policy
        self.compiled = bool(compiled)
        self._system = compiled_onboard(scenario, policy) if compiled else None   # its own state
        self.reset()

    def reset(self) -> None:
        """Back to the initial belief, with no command executed yet."""
        if self._system is not None:
            self._system.reset()
        else:
            self._belief = self.scenario.initial_belief()
            self._level = None
            self.policy.reset()

    @property
    def belief(self) -> np.ndarray:
        """Occupancy probability per cell, shape (n_sectors, n_rings) (a view when compiled)."""
        return self._system.belief if self._system is not None else self._belief

    @property
    def yaw_rate_command_rad_s(self) -> float | None:
        """The yaw rate commanded by the last step (quantised), rad/s; None before the first."""
        level = self._system.level if self._system is not None else self._level
        if level is None or level < 0:
            return None
        return self.scenario.level_yaw_rate(level)

    def step(self, intensity: np.ndarray, heading_rad: float) -> int:
        """One ping: :meth:`update`, then :meth:`decide`; returns the chosen action's index.

        ``intensity`` is the ping's received intensity per beam and bin,
        shape (n_beams, n_bins), µPa²; ``heading_rad`` the vehicle's heading
        estimate (the goal is along +x).
        """
        if self._system is not None:
            return self._system.step(np.ascontiguousarray(intensity, dtype=float),
                                     float(heading_rad))
        self.update(intensity)
        return self.decide(heading_rad)

    def update(self, intensity: np.ndarray) -> None:
        """Predict the map with the last command (if any), then the Bayes update with a ping."""
        if self._system is not None:
            self._system.update(np.ascontiguousarray(intensity, dtype=float))
            return
        sc = self.scenario
        belief = self._belief
        if self._level is not None:
            belief = sc.operator(self._level).predict(belief)
        self._belief = bayes_update(belief, sc.measurement.llr_from_intensity(intensity))

    def decide(self, heading_rad: float) -> int:
        """Choose an action for the current map and heading and record its yaw-rate command."""
        if self._system is not None:
            return self._system.decide(float(heading_rad))
        sc = self.scenario
        pose = Pose(0.0, 0.0, float(heading_rad))
        decision = self.policy.decide(belief=self._belief, pose=pose, obstacles=None)
        command = yaw_rate_command(self.policy.actions[decision.action], heading_rad,
                                   sc.avoidance, sc.vehicle.max_turn_rate_rad_s)
        self._level = sc.yaw_level(command)
        return decision.action


COMPILED_POLICIES = (NeverAvoidPolicy, ExpectedLossPolicy, SingleBeamReactionPolicy, OraclePolicy)
"""Policy classes the compiled loop implements (exactly these classes, not subclasses)."""


def compiled_onboard(scenario, policy: Policy):
    """A new compiled onboard object (own belief, command and scratch) for (scenario, policy).

    The constant arguments are built once per (scenario, policy object) and
    shared; the state is not.
    """
    motion, measurement, constants, initial = _onboard_inputs(scenario, policy)
    cls = _engine.onboard_class(motion, measurement, constants, initial)
    return cls(motion, measurement, constants, initial, float(LOG_ODDS_LIMIT))


def loop_state(scenario, policy: Policy) -> tuple:
    """The compiled episode loop's onboard state for (scenario, policy), see ``_kernels._episode``.

    A tuple rather than the compiled object of :func:`compiled_onboard`, so
    that the loop can be cached on disk; constants shared, state its own.
    """
    motion, measurement, constants, initial = _onboard_inputs(scenario, policy)
    n_actions = constants.action_turn.size
    return (motion, measurement, constants, initial, initial.copy(), initial.copy(),
            np.zeros_like(initial), np.zeros_like(initial), np.zeros(n_actions),
            np.zeros(n_actions), float(LOG_ODDS_LIMIT))


def _onboard_inputs(scenario, policy: Policy) -> tuple:
    """(motion, measurement arguments with their own scratch, policy constants, initial)."""
    motion, constants = _constants(scenario, policy)
    measurement = scenario.measurement.kernel_arguments()
    initial = np.ascontiguousarray(scenario.initial_belief(), dtype=float)
    return motion, measurement, constants, initial


def _constants(scenario, policy: Policy) -> tuple:
    """(motion, PolicyConstants): the motion model once per scenario, the policy's
    constants for as long as the policy object lives."""
    if not scenario._motion:
        scenario._motion.append(_motion_arguments(scenario))
    constants = scenario._constants.get(policy)
    if constants is None:
        constants = scenario._constants[policy] = policy_constants(scenario, policy)
    return scenario._motion[0], constants


def _motion_arguments(scenario) -> tuple:
    """The motion model of every yaw level: the banded translation and a rotation per level."""
    from .episode import YAW_LEVELS
    operators = [scenario.operator(level) for level in range(YAW_LEVELS)]
    bands = operators[0]._bands             # the translation is the same for every level
    return (*bands, np.stack([op.factors[0] for op in operators]),
            np.stack([op._prior_entering.reshape(op.shape) for op in operators]))


def policy_constants(scenario, policy: Policy) -> PolicyConstants:
    """A policy's constants as the compiled loop's :class:`PolicyConstants`."""
    from .episode import YAW_LEVELS
    kind = {NeverAvoidPolicy: _engine.NEVER, ExpectedLossPolicy: _engine.EXPECTED_LOSS,
            SingleBeamReactionPolicy: _engine.SINGLE_BEAM, OraclePolicy: _engine.ORACLE}.get(
                type(policy))
    if kind is None:
        raise TypeError(f"the compiled loop does not know {type(policy).__name__}; "
                        "run it with compiled=False")
    n_actions = len(policy.actions)
    one = np.zeros((1, 1))
    q = np.zeros((1, n_actions, 1))
    deviation = unseen = np.zeros((1, n_actions))
    signs = np.zeros(n_actions)
    u_zone, threshold, turn_action, n_errors = one, 0.0, 0, 1
    c1 = reversal = clear = 0.0
    straight_x = straight_y = turns_x = turns_y = one
    margin, radius, step = 0.0, 0.0, 1.0
    if kind == _engine.EXPECTED_LOSS:
        cfg = policy.config
        q = policy._q_by_error
        deviation = np.array(policy._deviation_by_error, dtype=float)
        unseen = np.array(policy._unseen_by_error, dtype=float)
        signs = np.array(policy._sign_list, dtype=float)
        c1, reversal, clear = cfg.collision_cost, cfg.reversal_cost, cfg.clear_probability
        n_errors = policy.table.errors_rad.size
    elif kind == _engine.SINGLE_BEAM:
        u_zone = policy._u
        threshold, turn_action = policy.config.reaction_threshold, policy._turn
        n_errors = policy.table.errors_rad.size
    elif kind == _engine.ORACLE:
        straight_x, straight_y = policy._straight
        turns_x = np.zeros((n_actions, straight_x.shape[1]))
        turns_y = np.zeros_like(turns_x)
        for i, (tx, ty) in policy._turns.items():
            turns_x[i], turns_y[i] = tx, ty
        margin, radius = policy.config.safety_margin_m, policy.vehicle_radius_m
        step = OraclePolicy._ERROR_STEP_RAD
    c = np.ascontiguousarray
    return PolicyConstants(
        int(kind), np.array([a.turn for a in policy.actions], dtype=float),
        float(scenario.avoidance.steering_gain_per_s), YAW_LEVELS,
        float(scenario.vehicle.max_turn_rate_rad_s), HEADING_ERROR_STEP_RAD, int(n_errors),
        c(q, dtype=float), c(deviation, dtype=float), c(unseen, dtype=float), signs, float(c1),
        float(reversal), float(clear), c(u_zone, dtype=float), float(threshold),
        int(turn_action), c(straight_x, dtype=float), c(straight_y, dtype=float),
        c(turns_x, dtype=float), c(turns_y, dtype=float), float(margin), float(radius),
        float(step))
