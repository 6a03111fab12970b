"""Everything constant for one setting and one sonar, built once: :class:`Scenario`.

A :class:`Scenario` holds the sonar, the world, the true and the estimated
sea, the vehicle and the avoidance configuration, and what follows from them
and is the same for every episode: the ping simulator, the grid, the
measurement model, the motion model of every commanded yaw rate, the
trajectory occupancies, and the policies by name.  The onboard step
(:mod:`fewbeam.onboard`) and the episode loop (:mod:`fewbeam.episode`) read it;
it sits below both.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .avoidance import (
    AvoidanceConfig,
    ExpectedLossPolicy,
    NeverAvoidPolicy,
    OraclePolicy,
    Policy,
    SingleBeamReactionPolicy,
    Steering,
    TrajectorySamples,
    TrajectoryTable,
    commitment_time_s,
    level_yaw_rate,
)
from .mapping import MeasurementModel, grid_for_sonar
from .mapping.motion import (
    MotionTables,
    TransitionOperator,
    sector_rotation,
    translation_operator,
    width_ratio,
)
from .sonar import Sonar, preset, simulator
from .vehicle import VehicleConfig
from .world import Environment, Obstacles, WorldConfig, generate_obstacles

YAW_LEVELS = 9
"""Commanded yaw rates are quantised to this many levels over [−ω_max, ω_max],
so that the map is always predicted with the turn actually commanded (one
transition operator per level, built once per scenario)."""

TIME_LIMIT_FACTOR = 3.0
"""An episode times out after this many times the straight-line transit time."""

POLICIES = ("auto", "expected-loss", "single-beam-reaction", "oracle", "never-avoid")
"""Policy names; ``auto`` is the paper's pairing: the reaction rule for a
one-sector (pencil-beam) grid, the multi-action rule otherwise."""


def world_target_strength_db(world: WorldConfig, environment: Environment) -> float:
    """Obstacle TS of the paper's scenario: just detectable at the design range, ≥ the floor.

    "Detectable at 50 m" is judged with the paper's reference pencil beam (the
    ``single`` preset) at the edge of its N-dB width, in the given
    environment, so the same maps serve every sonar (paired design).
    """
    needed = simulator(preset("single"), environment).design_target_strength_db(
        world.design_range_m)
    return max(world.min_target_strength_db, needed)


@dataclass(frozen=True, eq=False)
class Scenario:
    """Everything constant for one (sonar, world, true and estimated sea, vehicle, avoidance)."""

    sonar: Sonar
    world: WorldConfig
    truth: Environment
    estimate: Environment
    vehicle: VehicleConfig
    avoidance: AvoidanceConfig
    target_strength_db: float
    assumed_target_strength_db: float
    grid: object
    measurement: MeasurementModel
    trajectories: TrajectoryTable
    translation: object = field(repr=False)
    # caches, never shared by dataclasses.replace copies (init=False)
    _operators: dict = field(init=False, default_factory=dict, repr=False)
    _motion_tables: list = field(init=False, default_factory=list, repr=False)

    @classmethod
    def build(cls, sonar: Sonar, *, world: WorldConfig | None = None,
              truth: Environment | None = None, estimate: Environment | None = None,
              vehicle: VehicleConfig | None = None, avoidance: AvoidanceConfig | None = None,
              cell_multiple: int = 1, prior: float | None = None,
              seed: int = 0) -> Scenario:
        """Precompute a scenario; ``estimate`` defaults to the truth (a perfectly informed vehicle).

        ``seed`` only drives the Monte Carlo of the trajectory occupancies.
        """
        world = world or WorldConfig()
        truth = truth or Environment()
        estimate = estimate or truth
        vehicle = vehicle or VehicleConfig()
        avoidance = avoidance or AvoidanceConfig()
        ts_true = world_target_strength_db(world, truth)
        ts_assumed = world_target_strength_db(world, estimate)
        grid = grid_for_sonar(sonar, estimate, target_strength_db=ts_assumed,
                              design_range_m=world.design_range_m, cell_multiple=cell_multiple,
                              prior=prior,
                              obstacle_density_per_m2=avoidance.unseen_obstacle_density_per_m2,
                              obstacle_radius_m=avoidance.assumed_obstacle_radius_m)
        measurement = MeasurementModel(
            grid, simulator(sonar, estimate), target_strength_db=ts_assumed,
            obstacle_density_per_m2=(avoidance.unseen_obstacle_density_per_m2 if prior is None
                                     else None))
        translation, trajectories = _shared_tables(grid, sonar.ping_interval_s, vehicle,
                                                   avoidance, seed)
        return cls(sonar, world, truth, estimate, vehicle, avoidance, ts_true, ts_assumed, grid,
                   measurement, trajectories, translation)

    # -- what the onboard step and the loop read -------------------------------------

    @property
    def simulator(self):
        return simulator(self.sonar, self.truth)

    def level_yaw_rate(self, level: int) -> float:
        """The yaw rate of quantised level ``level`` (of :data:`YAW_LEVELS`), rad/s."""
        return level_yaw_rate(level, self.vehicle.max_turn_rate_rad_s, YAW_LEVELS)

    def operator(self, level: int) -> TransitionOperator:
        """Transition operator for one quantised yaw-rate level (built on first use)."""
        op = self._operators.get(level)
        if op is None:
            rotation = sector_rotation(self.grid, self.sonar.ping_interval_s,
                                       self.level_yaw_rate(level),
                                       self.vehicle.assumed_yaw_rate_std_rad_s)
            op = TransitionOperator.from_factors(rotation, self.translation, self.grid.prior,
                                                 self.grid.shape, ratio=width_ratio(
                                                     self.grid,
                                                     self.measurement.obstacle_radius_m))
            self._operators[level] = op
        return op

    def motion_tables(self) -> MotionTables:
        """The motion model of every yaw-rate level, for the compiled predict (built once)."""
        if not self._motion_tables:
            operators = [self.operator(level) for level in range(YAW_LEVELS)]
            bands = operators[0].bands      # the translation is the same for every level
            self._motion_tables.append(MotionTables(
                *bands, np.stack([op.factors[0] for op in operators]),
                np.stack([op.prior_entering for op in operators])))
        return self._motion_tables[0]

    def steering(self, policy: Policy) -> Steering:
        """How ``policy``'s actions become commands: the scenario's steering gain and turn limit."""
        return Steering(np.array([a.turn for a in policy.actions], dtype=float),
                        float(self.avoidance.steering_gain_per_s),
                        float(self.vehicle.max_turn_rate_rad_s), YAW_LEVELS)

    def limits(self) -> EpisodeLimits:
        """Where an episode starts and what ends it."""
        pose = self.world.start
        return EpisodeLimits(float(pose.x_m), float(pose.y_m), float(pose.heading_rad),
                             float(self.world.length_m), float(self.world.width_m),
                             float(self.time_limit_s), float(self.sonar.ping_interval_s),
                             float(self.vehicle.radius_m))

    def initial_belief(self) -> np.ndarray:
        """The grid's prior, except cells inside the blanking range, which are known clear.

        The vehicle is launched in water it knows to be clear where its own
        sonar is blind (an assumption of the scenario; every obstacle is at
        least 50 m ahead at the start).
        """
        belief = self.grid.initial_belief()
        blind = self.grid.ring_edges_m[1:] <= self.sonar.min_range_m
        belief[:, blind] = 1e-6
        return belief

    def policy(self, name: str = "auto") -> Policy:
        """A policy by name (see :data:`POLICIES`)."""
        if name not in POLICIES:
            raise ValueError(f"policy = {name!r} is not one of: {', '.join(map(repr, POLICIES))}")
        if name == "auto":
            name = "single-beam-reaction" if self.grid.n_sectors == 1 else "expected-loss"
        v = self.vehicle
        if name == "expected-loss":
            return ExpectedLossPolicy(self.avoidance, self.trajectories, surge_m_s=v.surge_m_s,
                                      area_width_m=self.world.width_m)
        if name == "single-beam-reaction":
            return SingleBeamReactionPolicy(self.avoidance, self.trajectories, self.grid,
                                            surge_m_s=v.surge_m_s,
                                            max_turn_rate_rad_s=v.max_turn_rate_rad_s,
                                            vehicle_radius_m=v.radius_m)
        if name == "oracle":
            return OraclePolicy(self.avoidance, surge_m_s=v.surge_m_s,
                                max_turn_rate_rad_s=v.max_turn_rate_rad_s,
                                vehicle_radius_m=v.radius_m)
        return NeverAvoidPolicy(self.avoidance.actions)

    def obstacles(self, map_seed) -> Obstacles:
        """The map of one seed: the same for every sonar and policy."""
        rng = np.random.default_rng(map_seed)
        return generate_obstacles(self.world, self.target_strength_db, rng)

    @property
    def time_limit_s(self) -> float:
        return TIME_LIMIT_FACTOR * self.world.length_m / self.vehicle.surge_m_s


class EpisodeLimits(NamedTuple):
    """Where an episode starts and what ends it (:meth:`Scenario.limits`)."""

    start_x_m: float
    start_y_m: float
    start_heading_rad: float
    length_m: float             # the goal line is x = length
    width_m: float              # leaving 0 ≤ y ≤ width (or x < 0) ends the episode
    time_limit_s: float
    interval_s: float           # the ping interval: one step of the loop
    vehicle_radius_m: float     # contact: centre distance < obstacle radius + this


_TABLES: dict = {}
"""Translation operators and trajectory tables of recent scenarios, by the values they depend on."""

_TABLES_KEPT = 16
"""How many :data:`_TABLES` entries a process keeps (~1–2 MB each)."""

_TABLES_LOCK = threading.Lock()


def clear_shared_tables() -> None:
    """Forget the shared translation operators and trajectory tables (they are rebuilt)."""
    with _TABLES_LOCK:
        _TABLES.clear()
        _SAMPLES.clear()



_SAMPLES: dict = {}
"""Sampled trajectories of recent (vehicle, avoidance, seed), which do not depend on the grid."""

_SAMPLES_KEPT = 4
"""How many :data:`_SAMPLES` entries a process keeps (~8 MB each with the defaults)."""


def _trajectory_samples(vehicle: VehicleConfig, avoidance: AvoidanceConfig,
                        seed: int) -> TrajectorySamples:
    """The trajectory Monte Carlo of a scenario, drawn once per distinct inputs.

    Two thirds of a new grid's trajectory table is drawing the paths (measured:
    0.6 of 0.9 s for ``three``), which do not depend on the grid; sonars that
    differ only in their beams, as a design search's candidates do, share it.
    """
    key = (vehicle.surge_m_s, vehicle.assumed_surge_std_m_s, vehicle.max_turn_rate_rad_s,
           vehicle.assumed_yaw_rate_std_rad_s, avoidance, int(seed))
    with _TABLES_LOCK:
        samples = _SAMPLES.get(key)
    if samples is None:
        rng = np.random.default_rng(np.random.SeedSequence([seed, 0x7A11]))
        samples = TrajectorySamples.draw(
            avoidance, surge_m_s=vehicle.surge_m_s,
            surge_std_m_s=vehicle.assumed_surge_std_m_s,
            max_turn_rate_rad_s=vehicle.max_turn_rate_rad_s,
            yaw_rate_std_rad_s=vehicle.assumed_yaw_rate_std_rad_s, rng=rng)
        for x, y, h in samples.paths.values():
            for array in (x, y, h):
                array.flags.writeable = False
        with _TABLES_LOCK:
            while len(_SAMPLES) >= _SAMPLES_KEPT:
                _SAMPLES.pop(next(iter(_SAMPLES)))
            samples = _SAMPLES.setdefault(key, samples)
    return samples


def _shared_tables(grid, interval_s: float, vehicle: VehicleConfig, avoidance: AvoidanceConfig,
                   seed: int) -> tuple:
    """(translation operator, trajectory table) of a scenario, built once per distinct inputs.

    Most settings of an experiment (obstacle count or size, the true surge or
    yaw-rate bias) leave the grid, the assumed motion and the avoidance
    configuration unchanged, and these two take most of a scenario's ~1 s
    build; they depend on nothing else (the Monte Carlo of the trajectories has
    its own seed), and both are only read afterwards.
    """
    key = (grid.sector_edges_rad.tobytes(), grid.cell_length_m, grid.n_rings,
           np.asarray(grid.prior).tobytes(),
           float(interval_s), vehicle.surge_m_s, vehicle.assumed_surge_std_m_s,
           vehicle.max_turn_rate_rad_s, vehicle.assumed_yaw_rate_std_rad_s, vehicle.radius_m,
           avoidance, int(seed))
    with _TABLES_LOCK:
        tables = _TABLES.get(key)
    if tables is None:
        translation = translation_operator(grid, interval_s, vehicle.surge_m_s,
                                           vehicle.assumed_surge_std_m_s)
        disc = vehicle.radius_m + avoidance.safety_margin_m
        trajectories = TrajectoryTable.from_samples(
            grid, avoidance, _trajectory_samples(vehicle, avoidance, seed),
            surge_m_s=vehicle.surge_m_s, disc_radius_m=disc,
            commit_s=commitment_time_s(avoidance, surge_m_s=vehicle.surge_m_s,
                                       max_turn_rate_rad_s=vehicle.max_turn_rate_rad_s,
                                       disc_radius_m=disc, reaction_s=interval_s))
        for array in (trajectories.q, trajectories.weighted_q, trajectories.outside_area_m2,
                      trajectories.progress_m,
                      trajectories.errors_rad, trajectories.reach_m, translation.data,
                      translation.indices, translation.indptr):
            array.flags.writeable = False           # shared by every scenario that reuses them
        with _TABLES_LOCK:                          # threads may build scenarios at once
            while len(_TABLES) >= _TABLES_KEPT:
                _TABLES.pop(next(iter(_TABLES)))    # the oldest
            tables = _TABLES.setdefault(key, (translation, trajectories))
    return tables
