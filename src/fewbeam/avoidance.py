"""Collision avoidance: actions, probabilistic trajectories and policies (paper §III).

Every policy chooses one of a set of *actions* (data, not code paths: the
default set is straight toward the goal, a full-rate turn to port and one to
starboard) from what it knows:

``ExpectedLossPolicy``       the multi-action Bayes rule, a* = argmin C0(a) + C1·P(failure | a)
                             (a collision, or leaving the area);
``SingleBeamReactionPolicy`` the pencil-beam reaction rule: intervene when
                             P(H1)/P(H0) > (C10 − C00)/(C01 − C11);
``OraclePolicy``             perfect knowledge of the true obstacles (lower bound);
``NeverAvoidPolicy``         always straight (upper bound).

P(collision | a) = Σ_c p(c)·q_a(c) + ρ·A_out(a): the belief dotted with the
action's trajectory occupancy q_a (built once per scenario), plus the risk of
the swept area that lies outside every cell, at an assumed obstacle density ρ.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ._config import build
from ._validate import check_choice, check_range
from .jit import helper, inline, jit
from .mapping import PolarGrid
from .sonar import obstacle_echoes
from .world import Obstacles, Pose


@dataclass(frozen=True)
class Action:
    """An avoidance action: a yaw-rate command as a fraction of the turn-rate limit.

    ``turn = 0`` is "straight": steer toward the goal heading (the command is
    then the heading error times the steering gain, clipped to the limit).
    """

    name: str
    turn: float

    def __post_init__(self):
        check_range("turn", self.turn, -1.0, 1.0)


DEFAULT_ACTIONS = (Action("straight", 0.0), Action("port", 1.0), Action("starboard", -1.0))

OCCUPANCY_MODELS = ("entry", "hit-fraction")
"""How a trajectory's collision probability counts a cell it touches."""


@dataclass(frozen=True)
class AvoidanceConfig:
    """Costs, horizons and trajectory model of the avoidance policies (docs/model.md).

    Parameters
    ----------
    actions : the action set; the first must be the straight action (turn 0).
    horizon_s : trajectory horizon T over which P(collision | a) is assessed, s.
    threat_interval_s : the single-beam rule's threat-assessment interval τ, s.
    safety_margin_m : added to the vehicle radius for the swept disc, m.
    assumed_obstacle_radius_m : obstacle radius the vehicle assumes, m
        (sets the single-beam rule's unavoidable-collision range).
    collision_cost : C1 (and C01), in metres of travel.
    deviation_cost_per_m : C0 per metre of progress toward the goal lost, 1/m.
    false_alarm_cost, correct_intervention_cost : C10 and C11 of the single-beam rule.
    unseen_obstacle_density_per_m2 : ρ, the obstacle density assumed where no
        cell covers the swept area, 1/m².
    steering_gain_per_s : heading-error gain of the straight action, 1/s.
    reversal_cost : extra C0 of turning to the side opposite to the last turn
        of the current encounter (commitment), in metres of travel.
    clear_probability : P(collision | straight) below which an encounter is over (the
        rule's P, with each contact weighted by when it comes: ``contact_decay_s``).
    occupancy_model : ``"entry"`` (the paper) or ``"hit-fraction"``, see
        :meth:`TrajectoryOccupancy.from_paths`.
    contact_decay_s : how the expected-loss rule weighs a contact by when it
        comes: a path's first entry into a cell at time t counts fully up to
        the commitment time (:func:`commitment_time_s`) and e^{−(t − t_c)/τ}
        after it, with τ this value, s; ``inf``: every contact within the
        horizon counts fully (the paper's sum).
    trajectory_samples : Monte Carlo trajectories per action for q_a.
    trajectory_step_s : time step along each sampled trajectory, s.
    """

    actions: tuple[Action, ...] = DEFAULT_ACTIONS
    horizon_s: float = 8.0
    threat_interval_s: float = 4.0
    safety_margin_m: float = 1.0
    assumed_obstacle_radius_m: float = 2.0
    collision_cost: float = 1000.0
    deviation_cost_per_m: float = 1.0
    false_alarm_cost: float = 10.0
    correct_intervention_cost: float = 10.0
    unseen_obstacle_density_per_m2: float = 0.002
    steering_gain_per_s: float = 0.5
    reversal_cost: float = 50.0
    clear_probability: float = 0.05
    occupancy_model: str = "entry"
    contact_decay_s: float = 2.0
    trajectory_samples: int = 128
    trajectory_step_s: float = 0.1

    def __post_init__(self):
        if not self.actions or self.actions[0].turn != 0.0:
            raise ValueError("actions must start with the straight action (turn = 0)")
        check_range("horizon_s", self.horizon_s, 0.1, 120.0, unit=" s")
        check_range("threat_interval_s", self.threat_interval_s, 0.0, 120.0, unit=" s")
        check_range("safety_margin_m", self.safety_margin_m, 0.0, 50.0, unit=" m")
        check_range("assumed_obstacle_radius_m", self.assumed_obstacle_radius_m, 0.0, 100.0,
                    unit=" m")
        check_range("collision_cost", self.collision_cost, 0.0, 1e9, low_open=True)
        check_range("deviation_cost_per_m", self.deviation_cost_per_m, 0.0, 1e6)
        check_range("false_alarm_cost", self.false_alarm_cost, 0.0, 1e9)
        check_range("correct_intervention_cost", self.correct_intervention_cost, 0.0,
                    self.collision_cost, high_open=True)
        check_range("unseen_obstacle_density_per_m2", self.unseen_obstacle_density_per_m2,
                    0.0, 1.0)
        check_range("steering_gain_per_s", self.steering_gain_per_s, 0.0, 100.0, low_open=True)
        check_range("reversal_cost", self.reversal_cost, 0.0, 1e9)
        check_range("clear_probability", self.clear_probability, 0.0, 1.0)
        check_choice("occupancy_model", self.occupancy_model, OCCUPANCY_MODELS)
        check_range("contact_decay_s", self.contact_decay_s, 0.0, math.inf, unit=" s")
        check_range("trajectory_samples", self.trajectory_samples, 1, 100000)
        check_range("trajectory_step_s", self.trajectory_step_s, 1e-3, 10.0, unit=" s")

    @classmethod
    def from_mapping(cls, data, *, where: str = "avoidance") -> AvoidanceConfig:
        return build(cls, data, where=where)

    @property
    def reaction_threshold(self) -> float:
        """(C10 − C00)/(C01 − C11) with C00 = 0: the single-beam rule's odds threshold."""
        return self.false_alarm_cost / (self.collision_cost - self.correct_intervention_cost)

    def settings(self) -> AvoidanceSettings:
        """Every number of this configuration, as the compiled rules read it."""
        return AvoidanceSettings(**{name: kind(getattr(self, name))
                                    for name, kind in _SETTING_TYPES.items()})


