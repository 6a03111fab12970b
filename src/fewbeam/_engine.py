"""The episode loop of :func:`fewbeam.episode.run_episode`, compiled as one function.

A campaign spends its time in the per-ping loop, and in Python every ping of
every episode pays ~30 calls of microseconds of overhead each: more than the
physics.  When `numba` is installed (``pip install "fewbeam[fast]"``) the
whole episode — ping, predict, measurement, Bayes, detections, decision,
vehicle, contact — runs here in one compiled call per episode.  It calls the
same kernels as the Python loop (:mod:`fewbeam._kernels`), draws the same
random numbers from the same generators in the same order, and evaluates the
policies with the same arithmetic, so it returns the same episode: the tests
run both loops and compare them.  The Python loop in ``episode.py`` remains
the reference and the only path that records a history.

Every policy of :mod:`fewbeam.avoidance` is supported: its constant tables are
packed once per (scenario, policy) by :func:`pack` into plain arrays.
"""

from __future__ import annotations

import math

import numpy as np

from . import _kernels

NEVER, EXPECTED_LOSS, SINGLE_BEAM, ORACLE = range(4)
"""Policy kinds the compiled loop knows."""

_OUTCOMES = ("goal", "collision", "left_area", "timeout")
"""Index = the outcome code the compiled loop returns (as episode.OUTCOMES)."""


def _matvec(rows, vector, out):
    """out[a] = rows[a] · vector, summed in index order (both loops use this)."""
    for a in range(rows.shape[0]):
        acc = 0.0
        for j in range(vector.size):
            acc += rows[a, j] * vector[j]
        out[a] = acc


