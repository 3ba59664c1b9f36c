"""The controllers: PTFSMC (the paper's, SPEC §5), PTTSMM (its comparator, SPEC §6) and a PX4-style cascade PID.

All three share one interface::

    ctrl = build_controller(name, vehicle, dt_s)      # gains from config/controllers/<name>.yaml
    ctrl.reset()
    out = ctrl.update(state, ref)                      # VehicleState, Reference -> ControlOutput

``ctrl.name`` and ``ctrl.dt_s`` are attributes. Controllers are fixed-step: each ``update`` advances their
internal filters and operators by ``dt_s``; they read no clock (``state.t_s`` is only copied into the
command). Gains come from ``config/controllers/<name>.yaml`` through :func:`load_gains`, which validates them
(unknown keys, ranges) and stops with a :class:`~quadfo_mav.config.ConfigError` naming file, key, value and
the allowed range.

``config/controllers/ptfsmc.yaml`` holds two presets, ``paper`` (Table 2 as printed, SPEC §5 defaults for what
the paper does not give) and ``tuned`` (the default: the paper's values with the two changes explained in the
file); the top-level key ``preset`` picks one, and :func:`load_gains` returns the picked preset's ``position``
and ``attitude`` sections merged with the shared keys (a user's ``--config`` may override any of them, e.g.
``ptfsmc: {preset: paper}``).

Attitude output (``--output attitude``: the autopilot's own attitude loop, PX4's ``MC_ROLL_P`` = 6.5 1/s, flies
the attitude setpoint instead of the controller's torque law): ``ptfsmc.yaml`` and ``pttsmm.yaml`` hold an
``attitude_output`` section, ``use`` plus position-loop values (each with its reason), that
``load_gains(name, output="attitude")`` puts over the position loop of the gains it returns. The offboard
client loads the gains that way when it flies attitude setpoints. To fly other values with attitude output
override the section itself (``ptfsmc: {attitude_output: {position: {gamma: 3.0}}}``) or turn it off
(``ptfsmc: {attitude_output: {use: false}}``). ``pttsmm.yaml``'s section also holds ``autopilot`` (``use`` and
position-loop values) that ``load_gains(..., autopilot=True)`` puts over those when the vehicle is a real
autopilot (``--connect``, not the bundled SITL): the bound of the disturbances a real autopilot adds that the
scenario's profile does not model (``k_unmodelled_m_s2``, its estimator's tilt bias and hover-thrust error) and
the boundary layer widened with it. The bundled SITL has none of them, and flies as it did.

Modules: :mod:`.predefined` (Φ, Φ', settling time), :mod:`.thrust_vector` (SPEC §3 and torque limits),
:mod:`.attitude_reference` (command filter), :mod:`.switching_gain` (``auto`` gains), :mod:`.ptfsmc`,
:mod:`.pttsmm`, :mod:`.pid` (whose ``AttitudeLoop`` and ``PositionLoop`` also work alone).
"""
from __future__ import annotations

import math
from typing import Any, Mapping

from ..config import ConfigError, Choice, Flag, Num, Vec, config_path, load_yaml, validate, with_overrides
from ..fractional import METHODS
from ..model import VehicleParams
from .switching_gain import Disturbance

__all__ = ["CONTROLLERS", "load_gains", "build_controller", "GAIN_SCHEMAS", "AutoOr"]

CONTROLLERS = ("ptfsmc", "pttsmm", "pid")


class AutoOr:
    """Schema item: the string ``auto`` or a value of ``spec`` (used for switching gains)."""

    def __init__(self, spec):
        self.spec = spec

    def describe(self) -> str:
        return f"'auto' or {self.spec.describe()}"

    def check(self, value: Any):
        if value == "auto":
            return "auto"
        return self.spec.check(value)


_POS_S = Num(0.0, 1e4, lo_open=True, unit="s")
_UNIT = Num(0.0, 1.0, lo_open=True, hi_open=True)
_GAIN = Num(0.0, 1e6, unit="")

_LIMITS = {
    "tilt_max_deg": Num(1.0, 80.0, unit="deg"),
    "uc_min_m_s2": Num(0.0, 100.0, lo_open=True, unit="m/s²"),
}
_FILTER = {
    "natural_frequency_rad_s": Num(0.1, 1e4, unit="rad/s"),
    "damping": Num(0.05, 10.0),
    "rate_max_rad_s": Num(0.0, 1e3, lo_open=True, unit="rad/s"),
    "acc_max_rad_s2": Num(0.0, 1e5, lo_open=True, unit="rad/s²"),
}