_SETTING_TYPES = {f.name: {"float": float, "int": int}[f.type]
                  for f in dataclasses.fields(AvoidanceConfig) if f.type in ("float", "int")}

AvoidanceSettings = NamedTuple("AvoidanceSettings", list(_SETTING_TYPES.items()))
"""The numeric fields of :class:`AvoidanceConfig`, made from it: a field added there is in
the compiled rules' ``c.settings`` without another edit."""


# --------------------------------------------------------------------------- trajectories


def nominal_path(surge_m_s, yaw_rate_rad_s, times_s):
    """Exact unicycle path from the origin, heading 0, at constant surge and yaw rate.

    Broadcasts surge and yaw rate (e.g. one per sampled trajectory, shape (n, 1))
    against times (shape (t,)).  Returns x, y, heading arrays.
    """
    v = np.asarray(surge_m_s, dtype=float)
    w = np.asarray(yaw_rate_rad_s, dtype=float)
    t = np.asarray(times_s, dtype=float)
    angle = w * t
    small = np.abs(angle) < 1e-6
    safe = np.where(small, 1.0, angle)
    along = np.where(small, 1.0 - angle ** 2 / 6.0, np.sin(safe) / safe)
    across = np.where(small, angle / 2.0, (1.0 - np.cos(safe)) / safe)
    return v * t * along, v * t * across, angle * np.ones_like(v * t)


@inline
def heading_error(heading_rad):
    """Vehicle heading less the goal heading (+x), wrapped to [−π, π), rad (arrays too)."""
    return (heading_rad + math.pi) % (2.0 * math.pi) - math.pi


@inline
def steering_yaw_rate(error_rad, gain_per_s, max_turn_rate_rad_s):
    """Yaw-rate command of the straight action: steer the heading error back to 0 (arrays too).

    >>> round(float(steering_yaw_rate(0.2, 0.5, 0.15)), 3)
    -0.1
    """
    return np.minimum(np.maximum(-gain_per_s * error_rad, -max_turn_rate_rad_s),
                      max_turn_rate_rad_s)


@inline
def error_index(heading_rad, step_rad, n_errors):
    """Row of a table tabulated every ``step_rad`` of heading error (centred, clipped)."""
    k = int(round(heading_error(heading_rad) / step_rad)) + (n_errors - 1) // 2
    return min(max(k, 0), n_errors - 1)


HEADING_ERROR_STEP_RAD = math.radians(5.0)
"""Spacing of the heading errors for which the straight action's occupancy is tabulated."""

HEADING_ERROR_MAX_RAD = math.radians(120.0)
"""Largest tabulated heading error; larger errors use the last entry."""


def _advance_paths(x, y, h, surge_m_s, yaw_rate_rad_s, step_s):
    """Every sampled path one step on: the exact arc of :func:`nominal_path`, turned into the
    frame the paths are in (position x, y and heading h, arrays of one shape)."""
    dx, dy, dh = nominal_path(surge_m_s, yaw_rate_rad_s, step_s)
    c, s = np.cos(h), np.sin(h)
    return x + c * dx - s * dy, y + s * dx + c * dy, h + dh


def sample_paths(*, surge_m_s: float, surge_std_m_s: float, turn_rate_rad_s: float,
                 yaw_rate_std_rad_s: float, heading_error_rad: float | None,
                 steering_gain_per_s: float, max_turn_rate_rad_s: float, horizon_s: float,
                 step_s: float, samples: int, rng: np.random.Generator):
    """Sampled vehicle-frame paths of one action: x, y, heading, each (samples, steps).

    ``heading_error_rad`` None: a constant yaw-rate command ``turn_rate_rad_s``.
    Otherwise the straight action: the steering law of :func:`steering_yaw_rate`
    from an initial heading error (vehicle heading − goal heading; a scalar,
    or one per sample).  Each path
    carries its own constant surge error and yaw-rate error (the navigation
    uncertainty the vehicle assumes), integrated exactly over each step.
    """
    n_steps = int(round(horizon_s / step_s))
    v = np.maximum(surge_m_s + surge_std_m_s * rng.standard_normal(samples), 0.0)
    bias = yaw_rate_std_rad_s * rng.standard_normal(samples)
    x = np.zeros(samples)
    y = np.zeros(samples)
    h = np.zeros(samples)
    xs, ys, hs = (np.empty((samples, n_steps)) for _ in range(3))
    for k in range(n_steps):
        if heading_error_rad is None:
            command = turn_rate_rad_s
        else:
            command = steering_yaw_rate(heading_error(h + heading_error_rad),
                                        steering_gain_per_s, max_turn_rate_rad_s)
        w = command + bias
        x, y, h = _advance_paths(x, y, h, v, w, step_s)
        xs[:, k], ys[:, k], hs[:, k] = x, y, h
    return xs, ys, hs


