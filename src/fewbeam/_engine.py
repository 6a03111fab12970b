"""The per-ping loop compiled: the onboard step and the whole episode, one call each.

A campaign spends its time in the per-ping loop, and in Python every ping of
every episode pays ~30 calls of microseconds of overhead each: more than the
physics.  When `numba` is installed (``pip install "fewbeam[fast]"``):

* :func:`onboard_class` gives the vehicle's software — predict, update,
  decide — as a compiled object whose ``step`` is one call per ping
  (used by :class:`fewbeam.onboard.OnboardSystem`);
* :data:`episode` runs a whole episode of :func:`fewbeam.episode.run_episode`
  — ping, onboard step, detections, vehicle, contact — in one call.

Both call the same kernels as the Python loop (:mod:`fewbeam._kernels`), draw
the same random numbers from the same generators in the same order, and
evaluate the policies with the same arithmetic, so they return the same
episode: the tests run both loops and compare them.  The Python loop in
``episode.py`` remains the reference and the only one that records a history.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from . import _kernels

NEVER, EXPECTED_LOSS, SINGLE_BEAM, ORACLE = range(4)
"""Policy kinds the compiled loop knows."""


def _matvec(rows, vector, out):
    """out[a] = rows[a] · vector (compiled with fastmath: vector lanes; both loops call it)."""
    for a in range(rows.shape[0]):
        acc = 0.0
        for j in range(vector.size):
            acc += rows[a, j] * vector[j]
        out[a] = acc


def _command_level(choice, heading, action_turn, steering_gain, max_turn, n_levels):
    """Quantised yaw-rate level of an action (avoidance.yaw_rate_command + Scenario.yaw_level)."""
    if action_turn[choice] == 0.0:
        error = (heading + math.pi) % (2.0 * math.pi) - math.pi
        command = max(-max_turn, min(max_turn, -steering_gain * error))
    else:
        command = action_turn[choice] * max_turn
    frac = (command + max_turn) / (2.0 * max_turn)
    return int(round(min(max(frac, 0.0), 1.0) * (n_levels - 1)))


class _Onboard:
    """Compiled onboard system: belief, last command, encounter side; see onboard.OnboardSystem.

    ``motion`` = (translation bands, their destination and source sectors
    and ring offsets, rotation block per yaw level, prior·entering per level)
    (see motion.translation_bands); ``measurement`` = the LLR kernel's
    arguments after (intensity, out) (``MeasurementModel.kernel_arguments``);
    ``policy`` = the policy's constants (``onboard.PolicyConstants``).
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
        bands, dst, src, offset, rotation, prior_entering = self.motion
        source = self.belief
        if self.level >= 0:
            factored_predict(bands, dst, src, offset, rotation[self.level], self.belief,
                             prior_entering[self.level], self.scratch, self.predicted)
            source = self.predicted
        log_likelihood_ratio(intensity, self.llr, *self.measurement)
        bayes_update(source, self.llr, self.log_odds_limit, self.scratch, self.belief)

    def decide(self, heading):
        """Action index for the current belief and heading; sets the command's yaw level."""
        c = self.policy
        choice = 0
        if c.kind == EXPECTED_LOSS or c.kind == SINGLE_BEAM:
            error = (heading + math.pi) % (2.0 * math.pi) - math.pi
            k = int(round(error / c.error_step)) + (c.n_errors - 1) // 2
            k = min(max(k, 0), c.n_errors - 1)
            belief = self.belief.ravel()
            p = self.p_actions
            if c.kind == EXPECTED_LOSS:
                matvec(c.q_by_error[k], belief, p)
                risk = self.risk
                for a in range(p.size):
                    reversal = c.reversal_cost if c.signs[a] * self.last_sign < 0.0 else 0.0
                    risk[a] = (c.deviation[k, a] + reversal
                               + c.collision_cost * (p[a] + c.unseen[k, a]))
                for a in range(1, p.size):
                    if risk[a] < risk[choice]:
                        choice = a
                if choice:
                    self.last_sign = c.signs[choice]
                elif p[0] + c.unseen[k, 0] < c.clear_probability:
                    self.last_sign = 0.0
            else:
                matvec(c.u_zone[k:k + 1], belief, p)
                p1 = min(p[0], 1.0 - 1e-12)
                if p1 / (1.0 - p1) > c.threshold:
                    choice = c.turn_action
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