_PTFSMC_LOOP = {
    "Tc": _POS_S,
    "Td": _POS_S,
    "gamma": Num(0.0, 1e4, unit="1/s"),
    "alpha": _UNIT,
    "q": _UNIT,
    "qs": _UNIT,
    "h": AutoOr(Vec(3, Num(0.0, 1e6))),
    "h_jump_window_s": Num(0.0, 1e4, unit="s"),
}
_FRACTIONAL_OPTIONS = {  # passed to quadfo_mav.fractional.make_operator for the selected method
    "sumexp": {"tol": Num(1e-14, 1e-2), "horizon_s": Num(0.0, 1e9, lo_open=True, unit="s")},
    "oustaloup": {"n": Num(1, 20, integer=True), "band_rad_s": Vec(2, Num(0.0, 1e9, lo_open=True, unit="rad/s"))},
    "gl": {"memory_s": Num(0.0, 1e9, unit="s")},
}
_PTFSMC_SHARED = {
    "h_margin": Num(1.0, 100.0),
    "fractional_method": Choice(METHODS),
    "fractional_options": _FRACTIONAL_OPTIONS,
    "attitude_filter": _FILTER,
    "limits": _LIMITS,
}
_PTFSMC_PRESETS = ("paper", "tuned")
PTFSMC_FILE_SCHEMA = {
    "preset": Choice(_PTFSMC_PRESETS),
    "presets": {p: {"position": _PTFSMC_LOOP, "attitude": _PTFSMC_LOOP} for p in _PTFSMC_PRESETS},
    **_PTFSMC_SHARED,
}
PTFSMC_SCHEMA = {
    "preset": Choice(_PTFSMC_PRESETS),
    "position": _PTFSMC_LOOP,
    "attitude": _PTFSMC_LOOP,
    **_PTFSMC_SHARED,
}

_PTTSMM_LOOP = {
    "Tc": _POS_S,
    "Td": _POS_S,
    "q": _UNIT,
    "qs": _UNIT,
    "k": AutoOr(Vec(3, Num(0.0, 1e6))),
    "eps": Num(0.0, 1.0, lo_open=True),
    "sign_boundary": Num(0.0, 1e3, unit="(unit of s: m/s or rad/s)"),
}
_PTTSMM_POSITION = {
    **_PTTSMM_LOOP,
    # what k: auto adds to the profile's bound for disturbances it does not model (pttsmm.yaml says which)
    "k_unmodelled_m_s2": Vec(3, Num(0.0, 100.0, unit="m/s²")),
}
PTTSMM_SCHEMA = {
    "position": _PTTSMM_POSITION,
    "attitude": _PTTSMM_LOOP,
    "k_margin": Num(1.0, 100.0),
    "attitude_filter": _FILTER,
    "limits": _LIMITS,
}

_V3 = lambda unit: Vec(3, Num(0.0, 1e4, unit=unit))  # noqa: E731
PID_SCHEMA = {
    "position": {
        "p": _V3("1/s"),
        "vel_max_xy_m_s": Num(0.0, 100.0, lo_open=True, unit="m/s"),
        "vel_max_up_m_s": Num(0.0, 100.0, lo_open=True, unit="m/s"),
        "vel_max_down_m_s": Num(0.0, 100.0, lo_open=True, unit="m/s"),
    },
    "velocity": {
        "p": _V3("1/s"),
        "i": _V3("1/s²"),
        "d": _V3(""),
        "int_lim_m_s2": _V3("m/s²"),
        "d_cutoff_hz": Num(0.1, 1e4, unit="Hz"),
    },
    "attitude": {
        "p": _V3("1/s"),
        "rate_max_deg_s": _V3("deg/s"),
    },
    "rate": {  # normalised like PX4: output 1 = the vehicle's full-scale torque
        "p": _V3("per rad/s"),
        "i": _V3("per rad"),
        "d": _V3("per rad/s²"),
        "int_lim": _V3("(normalised)"),
        "d_cutoff_hz": Num(0.1, 1e4, unit="Hz"),
    },
    "limits": _LIMITS,
}

GAIN_SCHEMAS = {"ptfsmc": PTFSMC_SCHEMA, "pttsmm": PTTSMM_SCHEMA, "pid": PID_SCHEMA}
ATTITUDE_OUTPUT_SCHEMAS = {  # the attitude_output section of a gains file (keys of position optional)
    "ptfsmc": {"use": Flag(), "position": _PTFSMC_LOOP},
    "pttsmm": {"use": Flag(), "position": _PTTSMM_POSITION,
               "autopilot": {"use": Flag(), "position": _PTTSMM_POSITION}},  # over position on a real autopilot
}
OUTPUTS = ("torque", "attitude")
_FILE_SCHEMAS = {"ptfsmc": PTFSMC_FILE_SCHEMA, "pttsmm": PTTSMM_SCHEMA, "pid": PID_SCHEMA}