def return_time_s(*, horizon_s: float, max_turn_rate_rad_s: float,
                  steering_gain_per_s: float) -> float:
    """How long the return to the goal heading after an action is followed (:func:`sample_reach`).

    Long enough to turn back at the full rate from the largest tabulated heading
    error plus a full-rate turn over the horizon, then settle for three time
    constants of the steering law: derived from the vehicle, not chosen.
    """
    worst = HEADING_ERROR_MAX_RAD + max_turn_rate_rad_s * horizon_s
    return worst / max_turn_rate_rad_s + 3.0 / steering_gain_per_s


def sample_reach(*, surge_m_s: float, surge_std_m_s: float, turn_rate_rad_s: float | None,
                 yaw_rate_std_rad_s: float, headings_rad, steering_gain_per_s: float,
                 max_turn_rate_rad_s: float, horizon_s: float, return_s: float, step_s: float,
                 samples: int, rng: np.random.Generator) -> np.ndarray:
    """How far an action's sampled paths reach in the area: (headings, samples, 3), m.

    Each path starts at the origin with heading ``headings_rad[e]`` from the goal
    direction (+x), holds the action for ``horizon_s`` (a constant yaw-rate
    command ``turn_rate_rad_s``; None: the straight action's steering law), then
    returns to the goal heading with the steering law for ``return_s``; each
    carries its own constant surge and yaw-rate errors, as in
    :func:`sample_paths`.  Per path: the least y, the largest y and the least
    x it reaches, relative to its start (the area's axes).
    """
    e = np.asarray(headings_rad, dtype=float)[:, None] * np.ones((1, samples))
    v = np.maximum(surge_m_s + surge_std_m_s * rng.standard_normal(samples), 0.0)[None, :]
    bias = yaw_rate_std_rad_s * rng.standard_normal(samples)[None, :]
    x = np.zeros_like(e)
    y = np.zeros_like(e)
    h = e.copy()
    low_y, high_y, low_x = x.copy(), x.copy(), x.copy()
    n_action = int(round(horizon_s / step_s))
    for k in range(n_action + int(round(return_s / step_s))):
        if k < n_action and turn_rate_rad_s is not None:
            command = turn_rate_rad_s
        else:
            command = steering_yaw_rate(heading_error(h), steering_gain_per_s,
                                        max_turn_rate_rad_s)
        x, y, h = _advance_paths(x, y, h, v, command + bias, step_s)
        np.minimum(low_y, y, out=low_y)
        np.maximum(high_y, y, out=high_y)
        np.minimum(low_x, x, out=low_x)
    return np.stack([low_y, high_y, low_x], axis=-1)


@dataclass(frozen=True, eq=False)
class TrajectoryOccupancy:
    """For one action: q(c) = P(the swept disc passes through cell c within the horizon).

    Attributes
    ----------
    q : (n_sectors, n_rings) probabilities.
    outside_area_m2 : expected area in which an obstacle's centre would hit the path
        where the path lies in no cell (disc + obstacle radius either side), m².
    weighted_q : (n_sectors, n_rings) the same expectation with each contact
        weighted by when it comes (:func:`contact_weight`); equal to ``q`` when
        every weight is 1.
    """

    q: np.ndarray
    outside_area_m2: float
    weighted_q: np.ndarray

    @classmethod
    def from_paths(cls, grid: PolarGrid, x, y, heading, *, disc_radius_m: float,
                   surge_m_s: float, horizon_s: float, model: str = "entry",
                   obstacle_radius_m: float = 0.0, commit_s: float = math.inf,
                   decay_s: float = math.inf) -> TrajectoryOccupancy:
        """Occupancy of sampled paths (samples, steps), step k at time (k + 1)·horizon/steps.

        ``model = "entry"`` (the paper): q(c) = P(the swept disc enters c) —
        an obstacle anywhere in a cell the path touches counts as a hit.
        ``model = "hit-fraction"``: q(c) = P(the path hits an obstacle placed
        uniformly in c) = E[fraction of c's area within disc radius + obstacle
        radius of the path] — the same uniform-in-cell assumption the
        measurement model makes; "entry" is its limit for cells small next to
        the swept band.  The band is sampled by lateral offsets at every step,
        each sample standing for (band width / offsets) × (step length) of area.
        ``weighted_q`` weighs each path's first entry into a cell ("entry"), or
        each path's fraction of a cell by the mean weight of the samples it
        sweeps there ("hit-fraction"), by :func:`contact_weight` of their time
        with ``commit_s`` and ``decay_s``.
        """
        samples, steps = x.shape
        half = disc_radius_m + (obstacle_radius_m if model == "hit-fraction" else 0.0)
        if model == "entry":
            n_offsets = 5
            offsets = np.linspace(-half, half, n_offsets)       # the disc's edges included
        else:
            n_offsets = 15                                      # midpoints of equal strips
            offsets = -half + (np.arange(n_offsets) + 0.5) * (2.0 * half / n_offsets)
        px = x[..., None] - offsets * np.sin(heading)[..., None]
        py = y[..., None] + offsets * np.cos(heading)[..., None]
        sector, ring = grid.locate(np.hypot(px, py), np.arctan2(py, px))
        flat = np.where(sector >= 0, sector * grid.n_rings + ring, grid.size)
        flat = flat.reshape(samples, -1)                        # (samples, steps · offsets)
        outside = float((flat == grid.size).mean())
        times = (np.arange(steps) + 1.0) * (horizon_s / steps)
        weight = np.repeat(contact_weight(times, commit_s, decay_s), n_offsets)
        key = (np.arange(samples)[:, None] * (grid.size + 1) + flat).ravel()
        if model == "entry":
            # each path's first entry into each cell: the first of its key in path order
            first_key, first = np.unique(key, return_index=True)
            cell = first_key % (grid.size + 1)
            inside = cell < grid.size
            q = np.bincount(cell[inside], minlength=grid.size) / samples
            weighted = np.bincount(cell[inside], weights=weight[first[inside] % flat.shape[1]],
                                   minlength=grid.size) / samples
        else:
            point_area = (2.0 * half / n_offsets) * (surge_m_s * horizon_s / steps)
            areas = grid.cell_areas_m2().ravel()
            counts, late = (np.bincount(key, weights=w, minlength=samples * (grid.size + 1))
                            .reshape(samples, grid.size + 1)[:, :-1]
                            for w in (None, np.broadcast_to(weight, flat.shape).ravel()))
            fraction = np.minimum(counts * point_area / areas, 1.0)     # (samples, cells)
            q = fraction.mean(axis=0)
            # each path's (capped) fraction of a cell, times the mean weight of its samples there
            mean_weight = np.divide(late, counts, out=np.zeros_like(late), where=counts > 0)
            weighted = (fraction * mean_weight).mean(axis=0)
        # an obstacle centre within disc + obstacle radius of the path hits it
        swept = 2.0 * (disc_radius_m + obstacle_radius_m) * surge_m_s * horizon_s
        return cls(q.reshape(grid.shape), swept * outside, weighted.reshape(grid.shape))


