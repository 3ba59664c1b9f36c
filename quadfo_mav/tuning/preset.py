"""A tuned preset: a ``--config`` file (sim and fly) with the tuned controller section, the vehicle it was tuned
for (with ``--vehicle``) and a ``provenance`` section that says how it was made.

``provenance`` is read by no controller; :func:`check_provenance` validates it like every config value
(``load_overrides`` calls it), so a preset is checked whole, and :func:`load_preset` also validates every
section with its own loader, for the controller output the preset was tuned for.
"""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping

import yaml

from ..config import Choice, ConfigError, Flag, Num, Text, load_overrides, load_vehicle, validate
from .settings import TUNING_SCHEMA

_COUNT = Num(0, 1e12, integer=True)
_REAL = Num(0.0, 1e12)
_SUMMARY = {k: _REAL for k in ("score", "mean_cost", "worst_cost", "iae_pos_per_s_m", "iae_att_per_s_rad",
                               "tv_torque_fs_per_s", "saturation_fraction", "max_pos_err_m")} | {"failed": _COUNT}


def provenance_schema() -> dict[str, Any]:
    from ..controllers import CONTROLLERS, OUTPUTS

    return {
        "tool": Text(), "engine": Text(), "controller": Choice(CONTROLLERS), "output": Choice(OUTPUTS),
        "vehicle": Text(), "config_file": Text(), "seed": _COUNT, "budget": _COUNT, "evaluations": _COUNT,
        "generations": _COUNT, "popsize": _COUNT, "flights_per_evaluation": _COUNT, "flights": _COUNT,
        "wall_s": _REAL, "jobs": _COUNT, "objective": TUNING_SCHEMA["objective"], "flight": TUNING_SCHEMA["flight"],
        "sample": TUNING_SCHEMA["sample"], "sample_seed": _COUNT, "start_gains": {}, "tuned_gains": {},
        "start_score": _REAL, "best_score": _REAL, "best_found_at_evaluation": _COUNT,
        "held_out": {"size": _COUNT, "seed": _COUNT, "duration_s": _REAL, "dt_s": _REAL, "control_dt_s": _REAL,
                     "start": _SUMMARY, "tuned": _SUMMARY, "tuned_beats_start": Flag()},
    }


@lru_cache(maxsize=None)
def _bundled_space(controller: str, output: str) -> dict[str, Num]:
    """The bundled search space as a schema of gain → range (read once: presets are checked often)."""
    from .space import load_space
    return {p.key: Num(p.lo, p.hi, unit=p.unit) for p in load_space(controller, output)}


def check_provenance(data: Any, source: str) -> dict[str, Any]:
    """A preset's ``provenance`` section, validated (keys may be missing; none may be unknown or wrong)."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: section 'provenance' must be a mapping of keys to values, got {data!r}")
    gains = {k: data.get(k) for k in ("start_gains", "tuned_gains") if k in data}
    out = validate({k: v for k, v in data.items() if k not in gains}, provenance_schema(), source, "provenance.",
                   required=False)
    space = _bundled_space(out["controller"], out["output"]) if "controller" in out and "output" in out else None
    for k, g in gains.items():
        if not isinstance(g, Mapping):
            raise ConfigError(f"{source}: key 'provenance.{k}' = {g!r} is not allowed: expected a mapping of gain to value")
        if space is not None:
            out[k] = validate(g, space, source, f"provenance.{k}.", required=False)
    return out


def load_preset(path: Path | str) -> dict[str, Any]:
    """A preset file checked whole: its provenance, vehicle and controller section (for the output it names)."""
    from ..controllers import load_gains

    ov = load_overrides(path)
    prov = ov.get("provenance", {})
    output = prov.get("output", "torque")
    try:
        if "vehicle" in ov:
            load_vehicle(overrides=ov["vehicle"])
        for name in ("ptfsmc", "pttsmm", "pid"):
            if name in ov:
                load_gains(name, ov[name], output=output)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None
    return ov


def dump(doc: Mapping[str, Any], header: str) -> bytes:
    return (header + yaml.safe_dump(dict(doc), sort_keys=False, allow_unicode=True)).encode()
