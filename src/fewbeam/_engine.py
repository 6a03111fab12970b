"""The per-ping loop compiled: the onboard step and the whole episode, one call each.

A campaign spends its time in the per-ping loop, and in Python every ping of
every episode pays ~30 calls of microseconds of overhead each: more than the
physics.  When `numba` is installed (``pip install "fewbeam[fast]"``):

* :func:`onboard_class` gives the vehicle's software — predict, update,
  decide — as a compiled object whose ``step`` is one call per ping
  (used by :class:`fewbeam.onboard.OnboardSystem`); a jitclass, because a
  call from Python with one object costs ~2 µs where a tuple of the ~50
  arrays would cost ~9 µs, compiled once per process;
* :data:`episode` runs a whole episode of :func:`fewbeam.episode.run_episode`
  — ping, onboard step, detections, vehicle, contact — in one call, on a
  tuple of the same arrays (``onboard.loop_state``), so that numba caches it
  on disk with the kernels.

Both run the same compiled functions (:mod:`fewbeam._kernels`:
``onboard_update``, ``onboard_decide``, ``command_level``), draw the same
random numbers from the same generators in the same order as the Python loop,
and evaluate the policies with the same arithmetic, so they return the same
episode: the tests run both loops and compare them.  The Python loop in
``episode.py`` remains the reference and the only one that records a history.
"""

from __future__ import annotations

import functools

import numpy as np

from . import _kernels
from ._kernels import EXPECTED_LOSS, NEVER, ORACLE, SINGLE_BEAM  # noqa: F401  (policy kinds)


class _Onboard:
    """Compiled onboard system: belief, last command, encounter side; see onboard.OnboardSystem.

    ``motion`` = (translation bands, their destination and source sectors
    and ring offsets, rotation block per yaw level, prior·entering per level)
    (see motion.translation_bands); ``measurement`` = the LLR kernel's
    arguments after (intensity, out) (``MeasurementModel.kernel_arguments``);
    ``policy`` = the policy's constants (``onboard.PolicyConstants``).  The
    methods call the cached functions the episode loop calls
    (``_kernels.onboard_update``, ``onboard_decide``, ``command_level``).
    """

    def __init__(self, motion, measurement, policy, initial, log_odds_limit):
        self.motion = motion
        self.measurement = measurement
        self.policy = policy
        self.initial = initial
        self.log_odds_limit = log_odds_limit
        self.belief = initial.copy()
        self.predicted = initial.copy()
        self.llr = np.zeros_like(initial)
        self.scratch = np.zeros_like(initial)
        n_actions = policy.action_turn.size
        self.p_actions = np.zeros(n_actions)
        self.risk = np.zeros(n_actions)
        self.level = -1
        self.last_sign = 0.0

    def reset(self):
        self.belief[:] = self.initial
        self.level = -1
        self.last_sign = 0.0

    def update(self, intensity):
        """Predict with the last command (if any), then the Bayes update with one ping."""
        onboard_update(self.motion, self.measurement, self.level, self.belief, self.predicted,
                       self.llr, self.scratch, self.log_odds_limit, intensity)

    def decide(self, heading):
        """Action index for the current belief and heading; sets the command's yaw level."""
        choice, self.last_sign = onboard_decide(self.policy, self.belief, self.p_actions,
                                                self.risk, self.last_sign, heading)
        self.command(choice, heading)
        return choice

    def command(self, choice, heading):
        """Record the yaw level that executes ``choice`` (the next predict uses it)."""
        c = self.policy
        self.level = command_level(choice, heading, c.action_turn, c.steering_gain, c.max_turn,
                                   c.n_levels)
        return self.level

    def step(self, intensity, heading):
        self.update(intensity)
        return self.decide(heading)


@functools.cache
def _compiled_class(motion_type, measurement_type, policy_type, belief_type):
    from numba import float64, int64
    from numba.experimental import jitclass
    vector = float64[::1]
    spec = [("motion", motion_type), ("measurement", measurement_type), ("policy", policy_type),
            ("initial", belief_type), ("belief", belief_type), ("predicted", belief_type),
            ("llr", belief_type), ("scratch", belief_type), ("log_odds_limit", float64),
            ("p_actions", vector),
            ("risk", vector), ("level", int64), ("last_sign", float64)]
    return jitclass(spec)(_Onboard)


def onboard_class(motion, measurement, policy, initial):
    """The compiled onboard class for these argument types (compiled once per types)."""
    typeof = _kernels.numba.typeof
    return _compiled_class(typeof(motion), typeof(measurement), typeof(policy), typeof(initial))


AVAILABLE = _kernels.AVAILABLE
"""Whether the compiled loop exists (numba installed and not disabled)."""

matvec = _kernels.matvec
command_level = _kernels.command_level
onboard_update = _kernels.onboard_update
onboard_decide = _kernels.onboard_decide
log_likelihood_ratio = _kernels.log_likelihood_ratio
episode = _kernels.episode
"""One episode in one call (cached on disk): ``episode(state, start, …)``, see
``_kernels._episode`` and ``fewbeam.episode._run_compiled``."""