def contact_weight(time_s, commit_s: float, decay_s: float):
    """Weight of a contact ``time_s`` ahead: 1 up to ``commit_s``, e^{−(t − commit_s)/decay_s}
    after it (``decay_s`` 0: none after it; inf: 1 throughout).  docs/model.md §7."""
    t = np.asarray(time_s, dtype=float)
    if math.isinf(decay_s):
        return np.ones_like(t)
    late = np.maximum(t - commit_s, 0.0)
    if decay_s == 0.0:
        return np.where(late > 0.0, 0.0, 1.0)
    return np.exp(-late / decay_s)


def unavoidable_range_m(*, clearance_m: float, surge_m_s: float,
                        max_turn_rate_rad_s: float) -> float:
    """d_u = √(2Rρ + ρ²): the closest range at which a full-rate turn (radius R = V/ω_max)
    still clears an obstacle dead ahead by ``clearance_m`` = ρ."""
    turn_radius = surge_m_s / max_turn_rate_rad_s
    return math.sqrt(2.0 * turn_radius * clearance_m + clearance_m ** 2)


def commitment_time_s(config: AvoidanceConfig, *, surge_m_s: float, max_turn_rate_rad_s: float,
                      disc_radius_m: float, reaction_s: float) -> float:
    """t_c = reaction + d_u/V: a contact nearer in time than this cannot be escaped by a
    full-rate turn decided at the next decision (``reaction_s`` later), d_u for the swept
    disc (``disc_radius_m``: vehicle + margin) and the assumed obstacle; docs/model.md §7."""
    clearance = config.assumed_obstacle_radius_m + disc_radius_m
    return reaction_s + unavoidable_range_m(clearance_m=clearance, surge_m_s=surge_m_s,
                                            max_turn_rate_rad_s=max_turn_rate_rad_s) / surge_m_s


@dataclass(frozen=True, eq=False)
class TrajectorySamples:
    """The sampled paths behind a :class:`TrajectoryTable`, before they are laid on a grid.

    ``paths[(a, k)]`` holds action a's paths (x, y, heading; each (samples,
    steps)) from heading error ``errors_rad[k]`` (k = 0 only for a turn, which
    does not depend on it); ``progress_m`` and ``reach_m`` are as in the table.
    """

    errors_rad: np.ndarray
    paths: dict
    progress_m: np.ndarray
    reach_m: np.ndarray

    @classmethod
    def draw(cls, config: AvoidanceConfig, *, surge_m_s: float, surge_std_m_s: float,
             max_turn_rate_rad_s: float, yaw_rate_std_rad_s: float,
             rng: np.random.Generator) -> TrajectorySamples:
        """Every action's paths, in a fixed order of ``rng``'s draws (then the reaches)."""
        n = int(round(HEADING_ERROR_MAX_RAD / HEADING_ERROR_STEP_RAD))
        errors = HEADING_ERROR_STEP_RAD * np.arange(-n, n + 1)
        common = dict(surge_m_s=surge_m_s, surge_std_m_s=surge_std_m_s,
                      yaw_rate_std_rad_s=yaw_rate_std_rad_s,
                      steering_gain_per_s=config.steering_gain_per_s,
                      max_turn_rate_rad_s=max_turn_rate_rad_s, horizon_s=config.horizon_s,
                      step_s=config.trajectory_step_s, samples=config.trajectory_samples, rng=rng)
        paths = {}
        progress = np.empty((len(config.actions), errors.size))
        for a, action in enumerate(config.actions):
            rows = errors if action.turn == 0.0 else (None,)
            for k, error in enumerate(rows):
                x, y, h = sample_paths(turn_rate_rad_s=action.turn * max_turn_rate_rad_s,
                                       heading_error_rad=error, **common)
                paths[(a, k)] = (x, y, h)
                # the goal direction in the vehicle frame is at azimuth −error
                e = errors if error is None else error
                progress[a, k if error is not None else slice(None)] = (
                    np.mean(x[:, -1]) * np.cos(e) - np.mean(y[:, -1]) * np.sin(e))
        # (drawn after the occupancies, which therefore do not depend on it)
        back = return_time_s(horizon_s=config.horizon_s, max_turn_rate_rad_s=max_turn_rate_rad_s,
                             steering_gain_per_s=config.steering_gain_per_s)
        reach = np.stack([
            sample_reach(turn_rate_rad_s=(action.turn * max_turn_rate_rad_s if action.turn
                                          else None),
                         headings_rad=errors, return_s=back, **common)
            for action in config.actions])
        return cls(errors, paths, progress, reach)


