"""Design specs: a search space over sonar layouts, the scenario they are judged in, the objectives.

A design spec (TOML) has these keys; every one but ``name`` and ``[space]`` is optional::

    name = "layouts"              # names the search's maps: the same name, the same maps
    description = "..."
    maps = 200                    # paired maps every candidate is run on (the search)
    candidates = 500              # distinct layouts to evaluate (at least; whole generations)
    population = 50               # NSGA-II population: the candidates of one generation
    fresh_maps = 1000             # maps, unseen by the search, for re-evaluating the front
    front_max = 8                 # at most this many front layouts are re-evaluated
    compare = ["single", "three", "three-fan"]   # presets or tables, re-evaluated beside them
    reference = "three"           # the layout the front is tested against (of ``compare``)
    cost = "beams"                # the second objective: "beams" or "aperture" (cm², all faces)
    base_sonar = "three"          # whose transmit/receive settings every candidate shares
    [space]
    beams = [1, 5]                # beam count: a whole number, or [low, high]
    azimuth_deg = [3.0, 45.0]     # off-axis beams' azimuth (mirrored pairs); [low, high]
    azimuth_step_deg = 1.0
    horizontal_width_deg = [5.0, 30.0]
    vertical_width_deg = [5.0, 30.0]
    width_step_deg = 1.0
    family = ["piston"]           # aperture families to choose from
    frequency_khz = 200.0         # a number (fixed) or [low, high]
    frequency_step_khz = 10.0
    [world] [environment] [estimate] [vehicle] [avoidance]   # as in experiment files

A layout is symmetric about the vehicle's axis: with an odd beam count a
centre beam on the axis, and mirrored pairs at ± their azimuth, each pair
with its own widths.  Every candidate has the same parameters (those of the
largest count; a smaller count ignores its outer pairs), which is what a
genetic sampler's crossover needs.  Everything is checked when the spec is
read, with messages that name the key.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

from .._config import ConfigError, load_toml, named_spec
from ..acoustics import FAMILIES
from ..acoustics.seawater import sound_speed
from ..campaign.experiments import SECTIONS, build_settings
from ..sonar import PRESETS, Sonar, load_sonar, preset

COSTS = ("beams", "aperture")
"""Second objectives: the number of beams, or the transducers' total face area (cm²)."""

MAX_BEAMS = 7
"""Largest beam count a space may ask for (the measurement model holds any number; the
episode's cost grows with it: 25 ms an episode at 5 beams, against 8 at 3)."""

_TOP_KEYS = {"name", "description", "maps", "candidates", "population", "fresh_maps",
             "front_max", "compare", "reference", "cost", "base_sonar", "space", *SECTIONS}

_SPACE_KEYS = {"beams", "azimuth_deg", "azimuth_step_deg", "horizontal_width_deg",
               "vertical_width_deg", "width_step_deg", "family", "frequency_khz",
               "frequency_step_khz"}

_SPACE_DEFAULTS = {"beams": [1, 5], "azimuth_deg": [3.0, 45.0], "azimuth_step_deg": 1.0,
                   "horizontal_width_deg": [5.0, 30.0], "vertical_width_deg": [5.0, 30.0],
                   "width_step_deg": 1.0, "family": ["piston"], "frequency_khz": 200.0,
                   "frequency_step_khz": 10.0}

_LIMITS = {"azimuth_deg": (0.0, 90.0), "horizontal_width_deg": (1.0, 90.0),
           "vertical_width_deg": (1.0, 90.0), "frequency_khz": (10.0, 1000.0)}
"""Allowed [low, high] of each numeric range (azimuth open at 0: the axis is the centre
beam's)."""


@dataclass(frozen=True)
class Span:
    """A numeric parameter: fixed (low == high) or searched on a grid of ``step``."""

    low: float
    high: float
    step: float

    @property
    def fixed(self) -> bool:
        return self.low == self.high

    def values(self) -> int:
        """How many grid values the parameter can take."""
        return 1 if self.fixed else int(math.floor((self.high - self.low) / self.step + 1e-9)) + 1


