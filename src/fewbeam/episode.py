"""One episode: the loop that steps time (its compiled twin is :mod:`fewbeam._engine`).

At every ping interval (paper §IV):

1. simulate the ping from the *true* pose, obstacles and environment;
2. predict the grid with the *estimated* motion of the command just executed;
3. update the grid with the ping (Bayes, log-odds);
4. let the policy decide;
5. step the true vehicle (with its navigation error) and check for contact.

The episode ends at the goal line, on collision (centre distance < obstacle
radius + vehicle radius), on leaving the area, or at the time limit.

A :class:`Scenario` holds everything that is constant for one setting and one
sonar — simulators, grid, measurement model, transition operators, trajectory
occupancies — built once and shared by all the episodes of that setting.
"""

from __future__ import annotations

import bisect
import math
import threading
import weakref
from dataclasses import dataclass, field

import numpy as np

from . import _engine, onboard
from . import vehicle as vehicle_mod
from .avoidance import (
    AvoidanceConfig,
    ExpectedLossPolicy,
    NeverAvoidPolicy,
    OraclePolicy,
    Policy,
    SingleBeamReactionPolicy,
    TrajectoryTable,
    yaw_rate_command,
)
from .mapping import DEFAULT_PRIOR, MeasurementModel, bayes_update, grid_for_sonar
from .mapping.motion import TransitionOperator, sector_rotation, translation_operator
from .sonar import ARC_POINTS, Sonar, _strip_share, preset, simulator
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