@dataclass(frozen=True, eq=False)
class TrajectoryTable:
    """Trajectory occupancies of every action, the straight one per initial heading error.

    ``q[a, k]`` is action a's occupancy (flattened cells) from the tabulated
    heading error ``errors_rad[k]``; turn actions do not depend on it.
    ``weighted_q`` is the same with each contact weighted by when it comes
    (:func:`contact_weight`, from ``commit_s`` on), which the expected-loss
    rule reads.
    """

    q: np.ndarray               # (n_actions, n_errors, n_cells)
    weighted_q: np.ndarray      # (n_actions, n_errors, n_cells)
    commit_s: float             # the commitment time t_c of the weights, s
    outside_area_m2: np.ndarray  # (n_actions, n_errors)
    progress_m: np.ndarray       # (n_actions, n_errors): mean advance toward the goal over T
    errors_rad: np.ndarray
    reach_m: np.ndarray          # (n_actions, n_errors, samples, 3): sample_reach per action

    @classmethod
    def build(cls, grid: PolarGrid, config: AvoidanceConfig, *, surge_m_s: float,
              surge_std_m_s: float, max_turn_rate_rad_s: float, yaw_rate_std_rad_s: float,
              disc_radius_m: float, reaction_s: float,
              rng: np.random.Generator) -> TrajectoryTable:
        """Sample the paths (:meth:`TrajectorySamples.draw`) and lay them on ``grid``;
        ``reaction_s`` (the ping interval) sets the commitment time (:func:`commitment_time_s`)."""
        samples = TrajectorySamples.draw(config, surge_m_s=surge_m_s,
                                         surge_std_m_s=surge_std_m_s,
                                         max_turn_rate_rad_s=max_turn_rate_rad_s,
                                         yaw_rate_std_rad_s=yaw_rate_std_rad_s, rng=rng)
        commit = commitment_time_s(config, surge_m_s=surge_m_s,
                                   max_turn_rate_rad_s=max_turn_rate_rad_s,
                                   disc_radius_m=disc_radius_m, reaction_s=reaction_s)
        return cls.from_samples(grid, config, samples, surge_m_s=surge_m_s,
                                disc_radius_m=disc_radius_m, commit_s=commit)

    @classmethod
    def from_samples(cls, grid: PolarGrid, config: AvoidanceConfig,
                     samples: TrajectorySamples, *, surge_m_s: float,
                     disc_radius_m: float, commit_s: float) -> TrajectoryTable:
        """The occupancies of sampled paths on ``grid``, contacts after ``commit_s`` weighted
        by :func:`contact_weight` with ``config.contact_decay_s`` in ``weighted_q``.

        The paths do not depend on the grid, so sonars that differ only in their
        beams (a design search) share one draw and pay only for this step.
        """
        errors = samples.errors_rad
        q = np.empty((len(config.actions), errors.size, grid.size))
        weighted = np.empty_like(q)
        outside = np.empty((len(config.actions), errors.size))
        for (a, k), (x, y, h) in samples.paths.items():
            occ = TrajectoryOccupancy.from_paths(
                grid, x, y, h, disc_radius_m=disc_radius_m, surge_m_s=surge_m_s,
                horizon_s=config.horizon_s, model=config.occupancy_model,
                obstacle_radius_m=config.assumed_obstacle_radius_m, commit_s=commit_s,
                decay_s=config.contact_decay_s)
            q[a, k] = occ.q.ravel()
            weighted[a, k] = occ.weighted_q.ravel()
            outside[a, k] = occ.outside_area_m2
            if config.actions[a].turn != 0.0:
                q[a, 1:] = q[a, 0]
                weighted[a, 1:] = weighted[a, 0]
                outside[a, 1:] = outside[a, 0]
        return cls(q, weighted, float(commit_s), outside, samples.progress_m, errors,
                   samples.reach_m)

    def deviation_cost(self, config: AvoidanceConfig, surge_m_s: float) -> np.ndarray:
        """C0 per action and heading error: progress toward the goal lost over the horizon.

        C0(a, e) = c_dev · (V·T − advance of action a's path along the goal
        direction), the paper's "additional distance from the end goal".
        """
        return config.deviation_cost_per_m * (surge_m_s * config.horizon_s - self.progress_m)


# --------------------------------------------------------------------------- policies
# A policy is a Python object that holds its configuration and hands the
# compiled step its constants through one method, :meth:`Policy.constants`; the
# rule itself is compiled, once, in :func:`decide` (one branch per kind), and
# runs inside the onboard step and the episode loop.  docs/model.md §6 says how
# to add one; examples/custom_policy.py adds one.

NEVER_AVOID, EXPECTED_LOSS, SINGLE_BEAM, ORACLE = range(4)
"""The policy kinds :func:`decide` knows."""