def _episode(onboard, start, length_m, width_m, time_limit_s, interval_s, substeps, surge_m_s,
             surge_bias, surge_noise, yaw_bias, yaw_noise, vehicle_radius, ox, oy, oradius,
             lateral, sag, share, rayleigh, background, amplitude_scale, h_gain_sl, az_origin,
             az_step, absorption_per_m, r0, bin_length, m, sector_lo, sector_hi, cell_length,
             sensor_rng, motion_rng):
    """One episode; returns (outcome code, time, path, closest, interventions, pings, detected).

    The loop of episode.run_episode, step for step (see there).
    """
    pc = onboard.policy
    kind, action_turn, n_levels, max_turn = pc.kind, pc.action_turn, pc.n_levels, pc.max_turn
    needs_sonar = kind == EXPECTED_LOSS or kind == SINGLE_BEAM
    n_beams, n_bins = background.shape
    n_sectors, n_rings = onboard.initial.shape
    n_obstacles = ox.size
    n_actions = action_turn.size
    x, y, heading = start[0], start[1], start[2]
    onboard.reset()
    detected = np.full(n_obstacles, np.nan)
    detect_beyond = (n_rings * cell_length + oradius + 1.0) ** 2
    contact = oradius + vehicle_radius
    closest = math.inf
    path = 0.0
    interventions = 0
    t = 0.0
    pings = 0
    outcome = 3
    dt = interval_s / substeps
    intensity = np.empty((n_beams, n_bins))
    while t < time_limit_s:
        if needs_sonar:
            # 1. the ping, from the true pose (PingSimulator.ping)
            echo = echo_intensity(ox, oy, lateral, sag, share, x, y, heading, h_gain_sl,
                                  az_origin, az_step, absorption_per_m, r0, bin_length, n_bins, m)
            if rayleigh:
                intensity = sensor_rng.standard_exponential((n_beams, n_bins))
                for b in range(n_beams):
                    for k in range(n_bins):
                        intensity[b, k] *= background[b, k] + echo[b, k]
            else:
                re = sensor_rng.standard_normal((n_beams, n_bins))
                im = sensor_rng.standard_normal((n_beams, n_bins))
                for b in range(n_beams):
                    for k in range(n_bins):
                        a = math.sqrt(echo[b, k]) + amplitude_scale[b, k] * re[b, k]
                        c = amplitude_scale[b, k] * im[b, k]
                        intensity[b, k] = a * a + c * c
            # 2.–3. predict and update; the first detection of each obstacle's near side
            onboard.update(intensity)
            belief = onboard.belief
            ch, sh = math.cos(heading), math.sin(heading)
            for i in range(n_obstacles):
                if detected[i] == detected[i]:
                    continue
                dx, dy = ox[i] - x, oy[i] - y
                if dx * dx + dy * dy > detect_beyond[i]:
                    continue                    # out of the grid's range: cannot be detected
                forward, left = dx * ch + dy * sh, dy * ch - dx * sh
                rng_m = math.sqrt(forward * forward + left * left) - oradius[i]
                ring = int(rng_m // cell_length)
                if rng_m < 0.0 or ring >= n_rings:
                    continue
                azimuth = math.atan2(left, forward)
                j = -1
                while j + 1 < n_sectors and sector_lo[j + 1] <= azimuth:
                    j += 1
                if j >= 0 and azimuth < sector_hi[j] and belief[j, ring] > 0.5:
                    detected[i] = rng_m
        pings += 1

        # 4. decide
        if needs_sonar:
            choice = onboard.decide(heading)
        else:
            choice = 0
            if kind == ORACLE and n_obstacles:
                best = -math.inf
                ch, sh = math.cos(heading), math.sin(heading)
                for a in range(n_actions):
                    if action_turn[a] == 0.0:       # steering to the goal: per heading error
                        error = (heading + math.pi) % (2.0 * math.pi) - math.pi
                        k = int(round(error / pc.oracle_step)) + (pc.straight_x.shape[0] - 1) // 2
                        lx, ly = pc.straight_x[k], pc.straight_y[k]
                    else:
                        lx, ly = pc.turns_x[a], pc.turns_y[a]
                    gap = math.inf
                    for p in range(lx.size):
                        px = x + ch * lx[p] - sh * ly[p]
                        py = y + sh * lx[p] + ch * ly[p]
                        for i in range(n_obstacles):
                            d = (math.hypot(px - ox[i], py - oy[i]) - oradius[i]
                                 - pc.oracle_radius)
                            if d < gap:
                                gap = d
                    if a == 0 and gap > pc.safety_margin:
                        break
                    if gap > best:
                        best = gap
                        choice = a
            onboard.command(choice, heading)
        if choice:
            interventions += 1
        command = -max_turn + 2.0 * max_turn * onboard.level / (n_levels - 1)

        # 5. the true vehicle (vehicle.step), and contact at every sub-step
        command = min(max(command, -max_turn), max_turn)
        surge = np.full(substeps, surge_m_s + surge_bias)
        yaw = np.full(substeps, command + yaw_bias)
        if surge_noise > 0.0:
            surge += surge_noise * motion_rng.standard_normal(substeps)
        if yaw_noise > 0.0:
            yaw += yaw_noise * motion_rng.standard_normal(substeps)
        travelled = 0.0
        for s in range(substeps):
            v = max(surge[s], 0.0)
            dh = yaw[s] * dt
            if abs(dh) < 1e-9:
                dist = v * dt
                mid = heading + 0.5 * dh
                x, y = x + dist * math.cos(mid), y + dist * math.sin(mid)
            else:
                radius = v / yaw[s]
                x, y = (x + radius * (math.sin(heading + dh) - math.sin(heading)),
                        y - radius * (math.cos(heading + dh) - math.cos(heading)))
            heading = heading + dh
            travelled += v * dt
            for i in range(n_obstacles):
                dx, dy = x - ox[i], y - oy[i]
                reach = closest + contact[i]
                if reach > 0.0 and dx * dx + dy * dy > reach * reach * (1.0 + 1e-9):
                    continue                    # farther than the closest approach so far
                gap = math.hypot(dx, dy) - contact[i]
                if gap < closest:
                    closest = gap
        path += travelled
        t += interval_s
        if n_obstacles and closest < 0.0:
            outcome = 1
            break
        if x >= length_m:
            outcome = 0
            break
        if not (0.0 <= y <= width_m) or x < 0.0:
            outcome = 2
            break
    return outcome, t, path, closest, interventions, pings, detected


AVAILABLE = _kernels.AVAILABLE
"""Whether the compiled loop exists (numba installed and not disabled)."""

matvec = _kernels._jit(_matvec, fastmath=True)
command_level = _kernels._jit(_command_level)
echo_intensity = _kernels.echo_intensity
factored_predict = _kernels.factored_predict
bayes_update = _kernels.bayes_update
log_likelihood_ratio = _kernels.log_likelihood_ratio
episode = _kernels._jit(_episode, cache=False)   # (takes a jitclass: not cacheable)