OUTCOMES = ("goal", "collision", "left_area", "timeout")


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
    _translation: object = field(repr=False)
    _operators: dict = field(init=False, default_factory=dict, repr=False)
    # caches, never shared by dataclasses.replace copies (init=False)
    _constants: weakref.WeakKeyDictionary = field(init=False, repr=False,
                                                  default_factory=weakref.WeakKeyDictionary)
    _onboards: weakref.WeakKeyDictionary = field(init=False, repr=False,
                                                 default_factory=weakref.WeakKeyDictionary)
    _loop_arguments: list = field(init=False, repr=False, default_factory=list)
    _motion: list = field(init=False, repr=False, default_factory=list)

    @classmethod
    def build(cls, sonar: Sonar, *, world: WorldConfig | None = None,
              truth: Environment | None = None, estimate: Environment | None = None,
              vehicle: VehicleConfig | None = None, avoidance: AvoidanceConfig | None = None,
              cell_multiple: int = 1, prior: float = DEFAULT_PRIOR,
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
                              prior=prior)
        measurement = MeasurementModel(grid, simulator(sonar, estimate),
                                       target_strength_db=ts_assumed)
        translation, trajectories = _motion_tables(grid, sonar.ping_interval_s, vehicle,
                                                   avoidance, seed)
        return cls(sonar, world, truth, estimate, vehicle, avoidance, ts_true, ts_assumed, grid,
                   measurement, trajectories, translation)

    # -- pieces used by the loop ------------------------------------------------------

    @property
    def simulator(self):
        return simulator(self.sonar, self.truth)

    def yaw_level(self, yaw_rate_rad_s: float) -> int:
        """Index of the quantised yaw-rate level nearest a command."""
        limit = self.vehicle.max_turn_rate_rad_s
        frac = (yaw_rate_rad_s + limit) / (2.0 * limit)
        return int(round(min(max(frac, 0.0), 1.0) * (YAW_LEVELS - 1)))

    def level_yaw_rate(self, level: int) -> float:
        limit = self.vehicle.max_turn_rate_rad_s
        return -limit + 2.0 * limit * level / (YAW_LEVELS - 1)

    def operator(self, level: int) -> TransitionOperator:
        """Transition operator for one quantised yaw-rate level (built on first use)."""
        op = self._operators.get(level)
        if op is None:
            rotation = sector_rotation(self.grid, self.sonar.ping_interval_s,
                                       self.level_yaw_rate(level),
                                       self.vehicle.assumed_yaw_rate_std_rad_s)
            op = TransitionOperator.from_factors(rotation, self._translation, self.grid.prior,
                                                 self.grid.shape)
            self._operators[level] = op
        return op

    def initial_belief(self) -> np.ndarray:
        """The uniform prior, except cells inside the blanking range, which are known clear.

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
            return ExpectedLossPolicy(self.avoidance, self.trajectories, surge_m_s=v.surge_m_s)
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


@dataclass
class EpisodeResult:
    """What happened in one episode, and (optionally) how.

    ``first_detection_range_m`` holds, per obstacle, the range at which the
    cell containing its near side was first believed occupied (p > 0.5), NaN
    if never (or if the policy uses no sonar).
    """

    outcome: str
    time_s: float
    path_length_m: float
    closest_approach_m: float
    interventions: int
    pings: int
    first_detection_range_m: np.ndarray
    history: dict | None = None

    @property
    def collided(self) -> bool:
        return self.outcome == "collision"


_TABLES: dict = {}
"""Translation operators and trajectory tables of recent scenarios, by the values they depend on."""

_TABLES_KEPT = 16
"""How many :data:`_TABLES` entries a process keeps (~1–2 MB each)."""

_TABLES_LOCK = threading.Lock()


def _motion_tables(grid, interval_s: float, vehicle: VehicleConfig, avoidance: AvoidanceConfig,
                   seed: int) -> tuple:
    """(translation operator, trajectory table) of a scenario, built once per distinct inputs.

    Most settings of an experiment (obstacle count or size, the true surge or
    yaw-rate bias) leave the grid, the assumed motion and the avoidance
    configuration unchanged, and these two take most of a scenario's ~1 s
    build; they depend on nothing else (the Monte Carlo of the trajectories has
    its own seed), and both are only read afterwards.
    """
    key = (grid.sector_edges_rad.tobytes(), grid.cell_length_m, grid.n_rings, grid.prior,
           float(interval_s), vehicle.surge_m_s, vehicle.assumed_surge_std_m_s,
           vehicle.max_turn_rate_rad_s, vehicle.assumed_yaw_rate_std_rad_s, vehicle.radius_m,
           avoidance, int(seed))
    with _TABLES_LOCK:
        tables = _TABLES.get(key)
    if tables is None:
        translation = translation_operator(grid, interval_s, vehicle.surge_m_s,
                                           vehicle.assumed_surge_std_m_s)
        rng = np.random.default_rng(np.random.SeedSequence([seed, 0x7A11]))
        trajectories = TrajectoryTable.build(
            grid, avoidance, surge_m_s=vehicle.surge_m_s,
            surge_std_m_s=vehicle.assumed_surge_std_m_s,
            max_turn_rate_rad_s=vehicle.max_turn_rate_rad_s,
            yaw_rate_std_rad_s=vehicle.assumed_yaw_rate_std_rad_s,
            disc_radius_m=vehicle.radius_m + avoidance.safety_margin_m, rng=rng)
        for array in (trajectories.q, trajectories.outside_area_m2, trajectories.progress_m,
                      trajectories.errors_rad, translation.data,
                      translation.indices, translation.indptr):
            array.flags.writeable = False           # shared by every scenario that reuses them
        with _TABLES_LOCK:                          # threads may build scenarios at once
            while len(_TABLES) >= _TABLES_KEPT:
                _TABLES.pop(next(iter(_TABLES)))    # the oldest
            tables = _TABLES.setdefault(key, (translation, trajectories))
    return tables


def run_episode(scenario: Scenario, policy: Policy, obstacles: Obstacles,
                sensor_rng: np.random.Generator, motion_rng: np.random.Generator,
                *, record: bool = False, compiled: bool | None = None) -> EpisodeResult:
    """Run one episode of ``policy`` in ``scenario`` on the map ``obstacles``.

    ``sensor_rng`` draws the sonar fluctuations, ``motion_rng`` the vehicle's
    navigation noise: separate streams so that the same map and seeds give the
    same episode, and sensor noise does not perturb the motion noise.

    ``compiled``: run the loop compiled (:mod:`fewbeam._engine`, needs numba;
    the same episode, several times faster), or in Python (the reference, and
    the only loop that can ``record`` a history).  None: compiled when
    available and not recording.
    """
    if compiled is None:
        compiled = (_engine.AVAILABLE and not record
                    and type(policy) in onboard.COMPILED_POLICIES)
    if compiled:
        if record:
            raise ValueError("record=True needs the Python loop (compiled=False)")
        if not _engine.AVAILABLE:
            raise RuntimeError("the compiled episode loop needs numba: "
                               "pip install \"fewbeam[fast]\"")
        return _run_compiled(scenario, policy, obstacles, sensor_rng, motion_rng)
    sim = scenario.simulator
    grid = scenario.grid
    world, vcfg = scenario.world, scenario.vehicle
    interval = scenario.sonar.ping_interval_s
    pose = world.start
    belief = scenario.initial_belief() if policy.needs_sonar else None
    policy.reset()
    detected = np.full(obstacles.count, np.nan)
    near = obstacles.radius_m
    contact = obstacles.radius_m + vcfg.radius_m
    closest = math.inf
    path = 0.0
    interventions = 0
    level = None
    history = {"time_s": [], "pose": [], "belief": [], "ping": [], "action": [],
               "positions": []} if record else None
    t = 0.0
    pings = 0
    outcome = "timeout"
    while t < scenario.time_limit_s:
        if policy.needs_sonar:
            ping = sim.ping(pose, obstacles, sensor_rng)
            if level is not None:
                belief = scenario.operator(level).predict(belief)
            belief = bayes_update(belief, scenario.measurement.llr_from_intensity(ping.intensity))
            if obstacles.count:
                _note_detections(grid, belief, pose, obstacles, near, detected)
        pings += 1
        decision = policy.decide(belief=belief, pose=pose, obstacles=obstacles)
        interventions += decision.intervened
        command = yaw_rate_command(policy.actions[decision.action], pose.heading_rad,
                                   scenario.avoidance, vcfg.max_turn_rate_rad_s)
        level = scenario.yaw_level(command)
        command = scenario.level_yaw_rate(level)
        if record:
            history["time_s"].append(t)
            history["pose"].append(pose)
            history["belief"].append(None if belief is None else belief.copy())
            history["ping"].append(ping if policy.needs_sonar else None)
            history["action"].append(decision.name)
        pose, positions, travelled = vehicle_mod.step(pose, command, vcfg, interval, motion_rng)
        path += travelled
        t += interval
        if record:
            history["positions"].append(positions)
        if obstacles.count:
            gaps = (np.hypot(positions[:, 0:1] - obstacles.x_m, positions[:, 1:2] - obstacles.y_m)
                    - contact)
            closest = min(closest, float(gaps.min()))
            if closest < 0.0:
                outcome = "collision"
                break
        if pose.x_m >= world.length_m:
            outcome = "goal"
            break
        if not (0.0 <= pose.y_m <= world.width_m) or pose.x_m < 0.0:
            outcome = "left_area"
            break
    return EpisodeResult(outcome, t, path, closest, interventions, pings, detected, history)


def _run_compiled(scenario, policy, obstacles, sensor_rng, motion_rng) -> EpisodeResult:
    # the loop's own onboard state (onboard.loop_state) per policy object: policies are not
    # shared between concurrent episodes (the Python policies keep an encounter side too)
    state = scenario._onboards.get(policy)
    if state is None:
        state = scenario._onboards[policy] = onboard.loop_state(scenario, policy)
    if not scenario._loop_arguments:
        scenario._loop_arguments.append(_compiled_arguments(scenario))
    head, sensing = scenario._loop_arguments[0]
    if obstacles.count:
        lateral, sag = obstacles.visible_width_points(ARC_POINTS)
        share = _strip_share(obstacles)
    else:
        lateral = sag = np.zeros((0, ARC_POINTS))
        share = np.zeros(0)
    code, t, path, closest, interventions, pings, detected = _engine.episode(
        state, *head, obstacles.x_m, obstacles.y_m, obstacles.radius_m, lateral, sag, share,
        *sensing, sensor_rng, motion_rng)
    return EpisodeResult(OUTCOMES[code], t, path, closest, interventions, pings, detected)


def _compiled_arguments(scenario: Scenario) -> tuple:
    """The compiled loop's constants of a scenario (world, vehicle, simulator, grid) as arrays."""
    world, v = scenario.world, scenario.vehicle
    pose = world.start
    head = (np.array([pose.x_m, pose.y_m, pose.heading_rad], dtype=float), float(world.length_m),
            float(world.width_m), float(scenario.time_limit_s),
            float(scenario.sonar.ping_interval_s), int(v.substeps_per_ping), float(v.surge_m_s),
            float(v.surge_bias_m_s), float(v.surge_noise_m_s), float(v.yaw_rate_bias_rad_s),
            float(v.yaw_rate_noise_rad_s), float(v.radius_m))
    sim, grid = scenario.simulator, scenario.grid
    sensing = (sim.sonar.target_fluctuation == "rayleigh",
               np.ascontiguousarray(sim.background, dtype=float),
               np.ascontiguousarray(sim._amplitude_scale, dtype=float), sim._h_gain_sl,
               float(sim._az_origin), float(sim._az_step), float(sim._absorption_per_m),
               float(sim.bin_edges_m[0]), float(sim.bin_length_m),
               int(sim.sonar.samples_per_resolution),
               np.ascontiguousarray(grid.sector_edges_rad[:, 0], dtype=float),
               np.ascontiguousarray(grid.sector_edges_rad[:, 1], dtype=float),
               float(grid.cell_length_m))
    return head, sensing


