"""Loading and validating the YAML files of ``config/``.

Every tunable of the project lives in ``config/`` with its unit and provenance. Files are checked
against a schema before anything runs: a bad value stops with a :class:`ConfigError` that names the
file, the key, the value and what is allowed, never a traceback.

Schemas are plain dicts of key → :class:`Num`, :class:`Vec`, :class:`Choice`, :class:`Flag`,
:class:`Text` or a nested schema dict.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import yaml

from .model import VehicleParams

CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"


class ConfigError(ValueError):
    """A configuration file or value that cannot be used; the message is meant for the user as is."""


@dataclass(frozen=True)
class Num:
    """A real (or, with ``integer``, whole) number in a range; ``open`` bounds exclude their end."""

    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    integer: bool = False
    unit: str = ""

    def describe(self) -> str:
        left = "(" if self.lo_open or self.lo == -math.inf else "["
        right = ")" if self.hi_open or self.hi == math.inf else "]"
        kind = "a whole number" if self.integer else "a number"
        return f"{kind} in {left}{_fmt(self.lo)}, {_fmt(self.hi)}{right}" + (f" {self.unit}" if self.unit else "")

    def check(self, value: Any) -> float | int | None:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return None
        if self.integer and not (isinstance(value, int) or float(value).is_integer()):
            return None
        v = float(value)
        if math.isnan(v):
            return None
        if v < self.lo or v > self.hi or (self.lo_open and v == self.lo) or (self.hi_open and v == self.hi):
            return None
        return int(v) if self.integer else v


@dataclass(frozen=True)
class Vec:
    """A list of exactly ``n`` numbers, each one an ``item``."""

    n: int
    item: Num

    def describe(self) -> str:
        return f"a list of {self.n} numbers, each {self.item.describe()}"

    def check(self, value: Any) -> tuple | None:
        if not isinstance(value, (list, tuple)) or len(value) != self.n:
            return None
        out = tuple(self.item.check(v) for v in value)
        return None if any(v is None for v in out) else out


@dataclass(frozen=True)
class Choice:
    options: tuple[str, ...]

    def describe(self) -> str:
        return "one of " + ", ".join(repr(o) for o in self.options)

    def check(self, value: Any) -> str | None:
        return value if isinstance(value, str) and value in self.options else None


@dataclass(frozen=True)
class Flag:
    def describe(self) -> str:
        return "true or false"

    def check(self, value: Any) -> bool | None:
        return value if isinstance(value, bool) else None


@dataclass(frozen=True)
class Text:
    def describe(self) -> str:
        return "a string"

    def check(self, value: Any) -> str | None:
        return value if isinstance(value, str) else None


def _printable(key: str) -> str:
    """A key as it can be shown on one line: control characters (a YAML key may hold any) escaped."""
    return key if key.isprintable() else key.encode("unicode_escape").decode("ascii")


def _fmt(x: float) -> str:
    return "inf" if x == math.inf else "-inf" if x == -math.inf else f"{x:g}"


def validate(data: Any, schema: Mapping[str, Any], source: str, prefix: str = "",
             required: bool = True) -> dict[str, Any]:
    """``data`` checked against ``schema``; every key of the schema is required unless ``required`` is False."""
    if not isinstance(data, Mapping):
        where = f"key '{prefix.rstrip('.')}'" if prefix else "the top level"
        raise ConfigError(f"{source}: {where} must be a mapping of keys to values, got {data!r}")
    unknown = sorted(str(k) for k in set(data) - set(schema))
    if unknown:
        key = _printable(unknown[0])
        raise ConfigError(f"{source}: unknown key '{prefix}{key}'; allowed keys: {', '.join(prefix + k for k in schema)}")
    out: dict[str, Any] = {}
    for key, spec in schema.items():
        name = prefix + key
        if key not in data:
            if required:
                raise ConfigError(f"{source}: missing key '{name}' ({_describe(spec)})")
            continue
        value = data[key]
        if isinstance(spec, Mapping):
            out[key] = validate(value, spec, source, name + ".", required)
            continue
        checked = spec.check(value)
        if checked is None:
            raise ConfigError(f"{source}: key '{name}' = {value!r} is not allowed: expected {spec.describe()}")
        out[key] = checked
    return out


def _describe(spec: Any) -> str:
    return "a mapping" if isinstance(spec, Mapping) else spec.describe()


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader, except that a key given twice is an error instead of last-one-wins."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                duplicate = key in seen
            except TypeError:  # unhashable key: the base class reports it
                break
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    None, None, f"key '{key}' is given twice", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep)


def load_yaml(path: Path | str) -> dict[str, Any]:
    """The mapping in a YAML file, or a ConfigError saying why there is none."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such configuration file") from None
    except UnicodeDecodeError as e:
        raise ConfigError(f"{p}: not UTF-8 text (byte {e.start})") from None
    except OSError as e:
        raise ConfigError(f"{p}: cannot read: {e.strerror}") from None
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = " ".join(str(getattr(e, "problem", None) or e).split())
        raise ConfigError(f"{p}: not valid YAML{where}: {problem}") from None
    except RecursionError:
        raise ConfigError(f"{p}: not usable YAML: nested too deeply") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: expected a mapping of keys to values at the top level")
    return data