class PolicyConstants(NamedTuple):
    """A policy's constants for the compiled :func:`decide` (see :meth:`Policy.constants`).

    Dummy arrays of the right rank stand in for what a kind does not use, so
    that every policy shares one compiled specialisation.  The memory of an
    encounter (the expected-loss rule's side) is not here but in the caller's
    ``memory`` array.
    """

    kind: int
    action_turn: np.ndarray     # (A,) yaw-rate command of each action, fraction of the limit
    error_step: float           # spacing of the tabulated heading errors, rad
    n_errors: int               # how many are tabulated
    q_by_error: np.ndarray      # (K, A, cells) expected loss: trajectory occupancy per action
    deviation: np.ndarray       # (K, A) expected loss: C0, m
    unseen: np.ndarray          # (K, A) expected loss: ρ·A_out, the unseen water's risk
    reach: np.ndarray           # (K, A, samples, 3) expected loss: how far paths reach (area)
    area_width: float           # expected loss: the area's width, m (y in [0, width], x ≥ 0)
    signs: np.ndarray           # (A,) the side of each action: −1, 0, +1
    settings: AvoidanceSettings  # the configuration's numbers (costs, margins, horizons)
    u_zone: np.ndarray          # (K, cells) single beam: occupancy of the unavoidable zone
    threshold: float            # single beam: odds threshold (C10 − C00)/(C01 − C11)
    turn_action: int            # single beam: the action of an intervention
    straight_x: np.ndarray      # (E, steps) oracle: straight paths per heading error, m
    straight_y: np.ndarray
    turns_x: np.ndarray         # (A, steps) oracle: each turn's path (zeros for straight), m
    turns_y: np.ndarray
    vehicle_radius: float       # oracle: the vehicle's radius, m
    oracle_step: float          # oracle: spacing of the straight paths' heading errors, rad


@jit(fastmath=True)
def matvec(out, rows, vector):
    """out[a] = rows[a] · vector (vector lanes; every caller of the rule sums in this order)."""
    for a in range(rows.shape[0]):
        acc = 0.0
        for j in range(vector.size):
            acc += rows[a, j] * vector[j]
        out[a] = acc


class Steering(NamedTuple):
    """How an action becomes a yaw-rate command (built by the scenario for a policy)."""

    action_turn: np.ndarray     # (A,) each action's turn, fraction of the limit (0: straight)
    steering_gain: float        # the straight action's heading-error gain, 1/s
    max_turn: float             # the vehicle's turn-rate limit, rad/s
    n_levels: int               # quantised yaw-rate levels of the motion model


@inline
def command_level(c, choice, heading):
    """Quantised yaw-rate level of action ``choice`` from ``heading`` (:func:`steering_yaw_rate`).

    ``c`` is a :class:`Steering`.  The straight action steers toward the goal
    (+x) with the heading-error gain; a turn is its fraction of the limit; the
    command is then quantised to one of ``c.n_levels`` levels over [−limit,
    limit] (the motion model has one operator per level).
    """
    if c.action_turn[choice] == 0.0:
        command = steering_yaw_rate(heading_error(heading), c.steering_gain, c.max_turn)
    else:
        command = c.action_turn[choice] * c.max_turn
    frac = (command + c.max_turn) / (2.0 * c.max_turn)
    return int(round(min(max(frac, 0.0), 1.0) * (c.n_levels - 1)))


@inline
def level_yaw_rate(level, max_turn_rate_rad_s, n_levels):
    """The yaw rate of quantised level ``level`` of ``n_levels`` over [−limit, limit], rad/s."""
    return -max_turn_rate_rad_s + 2.0 * max_turn_rate_rad_s * level / (n_levels - 1)


@helper
def builtin_rule(c, belief, heading, x, y, obstacles, memory, p_actions, risk):
    """The action a policy of kind ``c.kind`` takes; ``risk`` receives its per-action figures.

    ``belief`` (n_sectors, n_rings) is the vehicle's map (belief policies);
    ``x``, ``y``, ``heading`` its pose and ``obstacles`` the truth
    (:class:`~fewbeam.sonar.ObstacleEchoes`; the oracle only); ``memory``
    (one value) the side of the current encounter, −1, 0 or +1, updated here;
    ``p_actions`` scratch of one value per action.  ``risk`` holds the
    expected loss per action (expected-loss rule), P(H1) in ``risk[0]``
    (single-beam rule), or the clearance per action (oracle; turns not
    assessed when the straight path is clear stay +inf).
    """
    choice = 0
    if c.kind == EXPECTED_LOSS or c.kind == SINGLE_BEAM:
        k = error_index(heading, c.error_step, c.n_errors)
        flat = belief.ravel()
        p = p_actions
        if c.kind == EXPECTED_LOSS:
            last_sign = memory[0]
            matvec(p, c.q_by_error[k], flat)
            reach = c.reach[k]
            n_paths = reach.shape[1]
            bounded = math.isfinite(c.area_width)
            for a in range(p.size):           # the paper's sum, plus the unseen water's
                p[a] = p[a] + c.unseen[k, a]
                reversal = c.settings.reversal_cost if c.signs[a] * last_sign < 0.0 else 0.0
                leaves = 0                      # paths (and their return) that leave the area
                for j in range(n_paths if bounded else 0):
                    leaves += ((y + reach[a, j, 0] < 0.0) or (y + reach[a, j, 1] > c.area_width)
                               or (x + reach[a, j, 2] < 0.0))
                risk[a] = (c.deviation[k, a] + reversal
                           + c.settings.collision_cost * (p[a] + leaves / n_paths))
            for a in range(1, p.size):
                if risk[a] < risk[choice]:
                    choice = a
            if choice:                          # the side of the current encounter
                memory[0] = c.signs[choice]
            elif p[0] < c.settings.clear_probability:
                memory[0] = 0.0                 # the encounter is over
        else:
            matvec(p[:1], c.u_zone[k:k + 1], flat)
            p1 = min(p[0], 1.0 - 1e-12)
            risk[0] = p1
            if p1 / (1.0 - p1) > c.threshold:
                choice = c.turn_action
    elif c.kind == ORACLE:
        ox, oy, oradius = obstacles.x_m, obstacles.y_m, obstacles.radius_m
        risk[:] = math.inf
        if ox.size:
            best = -math.inf
            ch, sh = math.cos(heading), math.sin(heading)
            for a in range(c.action_turn.size):
                if c.action_turn[a] == 0.0:     # steering to the goal: per heading error
                    k = error_index(heading, c.oracle_step, c.straight_x.shape[0])
                    lx, ly = c.straight_x[k], c.straight_y[k]
                else:
                    lx, ly = c.turns_x[a], c.turns_y[a]
                gap = math.inf
                for q in range(lx.size):
                    px = x + ch * lx[q] - sh * ly[q]
                    py = y + sh * lx[q] + ch * ly[q]
                    for i in range(ox.size):
                        d = math.hypot(px - ox[i], py - oy[i]) - oradius[i] - c.vehicle_radius
                        if d < gap:
                            gap = d
                risk[a] = gap
                if a == 0 and gap > c.settings.safety_margin_m:
                    break                       # the turns need not be looked at
                if gap > best:
                    best = gap
                    choice = a
    return choice


