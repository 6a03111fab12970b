"""Build frozen configuration dataclasses from TOML tables, strictly.

Configuration in fewbeam is frozen dataclasses validated on construction
(``__post_init__``).  This module turns a plain mapping (what ``tomllib``
returns) into such a dataclass and refuses anything it does not understand:

* an unknown key is an error that lists the allowed keys;
* a value of the wrong type is an error that names the key and both types;
* edge units are converted here and nowhere else: a key ``x_deg`` fills the
  field ``x_rad`` and a key ``x_kn`` fills the field ``x_m_s``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tempfile
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path

from ._validate import RangeError
from .units import KNOT_M_S


class ConfigError(ValueError):
    """A configuration value or key that cannot be used; the message names it."""


_EDGE_UNITS = {
    "_deg": ("_rad", math.radians, math.degrees(1.0), "°"),
    "_kn": ("_m_s", lambda v: v * KNOT_M_S, 1.0 / KNOT_M_S, " kn"),
}
"""Edge suffix → (SI suffix, conversion to SI, factor from SI back, unit shown in messages)."""


def named_spec(data: Mapping, allowed, *, where: str) -> str:
    """The ``name`` of a spec's top-level table, after refusing keys not in ``allowed``.

    A :class:`ConfigError` names the first unknown key (and lists the allowed ones), or
    says that ``name`` must be a non-empty string.
    """
    unknown = set(data) - set(allowed)
    if unknown:
        raise ConfigError(f"{where}: unknown key {sorted(unknown)[0]!r}; allowed keys: "
                          f"{', '.join(sorted(allowed))}")
    name = data.get("name")
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{where}: 'name' must be a non-empty string")
    return name


def load_toml(path: str | Path, *, option: str | None = None) -> dict:
    """Read a TOML file; a missing, unreadable or malformed file is a :class:`ConfigError`.

    ``option`` (e.g. ``"--environment"``) prefixes the message, so the user
    learns which of their arguments named the file.
    """
    path = Path(path)
    label = f"{option} {path}" if option else str(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{label}: no such file") from None
    except IsADirectoryError:
        raise ConfigError(f"{label}: is a directory, not a TOML file") from None
    except PermissionError:
        raise ConfigError(f"{label}: permission denied") from None
    except OSError as err:
        raise ConfigError(f"{label}: cannot be read: {err.strerror or err}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{label}: not a text (UTF-8) file") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{label}: not valid TOML: {err}") from None


def build(cls, data: Mapping, *, where: str, prefix: str = ""):
    """Construct dataclass ``cls`` from ``data``; ``where`` (the file) prefixes every message.

    ``prefix`` is the key path of ``data`` inside the file (``"beams[1]."``),
    so messages name keys as the user wrote them.  A value outside its range
    is reported in the unit of the key the user wrote:

    >>> from dataclasses import dataclass
    >>> from fewbeam._validate import check_range
    >>> @dataclass(frozen=True)
    ... class Leg:
    ...     heading_rad: float
    ...     speed_m_s: float = 1.0
    ...     def __post_init__(self):
    ...         check_range("heading_rad", self.heading_rad, -math.pi, math.pi)
    >>> build(Leg, {"heading_deg": 90.0, "speed_kn": 2.0}, where="leg.toml")
    Leg(heading_rad=1.5707963267948966, speed_m_s=1.028888888888889)
    >>> def show(data):
    ...     try:
    ...         build(Leg, data, where="leg.toml", prefix="legs[1].")
    ...     except ConfigError as err:
    ...         print(err)
    >>> show({"heading_deg": 90, "colour": "red"})  # doctest: +ELLIPSIS
    leg.toml: legs[1]: unknown key 'colour'; allowed keys: heading_deg, heading_rad, ...
    >>> show({"heading_deg": 400})
    leg.toml: legs[1].heading_deg = 400° is outside the allowed range [-180, 180]°
    >>> show({"speed_kn": 3})
    leg.toml: legs[1]: missing key 'heading_deg' (or 'heading_rad')
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: {_table(prefix)}expected a table, "
                          f"got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    hints = typing.get_type_hints(cls)
    kwargs, written = {}, {}
    for key, value in data.items():
        name = key
        unit = None
        if key not in fields:
            for suffix, (si_suffix, *_rest) in _EDGE_UNITS.items():
                if key.endswith(suffix) and key[: -len(suffix)] + si_suffix in fields:
                    name, unit = key[: -len(suffix)] + si_suffix, suffix
        if name not in fields:
            raise ConfigError(f"{where}: {_table(prefix)}unknown key {key!r}; allowed keys: "
                              f"{', '.join(_allowed_keys(fields))}")
        if name in kwargs:
            raise ConfigError(f"{where}: {_table(prefix)}{name!r} is given twice (as "
                              f"{written[name][0]!r} and {key!r})")
        value = _coerce(value, hints[name], where=where, name=f"{prefix}{key}")
        kwargs[name] = _EDGE_UNITS[unit][1](value) if unit else value
        written[name] = (key, value, unit)
    missing = [n for n, f in fields.items() if n not in kwargs
               and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    if missing:
        raise ConfigError(f"{where}: {_table(prefix)}missing key "
                          f"{_spellings(missing[0], hints[missing[0]], prefix)}")
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except RangeError as err:
        key, value, unit = written.get(err.name, (err.name, err.value, None))
        if unit is not None:
            _, _, scale, symbol = _EDGE_UNITS[unit]
            message = err.restated(f"{prefix}{key}", value, scale=scale, unit=symbol)
        else:
            message = err.restated(f"{prefix}{key}", err.value)
        raise ConfigError(f"{where}: {message}") from None
    except ValueError as err:
        raise ConfigError(f"{where}: {_table(prefix)}{err}") from None


def _table(prefix: str) -> str:
    """``"beams[1]: "`` for a key path ``"beams[1]."``; empty at the top of a file."""
    return f"{prefix[:-1]}: " if prefix else ""


def _spellings(name: str, hint, prefix: str) -> str:
    """How a missing key may be written: ``'x_deg' (or 'x_rad')``, and for a list of tables
    the TOML that supplies it."""
    text = repr(name)
    for suffix, (si_suffix, *_rest) in _EDGE_UNITS.items():
        if name.endswith(si_suffix):
            text = f"{name[: -len(si_suffix)] + suffix!r} (or {name!r})"
    if typing.get_origin(hint) is tuple and dataclasses.is_dataclass(typing.get_args(hint)[0]):
        text += f" (at least one [[{prefix}{name}]] table)"
    return text


def _allowed_keys(fields) -> list[str]:
    keys = set(fields)
    for name in fields:
        for suffix, (si_suffix, *_rest) in _EDGE_UNITS.items():
            if name.endswith(si_suffix):
                keys.add(name[: -len(si_suffix)] + suffix)
    return sorted(keys)


def _coerce(value, hint, *, where: str, name: str):
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(hint)
        if value is None and type(None) in options:
            return None
        errors = []
        for option in options:
            if option is type(None):
                continue
            try:
                return _coerce(value, option, where=where, name=name)
            except ConfigError as err:
                errors.append(str(err))
        raise ConfigError(errors[0])
    if origin is tuple:
        (item, *_rest) = typing.get_args(hint)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: {name}: expected a list, got {type(value).__name__}")
        return tuple(_coerce(v, item, where=where, name=f"{name}[{i}]")
                     for i, v in enumerate(value))
    if dataclasses.is_dataclass(hint):
        if isinstance(value, hint):
            return value
        return build(hint, value, where=where, prefix=f"{name}.")
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: {name}: expected a number, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: {name}: expected a whole number, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: {name}: expected true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: {name}: expected a string, got {value!r}")
        return value
    raise ConfigError(f"{where}: {name}: unsupported field type {hint!r}")  # pragma: no cover


def check_output_directory(path: str | Path, *, option: str = "--out",
                           label: str | None = None) -> Path:
    """Refuse, without creating anything, an output directory that cannot be used.

    It must be an existing, writable directory, or a path whose nearest
    existing ancestor is a writable directory (it is created later, when the
    work starts).  Writability is probed with a temporary entry that is
    removed at once, so the check holds for root and read-only file systems too.
    Messages start with ``label`` (default: ``"{option} {path}"``).
    """
    path = Path(path)
    label = label or f"{option} {path}"
    if path.exists():
        if not path.is_dir():
            raise ConfigError(f"{label}: is a file, not a directory")
        try:
            with tempfile.TemporaryFile(dir=path):
                pass
        except OSError as err:
            raise ConfigError(f"{label}: cannot write in this directory "
                              f"({(err.strerror or str(err)).lower()})") from None
        return path
    if path.is_symlink():
        raise ConfigError(f"{label}: is a symbolic link to nothing")
    ancestor = next((p for p in path.absolute().parents if p.exists()), None)
    if ancestor is None or not ancestor.is_dir():
        raise ConfigError(f"{label}: cannot be created: {ancestor} is a file, not a directory")
    try:
        os.rmdir(tempfile.mkdtemp(dir=ancestor, prefix=".fewbeam-probe-"))
    except OSError as err:
        raise ConfigError(f"{label}: cannot be created in {ancestor} "
                          f"({(err.strerror or str(err)).lower()})") from None
    return path