def config_path(kind: str, name_or_path: str) -> Path:
    """A bundled file by name (``config/<kind>/<name>.yaml``) or a user's file by path."""
    if name_or_path.endswith((".yaml", ".yml")) or "/" in name_or_path:
        return Path(name_or_path)
    path = CONFIG_DIR / kind / f"{name_or_path}.yaml" if kind else CONFIG_DIR / f"{name_or_path}.yaml"
    if not path.exists():
        avail = sorted(q.stem for q in path.parent.glob("*.yaml"))
        raise ConfigError(f"no {kind or 'configuration'} named '{name_or_path}'; available: {', '.join(avail) or 'none'}")
    return path


def deep_merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with the keys of ``override`` replacing its own, recursively for nested mappings."""
    out = dict(base)
    for k, v in override.items():
        out[k] = deep_merge(out[k], v) if isinstance(v, Mapping) and isinstance(out.get(k), Mapping) else v
    return out


def with_overrides(data: Mapping[str, Any], path: Path | str,
                   overrides: Mapping[str, Any] | None) -> tuple[dict[str, Any], str]:
    """A file's mapping with a ``--config`` file's section merged over it, and the source name that
    error messages quote (it says when overrides took part)."""
    if not overrides:
        return dict(data), str(path)
    return deep_merge(data, overrides), f"{path} (with overrides)"


OVERRIDE_SECTIONS = ("vehicle", "ptfsmc", "pttsmm", "pid", "scenario", "offboard", "land_detector", "sensors",
                     "provenance")
"""``provenance`` is used by no controller: where a preset came from (quadfo-mav tune writes it; checked by
:func:`quadfo_mav.tuning.preset.check_provenance`)."""


def load_overrides(path: Path | str | None) -> dict[str, dict[str, Any]]:
    """A user's ``--config`` file: partial sections (vehicle, a controller, scenario, offboard, land_detector,
    sensors) that replace the bundled values key by key, and ``provenance`` (ignored). Each section is validated
    later against its full schema."""
    if path is None:
        return {}
    data = load_yaml(path)
    for key, value in data.items():
        if key not in OVERRIDE_SECTIONS:
            raise ConfigError(f"{path}: unknown section '{_printable(str(key))}' (an unknown key at the top level); "
                              f"allowed sections: {', '.join(OVERRIDE_SECTIONS)}")
        if not isinstance(value, dict):
            raise ConfigError(f"{path}: section '{key}' must be a mapping of keys to values, got {value!r}")
    if "provenance" in data:
        from .tuning.preset import check_provenance
        check_provenance(data["provenance"], str(path))
    return data


_POS = Num(0.0, lo_open=True)
VEHICLE_SCHEMA = {
    "mass_kg": Num(0.0, 1000.0, lo_open=True, unit="kg"),
    "gravity_m_s2": Num(0.0, 100.0, lo_open=True, unit="m/s²"),
    "inertia_kg_m2": Vec(3, Num(0.0, 1000.0, lo_open=True, unit="kg m²")),
    "rotor_inertia_kg_m2": Num(0.0, 1.0, unit="kg m²"),
    "drag_translational_n_s_m": Vec(3, Num(0.0, 100.0, unit="N s/m")),
    "drag_rotational_n_m_s2": Vec(3, Num(0.0, 100.0, unit="N m s²")),
    "thrust_coeff_n_s2": Num(0.0, 1.0, lo_open=True, unit="N s²"),
    "drag_torque_coeff_n_m_s2": Num(0.0, 1.0, lo_open=True, unit="N m s²"),
    "arm_length_m": Num(0.0, 10.0, lo_open=True, unit="m"),
    "thrust_to_weight": Num(1.0, 20.0, lo_open=True),
    "rotor_speed_min_rad_s": Num(0.0, 10000.0, unit="rad/s"),
    "motor_time_constant_s": Num(0.0, 10.0, lo_open=True, unit="s"),
}


def vehicle_from_dict(data: Mapping[str, Any], source: str) -> VehicleParams:
    v = validate(data, VEHICLE_SCHEMA, source)
    p = VehicleParams(**v)
    if p.rotor_speed_min_rad_s >= p.hover_rotor_speed_rad_s:
        raise ConfigError(f"{source}: key 'rotor_speed_min_rad_s' = {p.rotor_speed_min_rad_s:g} is not allowed: "
                          f"must be below the hover speed {p.hover_rotor_speed_rad_s:.1f} rad/s")
    return p


def load_vehicle(path: Path | str | None = None, overrides: Mapping[str, Any] | None = None) -> VehicleParams:
    """The vehicle of ``path`` (default ``config/vehicle.yaml``), with a ``--config`` file's ``vehicle`` section."""
    p = Path(path) if path is not None else CONFIG_DIR / "vehicle.yaml"
    return vehicle_from_dict(*with_overrides(load_yaml(p), p, overrides))