decide = jit(builtin_rule)
"""The built-in policies' rule, compiled (:func:`builtin_rule`; callable from Python)."""


@dataclass(frozen=True)
class Decision:
    """What a policy chose: the action's index, its name, and whether it is an intervention."""

    action: int
    name: str
    intervened: bool
    risk: tuple[float, ...] = ()


class Policy:
    """One interface for every policy: its actions, its rule and constants, a decision on demand.

    A policy's ``rule`` is a compiled function

        rule(constants, belief, heading, x, y, obstacles, memory, p_actions, risk) -> action

    (the arguments of :func:`decide`) that the onboard step and the episode
    loop call every ping, with the constants :meth:`constants` returns.  The
    built-in policies share the rule :func:`decide` (one branch per ``kind``,
    cached on disk); each sets ``kind`` and fills its part of
    :class:`PolicyConstants` in :meth:`_fill`.  A new policy may instead set
    ``rule`` to its own compiled function and override :meth:`constants` to
    return any named tuple it reads (docs/model.md §6,
    examples/custom_policy.py); its loop is compiled once per process.
    """

    name: str = "policy"
    kind: int = NEVER_AVOID
    needs_sonar: bool = True
    rule = decide

    def __init__(self, actions: tuple[Action, ...], config: AvoidanceConfig | None = None):
        self.actions = actions
        self.config = config if config is not None else AvoidanceConfig(actions=actions)
        self._constants = None
        self._memory = np.zeros(1)

    def constants(self) -> PolicyConstants:
        """The constants this policy's ``rule`` reads (built once, then shared)."""
        if self._constants is None:
            n_actions = len(self.actions)
            one = np.zeros((1, 1))
            base = dict(
                kind=int(self.kind), action_turn=np.array([a.turn for a in self.actions]),
                error_step=HEADING_ERROR_STEP_RAD, n_errors=1,
                q_by_error=np.zeros((1, n_actions, 1)), deviation=np.zeros((1, n_actions)),
                unseen=np.zeros((1, n_actions)), reach=np.zeros((1, n_actions, 1, 3)),
                area_width=math.inf, signs=np.zeros(n_actions),
                settings=self.config.settings(), u_zone=one, threshold=0.0,
                turn_action=0, straight_x=one, straight_y=one,
                turns_x=np.zeros((n_actions, 1)), turns_y=np.zeros((n_actions, 1)),
                vehicle_radius=0.0, oracle_step=1.0)
            base.update(self._fill())
            self._constants = PolicyConstants(**{
                k: (np.ascontiguousarray(v, dtype=float) if isinstance(v, np.ndarray) else v)
                for k, v in base.items()})
        return self._constants

    def _fill(self) -> dict:
        """The fields of :class:`PolicyConstants` this kind uses (hook for subclasses)."""
        return {}

    def reset(self) -> None:
        """Forget the current encounter (before a new episode)."""
        self._memory[:] = 0.0

    def decide(self, *, belief: np.ndarray | None, pose: Pose,
               obstacles: Obstacles | None = None) -> Decision:
        """The compiled rule's choice for one belief and pose (the oracle: for the true obstacles).

        For tests and inspection; episodes and the onboard step call the same
        compiled :func:`decide` without this method.  The encounter's side is
        remembered between calls until :meth:`reset`.
        """
        c = self.constants()
        n_actions = len(self.actions)
        if belief is None:
            belief = np.zeros((1, 1))
        echoes = obstacle_echoes(obstacles if obstacles is not None else Obstacles.none())
        risk = np.zeros(n_actions)
        choice = policy_rule(self)(c, np.ascontiguousarray(belief, dtype=float),
                           float(pose.heading_rad), float(pose.x_m), float(pose.y_m), echoes,
                           self._memory, np.zeros(n_actions), risk)
        shown = risk[:1] if self.kind == SINGLE_BEAM else risk if self.kind != NEVER_AVOID else ()
        return Decision(choice, self.actions[choice].name, choice != 0,
                        tuple(float(r) for r in shown))


def policy_rule(policy: Policy):
    """The compiled rule of ``policy`` (its class's ``rule``, not bound to the instance)."""
    rule = inspect.getattr_static(policy, "rule")
    return rule.__func__ if isinstance(rule, staticmethod) else rule