@dataclass(frozen=True)
class Space:
    """The layouts a search may propose (see the module docstring)."""

    beams: tuple[int, int]
    azimuth: Span
    horizontal: Span
    vertical: Span
    families: tuple[str, ...]
    frequency: Span

    @property
    def max_pairs(self) -> int:
        return self.beams[1] // 2

    @property
    def has_centre(self) -> bool:
        return any(n % 2 for n in range(self.beams[0], self.beams[1] + 1))

    def parameters(self) -> dict:
        """{name: Optuna distribution} of every parameter that is not fixed, in a fixed order."""
        from optuna.distributions import (
            CategoricalDistribution,
            FloatDistribution,
            IntDistribution,
        )

        def span(s: Span):
            return FloatDistribution(s.low, s.low + (s.values() - 1) * s.step, step=s.step)

        out = {}
        if self.beams[0] != self.beams[1]:
            out["beams"] = IntDistribution(*self.beams)
        if not self.frequency.fixed:
            out["frequency_khz"] = span(self.frequency)
        if len(self.families) > 1:
            out["family"] = CategoricalDistribution(self.families)
        widths = [("horizontal_width_deg", self.horizontal), ("vertical_width_deg", self.vertical)]
        if self.has_centre:
            for name, s in widths:
                if not s.fixed:
                    out[f"centre_{name}"] = span(s)
        for k in range(1, self.max_pairs + 1):
            for name, s in [("azimuth_deg", self.azimuth), *widths]:
                if not s.fixed:
                    out[f"pair{k}_{name}"] = span(s)
        return out

    def layout(self, params: dict, base: Sonar) -> dict:
        """The sonar table (for :func:`fewbeam.sonar.load_sonar`) of one point of the space.

        Pairs are sorted by azimuth (innermost first), so layouts that differ only in
        the order of their pairs are the same table.
        """
        def get(name: str, s: Span) -> float:
            return float(params[name]) if name in params else float(s.low)

        n = int(params.get("beams", self.beams[0]))
        family = str(params.get("family", self.families[0]))
        level = base.beams[0].width_level_db
        beams = []
        if n % 2:
            beams.append({"name": "centre", "azimuth_deg": 0.0,
                          "horizontal_width_deg": get("centre_horizontal_width_deg",
                                                      self.horizontal),
                          "vertical_width_deg": get("centre_vertical_width_deg", self.vertical),
                          "width_level_db": level, "family": family})
        pairs = sorted((get(f"pair{k}_azimuth_deg", self.azimuth),
                        get(f"pair{k}_horizontal_width_deg", self.horizontal),
                        get(f"pair{k}_vertical_width_deg", self.vertical))
                       for k in range(1, n // 2 + 1))
        for k, (azimuth, h, v) in enumerate(pairs, start=1):
            for side, sign in (("port", 1.0), ("starboard", -1.0)):
                beams.append({"name": f"{side}-{k}", "azimuth_deg": sign * azimuth,
                              "horizontal_width_deg": h, "vertical_width_deg": v,
                              "width_level_db": level, "family": family})
        beams.sort(key=lambda b: -b["azimuth_deg"])          # port to starboard
        table = shared_settings(base)
        table["frequency_hz"] = 1e3 * get("frequency_khz", self.frequency)
        table["beams"] = beams
        return table


@dataclass(frozen=True, eq=False)
class DesignSpec:
    """A loaded, validated design spec (see the module docstring)."""

    name: str
    description: str
    maps: int
    candidates: int
    population: int
    fresh_maps: int
    front_max: int
    compare: tuple[Sonar, ...]
    compare_source: tuple
    reference: str
    cost: str
    base_sonar: Sonar
    space: Space
    scenario: dict
    """The experiment-file sections ([world], …) every candidate is run in."""
    source: dict
    where: str = ""

    @property
    def setting(self):
        """The one setting (world, seas, vehicle, avoidance) of the scenario."""
        return build_settings(self.scenario, where=self.where)[0]

    def layout(self, params: dict) -> dict:
        return self.space.layout(params, self.base_sonar)

    def cost_of(self, sonar: Sonar) -> float:
        """The second objective of a sonar (:data:`COSTS`)."""
        if self.cost == "beams":
            return float(sonar.n_beams)
        return aperture_cm2(sonar, self.setting.estimate)


def aperture_cm2(sonar: Sonar, environment) -> float:
    """The transducers' total face area, cm²: what a beam's width costs in ceramic.

    A beam's nondimensional sizes are k·a (piston: semi-axes a) or k·L/2
    (rectangle: sides L) with k = 2πf/c, so a narrower beam or a lower
    frequency needs a larger face: π·a_h·a_v for an (elliptical) piston,
    L_h·L_v for a rectangle (c from the estimated sea at the vehicle's depth).
    """
    c = float(sound_speed(environment.temperature_c, environment.salinity_ppt,
                          environment.depth_m))
    k = 2.0 * math.pi * sonar.frequency_hz / c
    total = 0.0
    for b in sonar.beams:
        a_h, a_v = b.size_h / k, b.size_v / k
        total += math.pi * a_h * a_v if b.family == "piston" else 4.0 * a_h * a_v
    return 1e4 * total


def layout_key(sonar: Sonar) -> str:
    """A short name of a layout that is the same for equal layouts whatever they are called."""
    text = repr(Sonar(**{**sonar_fields(sonar), "name": ""}))
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def sonar_fields(sonar: Sonar) -> dict:
    import dataclasses

    return {f.name: getattr(sonar, f.name) for f in dataclasses.fields(sonar) if f.init}


def shared_settings(base: Sonar) -> dict:
    """The transmit/receive settings of ``base`` as a sonar table, without its beams."""
    out = {}
    for key, value in sonar_fields(base).items():
        if key in ("beams", "name") or value is None:
            continue
        out[key] = value
    out["name"] = "candidate"
    return out


def load_design(spec: str | Path | dict) -> DesignSpec:
    """A design spec from a TOML path or a table (refused with a message naming the key)."""
    if isinstance(spec, dict):
        return _build(spec, where=str(spec.get("name", "design")))
    return _build(load_toml(spec), where=str(spec))


def whole_number(where: str, key: str, value, low: int) -> int:
    """``value`` if it is a whole number ≥ ``low``; otherwise refused, naming ``key``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ConfigError(f"{where}: {key} = {value!r}: expected a whole number ≥ {low}")
    return value


def _number(where: str, key: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where}: {key} = {value!r}: expected a number")
    return float(value)


def _span(where: str, space: dict, key: str, step_key: str) -> Span:
    value = space[key]
    label = f"space.{key}"
    if isinstance(value, list):
        if len(value) != 2:
            raise ConfigError(f"{where}: {label} = {value!r}: expected a number or [low, high]")
        low, high = (_number(where, label, v) for v in value)
        if low > high:
            raise ConfigError(f"{where}: {label} = {value!r}: inverted bounds (low > high)")
    else:
        low = high = _number(where, label, value)
    lo, hi = _LIMITS[key]
    if low < lo or high > hi or (key == "azimuth_deg" and low <= 0.0):
        raise ConfigError(f"{where}: {label} = {value!r} is outside the allowed range "
                          f"{'(' if key == 'azimuth_deg' else '['}{lo:g}, {hi:g}]")
    step = _number(where, f"space.{step_key}", space[step_key])
    if step <= 0.0:
        raise ConfigError(f"{where}: space.{step_key} = {step!r}: expected a number > 0")
    return Span(low, high, step)


def _space(where: str, data) -> Space:
    if data is None or data == {}:
        raise ConfigError(f"{where}: [space]: an empty space; give the parameters to search, "
                          f"among {', '.join(sorted(_SPACE_KEYS))}")
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: [space]: expected a table")
    unknown = set(data) - _SPACE_KEYS
    if unknown:
        raise ConfigError(f"{where}: [space]: unknown parameter {sorted(unknown)[0]!r}; allowed: "
                          f"{', '.join(sorted(_SPACE_KEYS))}")
    space = {**_SPACE_DEFAULTS, **data}
    beams = space["beams"]
    if isinstance(beams, list):
        if len(beams) != 2:
            raise ConfigError(f"{where}: space.beams = {beams!r}: expected a whole number or "
                              "[low, high]")
        low, high = (whole_number(where, "space.beams", b, 1) for b in beams)
        if low > high:
            raise ConfigError(f"{where}: space.beams = {beams!r}: inverted bounds (low > high)")
    else:
        low = high = whole_number(where, "space.beams", beams, 1)
    if high > MAX_BEAMS:
        raise ConfigError(f"{where}: space.beams = {beams!r}: at most {MAX_BEAMS} beams")
    families = space["family"]
    families = [families] if isinstance(families, str) else families
    if not isinstance(families, list) or not families:
        raise ConfigError(f"{where}: space.family = {space['family']!r}: an empty choice; "
                          f"expected one or more of {', '.join(FAMILIES)}")
    for f in families:
        if f not in FAMILIES:
            raise ConfigError(f"{where}: space.family: {f!r} is not one of "
                              f"{', '.join(FAMILIES)}")
    if len(set(families)) != len(families):
        raise ConfigError(f"{where}: space.family: each family may be listed once")
    out = Space((low, high), _span(where, space, "azimuth_deg", "azimuth_step_deg"),
                _span(where, space, "horizontal_width_deg", "width_step_deg"),
                _span(where, space, "vertical_width_deg", "width_step_deg"),
                tuple(families), _span(where, space, "frequency_khz", "frequency_step_khz"))
    if not out.parameters():
        raise ConfigError(f"{where}: [space]: an empty space: every parameter is fixed, so there "
                          "is one layout and nothing to search")
    return out


def _build(data: dict, *, where: str) -> DesignSpec:
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a table")
    if "vary" in data:
        raise ConfigError(f"{where}: [vary]: a design is judged in one setting; fix its "
                          "values in [world], [environment], … instead")
    name = named_spec(data, _TOP_KEYS, where=where)
    maps = whole_number(where, "maps", data.get("maps", 200), 1)
    candidates = whole_number(where, "candidates", data.get("candidates", 500), 1)
    population = whole_number(where, "population", data.get("population", 50), 2)
    fresh = whole_number(where, "fresh_maps", data.get("fresh_maps", 1000), 1)
    front_max = whole_number(where, "front_max", data.get("front_max", 8), 1)
    cost = data.get("cost", "beams")
    if cost not in COSTS:
        raise ConfigError(f"{where}: cost = {cost!r}: expected one of {', '.join(COSTS)}")
    base_spec = data.get("base_sonar", "three")
    if not isinstance(base_spec, str) or base_spec not in PRESETS:
        raise ConfigError(f"{where}: base_sonar = {base_spec!r}: expected a preset "
                          f"({', '.join(PRESETS)})")
    compare_source = data.get("compare", ["single", "three", "three-fan"])
    if not isinstance(compare_source, list) or not compare_source:
        raise ConfigError(f"{where}: compare = {compare_source!r}: expected a non-empty list "
                          f"of presets ({', '.join(PRESETS)}), sonar .toml files or tables")
    try:
        compare = tuple(load_sonar(s) for s in compare_source)
    except ConfigError as err:
        raise ConfigError(f"{where}: compare: {err}") from None
    names = [s.name for s in compare]
    if len(set(names)) != len(names):
        raise ConfigError(f"{where}: compare: names must be distinct, got {', '.join(names)}")
    reference = data.get("reference", "three" if "three" in names else names[0])
    if reference not in names:
        raise ConfigError(f"{where}: reference = {reference!r}: expected the name of one of "
                          f"compare ({', '.join(names)})")
    space = _space(where, data.get("space"))
    scenario = {key: data[key] for key in SECTIONS if key in data}
    build_settings(scenario, where=where)            # refuses a bad [world], … now
    source = json.loads(json.dumps(data, sort_keys=True, default=str))
    return DesignSpec(name, str(data.get("description", "")), maps, candidates, population,
                      fresh, front_max, compare, tuple(compare_source), reference, cost,
                      preset(base_spec), space, scenario, source, where)


__all__ = ["COSTS", "MAX_BEAMS", "DesignSpec", "Space", "Span", "aperture_cm2", "layout_key",
           "load_design", "shared_settings", "sonar_fields", "whole_number"]