def _check_name(name: str) -> None:
    if name not in CONTROLLERS:
        raise ConfigError(f"unknown controller '{name}'; available: {', '.join(CONTROLLERS)}")


def load_gains(name: str, overrides: Mapping[str, Any] | None = None, output: str = "torque",
               autopilot: bool = False) -> dict[str, Any]:
    """The validated gains of controller ``name`` from ``config/controllers/<name>.yaml``.

    ``overrides`` (a ``--config`` file's section for this controller) replace the file's keys recursively
    before validation. For ``ptfsmc`` the result is the selected preset flattened (keys of
    :data:`PTFSMC_SCHEMA`); the others return their file's keys as they are. ``output`` is what the gains
    drive: ``torque`` (the controller's own attitude law; also every simulation) or ``attitude`` (an
    autopilot's attitude loop): then the file's ``attitude_output`` section, if ``use``, replaces the
    position-loop values it names, and with ``autopilot`` (the vehicle is a real autopilot, not the bundled
    SITL) then its ``autopilot`` subsection's, if ``use`` (see the module docstring).
    """
    _check_name(name)
    if output not in OUTPUTS:
        raise ConfigError(f"output {output!r} is not allowed: expected one of {', '.join(OUTPUTS)}")
    path = config_path("controllers", name)
    data, source = with_overrides(load_yaml(path), path, overrides)
    att_out = data.pop("attitude_output", None)
    if "tuning" in data:  # what quadfo-mav tune searches (quadfo_mav/tuning/space.py), not a gain: checked, left out
        from ..tuning.space import validate_tuning
        validate_tuning(data.pop("tuning"), GAIN_SCHEMAS[name], source)
    gains = validate(data, _FILE_SCHEMAS[name], source)
    if att_out is not None:
        if name not in ATTITUDE_OUTPUT_SCHEMAS:
            raise ConfigError(f"{source}: unknown key 'attitude_output' (only ptfsmc and pttsmm have one)")
        att_out = validate(att_out, ATTITUDE_OUTPUT_SCHEMAS[name], source, "attitude_output.", required=False)
    if name == "ptfsmc":
        preset = gains["preset"]
        flat = {k: v for k, v in gains.items() if k != "presets"}
        flat.update(gains["presets"][preset])
        gains = flat
    if output == "attitude" and att_out and att_out.get("use", False):
        gains = dict(gains)
        gains["position"] = {**gains["position"], **att_out.get("position", {})}
        real = att_out.get("autopilot", {})
        if autopilot and real.get("use", False):
            gains["position"].update(real.get("position", {}))
    return gains


def build_controller(name: str, vehicle: VehicleParams, dt_s: float, gains: Mapping[str, Any] | None = None,
                     fractional_method: str | None = None, disturbance: Disturbance | None = None,
                     duration_s: float | None = None):
    """A ready controller ``name`` for ``vehicle`` at the fixed step ``dt_s`` (s).

    ``gains``: as returned by :func:`load_gains` (default: the bundled file), validated again here.
    ``fractional_method`` overrides the config's method (PTFSMC only). ``disturbance(t) -> (dx, dy, dz, dφ, dθ,
    dψ)`` and ``duration_s`` are what ``auto`` switching gains are computed from (PTFSMC ``h``, PTTSMM ``k``).
    """
    _check_name(name)
    if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0.0):
        raise ConfigError(f"controller step dt_s = {dt_s!r} is not allowed: expected a number > 0 s")
    g = load_gains(name) if gains is None else validate(gains, GAIN_SCHEMAS[name], f"{name} gains")
    if fractional_method is not None and fractional_method not in METHODS:
        raise ConfigError(f"fractional method '{fractional_method}' is unknown; allowed: {', '.join(METHODS)}")
    if name == "ptfsmc":
        from .ptfsmc import PTFSMC
        return PTFSMC(vehicle, dt_s, g, fractional_method, disturbance, duration_s)
    if name == "pttsmm":
        from .pttsmm import PTTSMM
        return PTTSMM(vehicle, dt_s, g, disturbance, duration_s)
    from .pid import CascadePID
    return CascadePID(vehicle, dt_s, g)