def _episode(
        # world and vehicle
        start, length_m, width_m, time_limit_s, interval_s, substeps, surge_m_s,
        surge_bias, surge_noise, yaw_bias, yaw_noise, max_turn, vehicle_radius,
        # obstacles
        ox, oy, oradius, lateral, sag, share,
        # simulator
        needs_sonar, rayleigh, background, amplitude_scale, h_gain_sl, az_origin, az_step,
        absorption_per_m, r0, bin_length, m,
        # grid, motion and measurement
        initial_belief, sector_lo, sector_hi, cell_length, op_data, op_indices, op_indptr,
        op_prior_entering, inv_background_flat, g, const, gather, n_p, n_u, log_q, informative,
        n_window_others, log_pi, llr_limit, log_odds_limit,
        # policy
        kind, action_turn, steering_gain, n_levels, error_step, n_errors, q_by_error, deviation,
        unseen, signs, collision_cost, reversal_cost, clear_probability, u_zone, threshold,
        turn_action, straight_x, straight_y, turns_x, turns_y, safety_margin, oracle_step,
        # random streams
        sensor_rng, motion_rng):
    """One episode; returns (outcome code, time, path, closest, interventions, pings, detected)."""
    n_beams, n_bins = background.shape
    n_sectors, n_rings = initial_belief.shape
    n_obstacles = ox.size
    n_actions = action_turn.size
    x, y, heading = start[0], start[1], start[2]
    belief = initial_belief.copy().ravel()
    detected = np.full(n_obstacles, np.nan)
    contact = oradius + vehicle_radius
    closest = math.inf
    path = 0.0
    interventions = 0
    level = -1
    last_sign = 0.0
    p_actions = np.empty(n_actions)
    risk = np.empty(n_actions)
    t = 0.0
    pings = 0
    outcome = 3
    dt = interval_s / substeps
    while t < time_limit_s:
        if needs_sonar:
            # 1. the ping, from the true pose
            echo = _kernels.echo_intensity(ox, oy, lateral, sag, share, x, y, heading, h_gain_sl,
                                           az_origin, az_step, absorption_per_m, r0, bin_length,
                                           n_bins, m)
            if rayleigh:
                intensity = sensor_rng.standard_exponential((n_beams, n_bins))
                for b in range(n_beams):
                    for k in range(n_bins):
                        intensity[b, k] *= background[b, k] + echo[b, k]
            else:
                re = sensor_rng.standard_normal((n_beams, n_bins))
                im = sensor_rng.standard_normal((n_beams, n_bins))
                intensity = np.empty((n_beams, n_bins))
                for b in range(n_beams):
                    for k in range(n_bins):
                        a = math.sqrt(echo[b, k]) + amplitude_scale[b, k] * re[b, k]
                        c = amplitude_scale[b, k] * im[b, k]
                        intensity[b, k] = a * a + c * c
            # 2. predict with the command just executed, 3. update
            if level >= 0:
                belief = _kernels.csr_predict(op_data, op_indices, op_indptr[level], belief,
                                              op_prior_entering[level])
            llr = _kernels.log_likelihood_ratio(
                intensity.ravel(), inv_background_flat, g, const, gather, n_sectors, n_p, n_u,
                log_q, informative, n_window_others, log_pi, llr_limit)
            belief = _kernels.bayes_update(belief.reshape(n_sectors, n_rings), llr,
                                           log_odds_limit).ravel()
            # first detection of each obstacle's near side (as episode._note_detections)
            ch, sh = math.cos(heading), math.sin(heading)
            for i in range(n_obstacles):
                if detected[i] == detected[i]:
                    continue
                dx, dy = ox[i] - x, oy[i] - y
                forward, left = dx * ch + dy * sh, dy * ch - dx * sh
                rng_m = math.hypot(forward, left) - oradius[i]
                ring = int(rng_m // cell_length)
                if rng_m < 0.0 or ring >= n_rings:
                    continue
                azimuth = math.atan2(left, forward)
                j = -1
                while j + 1 < n_sectors and sector_lo[j + 1] <= azimuth:
                    j += 1
                if j >= 0 and azimuth < sector_hi[j] and belief[j * n_rings + ring] > 0.5:
                    detected[i] = rng_m
        pings += 1

        # 4. decide
        choice = 0
        error = (heading + math.pi) % (2.0 * math.pi) - math.pi
        if kind == EXPECTED_LOSS or kind == SINGLE_BEAM:
            k = int(round(error / error_step)) + (n_errors - 1) // 2
            k = min(max(k, 0), n_errors - 1)
            if kind == EXPECTED_LOSS:
                matvec(q_by_error[k], belief, p_actions)
                for a in range(n_actions):
                    reversal = reversal_cost if signs[a] * last_sign < 0.0 else 0.0
                    risk[a] = deviation[k, a] + reversal + collision_cost * (p_actions[a]
                                                                             + unseen[k, a])
                for a in range(1, n_actions):
                    if risk[a] < risk[choice]:
                        choice = a
                if choice:
                    last_sign = signs[choice]
                elif p_actions[0] + unseen[k, 0] < clear_probability:
                    last_sign = 0.0
            else:
                matvec(u_zone[k:k + 1], belief, p_actions)
                p1 = min(p_actions[0], 1.0 - 1e-12)
                if p1 / (1.0 - p1) > threshold:
                    choice = turn_action
        elif kind == ORACLE and n_obstacles:
            best = -math.inf
            ch, sh = math.cos(heading), math.sin(heading)
            for a in range(n_actions):
                if a == 0:
                    k = int(round(error / oracle_step)) + (straight_x.shape[0] - 1) // 2
                    lx, ly = straight_x[k], straight_y[k]
                else:
                    lx, ly = turns_x[a], turns_y[a]
                gap = math.inf
                for p in range(lx.size):
                    px = x + ch * lx[p] - sh * ly[p]
                    py = y + sh * lx[p] + ch * ly[p]
                    for i in range(n_obstacles):
                        d = math.hypot(px - ox[i], py - oy[i]) - oradius[i] - vehicle_radius
                        if d < gap:
                            gap = d
                if a == 0 and gap > safety_margin:
                    break
                if gap > best:
                    best = gap
                    choice = a
        if choice:
            interventions += 1
        if action_turn[choice] == 0.0:
            command = max(-max_turn, min(max_turn, -steering_gain * error))
        else:
            command = action_turn[choice] * max_turn
        frac = (command + max_turn) / (2.0 * max_turn)
        level = int(round(min(max(frac, 0.0), 1.0) * (n_levels - 1)))
        command = -max_turn + 2.0 * max_turn * level / (n_levels - 1)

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
                gap = math.hypot(x - ox[i], y - oy[i]) - contact[i]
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


episode = _kernels._jit(_episode)
matvec = _kernels._jit(_matvec)

AVAILABLE = episode is not None
