"""Experiments as data: a named grid of settings × paired runs.

An experiment file (TOML) has these keys; every one but ``name`` is optional::

    name = "density"                 # also the key of its rows in the store
    description = "..."
    runs = 1000                      # paired maps per setting
    sonars = ["single", "three", "three-fan"]   # presets, TOML paths, or inline tables
    policies = ["auto", "never-avoid", "oracle"]
    [world]        # WorldConfig fields          (the base setting)
    [environment]  # the true Environment
    [estimate]     # what the vehicle believes (default: the truth)
    [vehicle]      # VehicleConfig fields
    [avoidance]    # AvoidanceConfig fields
    [vary]         # "section.key" = [values, ...]; the settings are their product

Sonar-dependent policies (``auto``, ``expected-loss``, ``single-beam-reaction``)
run once per sonar; the baselines (``never-avoid``, ``oracle``) once per map.
Every setting is built when the file is read, so a bad key or value is
refused at once with a message that names it.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from .._config import ConfigError, build, load_toml, named_spec
from ..avoidance import AvoidanceConfig
from ..scenario import POLICIES
from ..sonar import PRESETS, Sonar, load_sonar
from ..vehicle import VehicleConfig
from ..world import Environment, WorldConfig

SECTIONS = {"world": WorldConfig, "environment": Environment, "estimate": Environment,
            "vehicle": VehicleConfig, "avoidance": AvoidanceConfig}
"""Configuration sections an experiment may set or vary."""

BASELINES = ("never-avoid", "oracle")
"""Policies that do not use the sonar: run once per map, stored with sonar "-"."""

DEFAULT_SONARS = ("single", "three", "three-fan")
DEFAULT_POLICIES = ("auto", "never-avoid", "oracle")
"""What an experiment file that does not list ``sonars`` or ``policies`` runs: the one-beam
sonar and both three-beam layouts (conical and fan side beams), each with its own policy, and
the two baselines.  The report compares every sonar with the first one listed."""

_TOP_KEYS = {"name", "description", "runs", "sonars", "policies", "vary", *SECTIONS}


@dataclass(frozen=True)
class Setting:
    """One point of an experiment's grid: its index, label and built configurations."""

    index: int
    label: str
    overrides: tuple[tuple[str, object], ...]
    world: WorldConfig
    truth: Environment
    estimate: Environment
    vehicle: VehicleConfig
    avoidance: AvoidanceConfig


@dataclass(frozen=True, eq=False)
class Experiment:
    """A loaded, validated experiment (see the module docstring for the file format)."""

    name: str
    description: str
    runs: int
    sonars: tuple[Sonar, ...]
    policies: tuple[str, ...]
    settings: tuple[Setting, ...]
    source: dict
    where: str = ""
    """Where the experiment came from (its file or built-in name), for messages."""

    @property
    def combos(self) -> tuple[tuple[str, str], ...]:
        """(sonar name, policy) pairs run on every map; baselines use sonar "-"."""
        out = []
        for policy in self.policies:
            if policy in BASELINES:
                out.append(("-", policy))
            else:
                out.extend((s.name, policy) for s in self.sonars)
        return tuple(out)

    def resolved(self, runs: int | None = None) -> dict:
        """A JSON-able description of everything that determines the results."""
        return {"name": self.name, "runs": runs or self.runs, "source": self.source,
                "sonars": [repr(s) for s in self.sonars]}


def load_experiment(spec: str | Path | dict) -> Experiment:
    """An experiment from a built-in name, a TOML path, or a table."""
    if isinstance(spec, dict):
        return _build(spec, where=spec.get("name", "experiment"))
    spec = str(spec)
    if spec in builtin_names():
        path = resources.files("fewbeam") / "data" / "experiments" / f"{spec}.toml"
        with resources.as_file(path) as real:
            return _build(load_toml(real), where=spec)
    path = Path(spec)
    if spec.endswith(".toml") or path.is_file():
        return _build(load_toml(path), where=spec)
    if path.is_dir():
        raise ConfigError(f"{spec}: is a directory; an experiment is a TOML file or one of the "
                          f"built-in names ({', '.join(builtin_names())})")
    raise ConfigError(f"experiment {spec!r} is neither built in ({', '.join(builtin_names())}) "
                      "nor a .toml file")