class ExpectedLossPolicy(Policy):
    """The paper's multi-action rule (§III-B): a* = argmin_a C0(a) + C1·P(failure | a).

    P(failure | a) is the paper's P(collision | a) plus P(leave | a), the share
    of the action's sampled paths that, with the return to the goal heading
    after them, leave the area (``area_width_m``; inf: no area): leaving the
    area is a failure too (docs/model.md §7).
    C0 is the deviation cost of the action, plus ``reversal_cost`` for a turn
    to the side opposite to the last turn of the current encounter: a
    receding-horizon rule that may flip sides every ping wastes the room it
    has to escape.  The encounter ends when the straight path is clear again
    (P(collision | straight) below ``clear_probability``).
    """

    name = "expected-loss"
    kind = EXPECTED_LOSS

    def __init__(self, config: AvoidanceConfig, table: TrajectoryTable, *, surge_m_s: float,
                 area_width_m: float = math.inf):
        super().__init__(config.actions, config)
        self.table = table
        self.area_width_m = float(area_width_m)
        self.deviation = table.deviation_cost(config, surge_m_s)                 # (A, K)
        self.unseen_risk = config.unseen_obstacle_density_per_m2 * table.outside_area_m2  # (A, K)

    def _fill(self) -> dict:
        return dict(q_by_error=self.table.weighted_q.transpose(1, 0, 2),
                    deviation=self.deviation.T,
                    unseen=self.unseen_risk.T,
                    reach=self.table.reach_m.transpose(1, 0, 2, 3), area_width=self.area_width_m,
                    signs=np.array([math.copysign(1.0, a.turn) if a.turn else 0.0
                                    for a in self.actions]),
                    n_errors=int(self.table.errors_rad.size))


class SingleBeamReactionPolicy(Policy):
    """The paper's pencil-beam reaction rule (§III-A).

    H1: a collision becomes unavoidable within the threat-assessment interval
    τ if the vehicle holds its course: an obstacle on the straight swept path
    nearer than d_u + V·τ, where d_u = √(2Rρ + ρ²) is the closest range at
    which a full-rate turn (radius R = V/ω_max) still clears an obstacle dead
    ahead by ρ = assumed obstacle radius + vehicle radius + margin.
    P(H1) = min(1, Σ_c p(c)·u(c)) with u the straight occupancy restricted to
    that zone.  Intervene when P(H1)/P(H0) > (C10 − C00)/(C01 − C11).

    The intervention is a full-rate turn to **starboard** — a pencil beam
    cannot say which side is clearer, and starboard is the seaman's convention
    for a head-on encounter (COLREG rule 14) — continued while the rule holds.
    """

    name = "single-beam-reaction"
    kind = SINGLE_BEAM

    def __init__(self, config: AvoidanceConfig, table: TrajectoryTable,
                 grid: PolarGrid, *, surge_m_s: float, max_turn_rate_rad_s: float,
                 vehicle_radius_m: float):
        super().__init__(config.actions, config)
        self.table = table
        clearance = config.assumed_obstacle_radius_m + vehicle_radius_m + config.safety_margin_m
        self.unavoidable_range_m = unavoidable_range_m(clearance_m=clearance, surge_m_s=surge_m_s,
                                                       max_turn_rate_rad_s=max_turn_rate_rad_s)
        zone = grid.ring_centres_m < self.unavoidable_range_m + surge_m_s * config.threat_interval_s
        zone = np.broadcast_to(zone[None, :], grid.shape).ravel()
        self.zone_occupancy = table.q[0] * zone[None, :]               # (n_errors, n_cells)
        self.turn_action = next((i for i, a in enumerate(config.actions) if a.turn < 0.0), None)
        if self.turn_action is None:
            raise ValueError("the single-beam rule needs a starboard turn (turn < 0) among actions")

    def _fill(self) -> dict:
        return dict(u_zone=self.zone_occupancy, threshold=float(self.config.reaction_threshold),
                    turn_action=int(self.turn_action), n_errors=int(self.table.errors_rad.size))


class OraclePolicy(Policy):
    """Perfect knowledge of every obstacle: the lower bound on collisions.

    For each action it follows the nominal path over the horizon (the straight
    action steering toward the goal as executed) and measures the clearance to
    the true obstacles; it goes straight when that is clear by the safety
    margin, otherwise takes the action with the largest clearance.
    """

    name = "oracle"
    kind = ORACLE
    needs_sonar = False

    ERROR_STEP_RAD = math.radians(1.0)
    """Spacing of the heading errors for which the straight path is tabulated."""

    def __init__(self, config: AvoidanceConfig, *, surge_m_s: float, max_turn_rate_rad_s: float,
                 vehicle_radius_m: float):
        super().__init__(config.actions, config)
        self.vehicle_radius_m = vehicle_radius_m
        # Noise-free vehicle-frame paths of every action over the horizon; the
        # straight action's for every heading error on a 1° grid (the steering
        # law makes its path depend on the error).
        n = int(round(math.pi / self.ERROR_STEP_RAD))
        errors = self.ERROR_STEP_RAD * np.arange(-n, n + 1)
        common = dict(surge_m_s=surge_m_s, surge_std_m_s=0.0, yaw_rate_std_rad_s=0.0,
                      steering_gain_per_s=config.steering_gain_per_s,
                      max_turn_rate_rad_s=max_turn_rate_rad_s, horizon_s=config.horizon_s,
                      step_s=0.1, samples=errors.size, rng=np.random.default_rng(0))
        self.straight_x, self.straight_y, _ = sample_paths(turn_rate_rad_s=0.0,
                                                           heading_error_rad=errors, **common)
        steps = self.straight_x.shape[1]
        self.turns_x = np.zeros((len(config.actions), steps))
        self.turns_y = np.zeros_like(self.turns_x)
        for i, action in enumerate(config.actions):
            if action.turn != 0.0:
                tx, ty, _ = sample_paths(turn_rate_rad_s=action.turn * max_turn_rate_rad_s,
                                         heading_error_rad=None, **{**common, "samples": 1})
                self.turns_x[i], self.turns_y[i] = tx[0], ty[0]

    def _fill(self) -> dict:
        return dict(straight_x=self.straight_x, straight_y=self.straight_y,
                    turns_x=self.turns_x, turns_y=self.turns_y,
                    vehicle_radius=float(self.vehicle_radius_m), oracle_step=self.ERROR_STEP_RAD)


class NeverAvoidPolicy(Policy):
    """Always the straight action: the upper bound on collisions."""

    name = "never-avoid"
    kind = NEVER_AVOID
    needs_sonar = False
