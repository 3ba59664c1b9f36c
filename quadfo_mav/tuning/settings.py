"""``config/tuning.yaml``: the tuning flight, the Monte-Carlo sample, the objective and the optimiser of
``quadfo-mav tune``, validated like every config file (file, key, value and allowed range on error)."""
from __future__ import annotations

from pathlib import Path
from typing import Any

from ..config import CONFIG_DIR, Choice, ConfigError, Num, Text, deep_merge, load_yaml, validate

_S = Num(0.0, 1e5, unit="s")
_DT = Num(0.0, 0.01, lo_open=True, unit="s")
_NONNEG = Num(0.0, 1e6)


class Range:
    """Schema item: ``[lo, hi]`` with ``item.lo <= lo <= hi <= item.hi``."""

    def __init__(self, item: Num):
        self.item = item

    def describe(self) -> str:
        return f"[lo, hi] with lo <= hi, each {self.item.describe()}"

    def check(self, value: Any):
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            return None
        lo, hi = (self.item.check(v) for v in value)
        return None if lo is None or hi is None or lo > hi else (lo, hi)


class RateList:
    """Schema item: a list (maybe empty) of controller periods in s."""

    item = Num(0.0, 0.1, lo_open=True, unit="s")

    def describe(self) -> str:
        return f"a list of controller periods, each {self.item.describe()}"

    def check(self, value: Any):
        if not isinstance(value, (list, tuple)) or len(value) > 16:
            return None
        out = tuple(self.item.check(v) for v in value)
        return None if any(v is None for v in out) else out


def _multiple(a: float, b: float) -> bool:
    r = a / b
    return round(r) >= 1 and abs(r - round(r)) <= 1e-9 * r


_FACTOR = Range(Num(0.0, 20.0, lo_open=True))
TUNING_SCHEMA = {
    "flight": {"scenario": Text(), "duration_s": _S, "dt_s": _DT, "control_dt_s": Num(0.0, 0.1, lo_open=True, unit="s"),
               "autopilot_attitude_dt_s": _DT},
    "held_out": {"size": Num(1, 100000, integer=True), "seed_offset": Num(1, 2**31, integer=True),
                 "duration_s": _S, "dt_s": _DT, "control_dt_s": Num(0.0, 0.1, lo_open=True, unit="s")},
    "sample": {
        "size": Num(1, 100000, integer=True),
        "control_dt_s": RateList(),
        "mass": _FACTOR, "inertia": _FACTOR, "motor_time_constant": _FACTOR,
        "disturbance": Range(Num(0.0, 100.0)),
        "initial_error_m": Range(Num(0.0, 100.0, unit="m")),
        "sensor_noise": Range(Num(0.0, 100.0)),
        "noise_profile": {"pos_m": Num(0.0, 10.0, unit="m"), "vel_m_s": Num(0.0, 10.0, unit="m/s"),
                          "euler_rad": Num(0.0, 1.0, unit="rad"), "euler_rate_rad_s": Num(0.0, 10.0, unit="rad/s")},
    },
    "objective": {
        "weights": {"iae_pos": _NONNEG, "iae_att": _NONNEG, "tv_torque": _NONNEG, "saturation": _NONNEG},
        "divergence_penalty": _NONNEG,
        "excursion_m": Num(0.0, 1e4, lo_open=True, unit="m"),
        "robust": Choice(("cvar", "worst", "mean")),
        "cvar_level": Num(0.0, 1.0, hi_open=True),
    },
    "optimiser": {"sigma0": Num(0.001, 1.0), "popsize": Num(0, 10000, integer=True)},
}


def load_tuning(path: Path | str | None = None) -> dict[str, Any]:
    """``config/tuning.yaml`` with the keys of ``path`` (a user's partial copy) replacing its own, validated."""
    base = CONFIG_DIR / "tuning.yaml"
    data, source = load_yaml(base), str(base)
    if path is not None:
        user = load_yaml(path)
        data, source = deep_merge(data, user), f"{base} (with {path})"
    out = validate(data, TUNING_SCHEMA, source)
    f = out["flight"]
    ratio = f["control_dt_s"] / f["dt_s"]
    if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
        raise ConfigError(f"{source}: key 'flight.control_dt_s' = {f['control_dt_s']!r} is not allowed: must be a "
                          f"whole multiple of flight.dt_s = {f['dt_s']!r}")
    a = f["control_dt_s"] / f["autopilot_attitude_dt_s"]
    if abs(a - round(a)) > 1e-9 * a or round(a) < 1 or abs(f["autopilot_attitude_dt_s"] / f["dt_s"]
                                                         - round(f["autopilot_attitude_dt_s"] / f["dt_s"])) > 1e-9:
        raise ConfigError(f"{source}: key 'flight.autopilot_attitude_dt_s' = {f['autopilot_attitude_dt_s']!r} is not "
                          "allowed: must be a whole multiple of flight.dt_s and divide flight.control_dt_s")
    h = out["held_out"]
    r = h["control_dt_s"] / h["dt_s"]
    if abs(r - round(r)) > 1e-9 * r or round(r) < 1:
        raise ConfigError(f"{source}: key 'held_out.control_dt_s' = {h['control_dt_s']!r} is not allowed: must be a "
                          f"whole multiple of held_out.dt_s = {h['dt_s']!r}")
    for k, cdt in enumerate(out["sample"]["control_dt_s"]):
        for where, d in (("flight.dt_s", f["dt_s"]), ("held_out.dt_s", h["dt_s"]), ("flight.autopilot_attitude_dt_s",
                                                                                     f["autopilot_attitude_dt_s"])):
            if not _multiple(cdt, d):
                raise ConfigError(f"{source}: key 'sample.control_dt_s' = {cdt!r} (item {k}) is not allowed: must be "
                                  f"a whole multiple of {where} = {d!r}")
    out["source"] = source
    return out