def builtin_names() -> tuple[str, ...]:
    """Names of the paper's experiments shipped with fewbeam."""
    folder = resources.files("fewbeam") / "data" / "experiments"
    return tuple(sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml")))


def _build(data: dict, *, where: str) -> Experiment:
    name = named_spec(data, _TOP_KEYS, where=where)
    runs = data.get("runs", 1000)
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ConfigError(f"{where}: runs = {runs!r}: expected a whole number ≥ 1")
    sonar_specs = data.get("sonars", list(DEFAULT_SONARS))
    if not isinstance(sonar_specs, list) or not sonar_specs:
        raise ConfigError(f"{where}: sonars = {sonar_specs!r}: expected a non-empty list of "
                          f"presets ({', '.join(PRESETS)}), sonar .toml files or tables")
    sonars = tuple(load_sonar(s) for s in sonar_specs)
    if len({s.name for s in sonars}) != len(sonars):
        raise ConfigError(f"{where}: sonars: sonar names must be distinct, got "
                          f"{', '.join(s.name for s in sonars)}")
    policies = data.get("policies", list(DEFAULT_POLICIES))
    if not isinstance(policies, list) or not policies:
        raise ConfigError(f"{where}: policies = {policies!r}: expected a non-empty list of "
                          f"{', '.join(POLICIES)}")
    for policy in policies:
        if policy not in POLICIES:
            raise ConfigError(f"{where}: policies: {policy!r} is not one of: "
                              f"{', '.join(POLICIES)}")
    if len(set(policies)) != len(policies):
        raise ConfigError(f"{where}: policies: each policy may be listed once, got "
                          f"{', '.join(policies)}")
    policies = tuple(policies)
    settings = build_settings(data, where=where)
    source = json.loads(json.dumps(data, sort_keys=True, default=str))
    return Experiment(name, str(data.get("description", "")), runs, sonars, policies,
                      settings, source, where)


def build_settings(data: dict, *, where: str) -> tuple[Setting, ...]:
    """The settings of an experiment table (its base sections and ``[vary]``), validated.

    What :func:`load_experiment` builds, without the sonars: the report uses it
    on a stored experiment to know each setting's world.
    """
    for key in SECTIONS:
        if not isinstance(data.get(key, {}), dict):
            raise ConfigError(f"{where}: [{key}]: expected a table")
    base = {key: dict(data.get(key, {})) for key in SECTIONS}
    vary = data.get("vary", {})
    if not isinstance(vary, dict):
        raise ConfigError(f"{where}: [vary]: expected a table of \"section.key\" = [values]")
    axes = []
    for path, values in vary.items():
        section, _, key = path.partition(".")
        if section not in SECTIONS or not key:
            raise ConfigError(f"{where}: [vary]: {path!r} must be \"section.key\" with section "
                              f"one of {', '.join(SECTIONS)}")
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{where}: vary.{path!r}: expected a non-empty list of values")
        axes.append((section, key, values))
    settings = []
    for index, combo in enumerate(itertools.product(*[v for _, _, v in axes])):
        tables = {k: dict(v) for k, v in base.items()}
        overrides = []
        for (section, key, _), value in zip(axes, combo, strict=True):
            tables[section][key] = value
            overrides.append((f"{section}.{key}", value))
        label = ", ".join(f"{p} = {v}" for p, v in overrides) or "base"
        here = where if label == "base" else f"{where} [{label}]"
        truth = build(Environment, tables["environment"], where=here, prefix="environment.")
        estimate_table = {**tables["environment"], **tables["estimate"]}
        settings.append(Setting(
            index, label, tuple(overrides),
            build(WorldConfig, tables["world"], where=here, prefix="world."),
            truth,
            build(Environment, estimate_table, where=here, prefix="estimate."),
            build(VehicleConfig, tables["vehicle"], where=here, prefix="vehicle."),
            build(AvoidanceConfig, tables["avoidance"], where=here, prefix="avoidance.")))
    return tuple(settings)