def _note_detections(grid, belief, pose, obstacles, near, detected):
    """Record, per obstacle, the range at which its near-side cell first exceeds p = 0.5.

    Plain Python over the (few) obstacles not yet detected: cheaper here than
    a dozen array operations per ping.
    """
    cos_h, sin_h = math.cos(pose.heading_rad), math.sin(pose.heading_rad)
    lows = grid.sector_edges_rad[:, 0].tolist()
    highs = grid.sector_edges_rad[:, 1].tolist()
    length, n_rings = grid.cell_length_m, grid.n_rings
    xs, ys, radii = obstacles.x_m, obstacles.y_m, near
    for i in range(detected.size):
        if detected[i] == detected[i]:          # already recorded (not NaN)
            continue
        dx, dy = xs[i] - pose.x_m, ys[i] - pose.y_m
        forward, left = dx * cos_h + dy * sin_h, dy * cos_h - dx * sin_h
        rng_m = math.sqrt(forward * forward + left * left) - radii[i]   # (as _engine)
        ring = int(rng_m // length)
        if rng_m < 0.0 or ring >= n_rings:
            continue
        azimuth = math.atan2(left, forward)
        j = bisect.bisect_right(lows, azimuth) - 1
        if j >= 0 and azimuth < highs[j] and belief[j, ring] > 0.5:
            detected[i] = rng_m
