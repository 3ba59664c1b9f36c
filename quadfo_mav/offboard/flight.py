"""A flight plan: everything that shapes the setpoints, resolved and validated, and the pilot built from it.

Two sources, one result, so that a replay flies exactly the controller of the recorded flight:

- :func:`plan_from_options` for ``quadfo-mav fly``: the bundled ``config/`` (vehicle, scenario, controller
  gains, ``offboard.yaml``) merged with a ``--config`` file, and the command-line choices;
- :func:`plan_from_config` for ``quadfo-mav replay``: the ``config.yaml`` a flight left in its run directory
  (optionally with a ``--config`` file's overrides on top, e.g. to show that a changed gain changes the
  setpoints).

:meth:`FlightPlan.resolved_config` is what goes into ``config.yaml``.
"""
from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass, field
from typing import Any, Mapping

from ..config import ConfigError, deep_merge, load_overrides, vehicle_from_dict
from ..model import VehicleParams
from .pilot import Pilot, PilotSetup
from .settings import OUTPUTS, OffboardConfig, load_offboard, offboard_from_dict

RATE_MIN_HZ, RATE_MAX_HZ = 1.0, 2000.0

_BEFORE = {"telemetry": {"status_hz": 0.0}, "takeoff": {"hold_until_liftoff": False, "ramp_s": 0.0},
           "landing": {"settle_timeout_s": 0.0}}
"""Offboard keys that change the setpoints, added after flights were recorded (issue 14), and the value that
reproduces a recording without them: no SYS_STATUS/GPS_RAW_INT requests, no controller hold before liftoff, no
takeoff ramp, the handover to the vehicle's LAND at the start of the final descent (no wait to settle)."""


@dataclass
class FlightPlan:
    vehicle: VehicleParams
    scenario: Any
    controller: str
    gains: dict[str, Any]
    fractional_method: str | None
    settings: OffboardConfig
    setup: PilotSetup
    facts: dict[str, Any] = field(default_factory=dict)
    """Non-shaping facts for the record (URL, SITL or not, version)."""
    land_detector: Any = None
    """:class:`~quadfo_mav.land_detector.LandDetectorConfig` (``config/land_detector.yaml``); None: off."""

    def build_controller(self, rate_hz: float | None = None):
        """The controller at ``rate_hz`` (default: the plan's rate)."""
        from ..controllers import build_controller
        rate = self.setup.rate_hz if rate_hz is None else rate_hz
        return build_controller(self.controller, self.vehicle, 1.0 / rate, gains=self.gains,
                                fractional_method=self.fractional_method, disturbance=self.scenario.disturbance,
                                duration_s=self.scenario.duration_s)

    def build_pilot(self, log=None, controller=None) -> Pilot:
        ctrl = self.build_controller() if controller is None else controller
        # a lockstep SITL streams at the rate asked; a real autopilot may stream slower (ArduPilot: 200 Hz at most)
        factory = None if self.setup.lockstep else self.build_controller
        return Pilot(self.setup, self.settings, self.vehicle, ctrl, self.scenario, log=log,
                     land_detector=self.land_detector, controller_factory=factory)

    def resolved_config(self, controller=None) -> dict[str, Any]:
        gains = copy.deepcopy(self.gains)
        h = getattr(controller, "switching_gain", None)
        out = {
            "flight": {**asdict(self.setup), "controller": self.controller,
                       "fractional_method": self.fractional_method, **self.facts},
            "vehicle": self.vehicle.as_config(),
            "scenario": self.scenario.to_dict(),
            "controllers": {self.controller: gains},
            "offboard": dict(self.settings.raw),
        }
        if self.land_detector is not None:
            out["land_detector"] = self.land_detector.as_config()
        if h is not None:
            out["controllers"][self.controller]["switching_gain_used"] = [float(v) for v in h]
        return out


def _number(name: str, value: Any, lo: float, hi: float, unit: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} {value!r} is not allowed: expected a number in ({lo:g}, {hi:g}] {unit}") from None
    if not math.isfinite(v) or not lo <= v <= hi:
        raise ConfigError(f"{name} {value!r} is not allowed: expected a number in [{lo:g}, {hi:g}] {unit}")
    return v


def plan_from_options(*, connect: str | None, scenario: str = "paper", controller: str = "ptfsmc",
                      output: str | None = None, rate_hz: Any = None, config_file: str | None = None,
                      duration_s: Any = None, dry_run: bool = False, takeover: bool = False,
                      fractional_method: str | None = None, lockstep: bool = False) -> FlightPlan:
    """The plan of one flight from the command line's options. ``lockstep`` with ``connect``: the vehicle is a
    bundled SITL started elsewhere with ``quadfo-sitl --lockstep`` (without ``connect`` it always is)."""
    from ..controllers import CONTROLLERS, load_gains
    from ..config import load_vehicle
    from ..mavlink.actuator_scaling import default_hover_thrust
    from ..scenario import load_scenario

    if controller not in CONTROLLERS:
        raise ConfigError(f"--controller {controller!r} is not allowed: expected one of {', '.join(CONTROLLERS)}")
    if output is not None and output not in OUTPUTS:
        raise ConfigError(f"--output {output!r} is not allowed: expected one of {', '.join(OUTPUTS)}")
    overrides = load_overrides(config_file)
    bundled = connect is None or lockstep  # the vehicle is our SITL in lockstep
    settings = load_offboard(overrides=overrides.get("offboard"))
    vehicle = load_vehicle(overrides=overrides.get("vehicle"))
    sc = load_scenario(scenario, overrides.get("scenario"))
    if duration_s is not None:
        sc = sc.replace(duration_s=_number("--duration", duration_s, 0.01, 1e5, "s"))
    from ..land_detector import load_land_detector
    land = load_land_detector(overrides.get("land_detector"))
    rate = settings.rate_hz if rate_hz is None else _number("--rate", rate_hz, RATE_MIN_HZ, RATE_MAX_HZ, "Hz")
    ctl = settings["control"]
    if output is None:
        output = ctl["output_embedded"] if bundled else ctl["output_connect"]
    # attitude output: the gains files' attitude_output values (an autopilot's attitude loop flies the setpoint)
    gains = load_gains(controller, overrides.get(controller), output=output)
    hover = settings["thrust_model"]["hover_thrust"]
    user = overrides.get("offboard", {}) or {}
    user_hover = "hover_thrust" in (user.get("thrust_model", {}) or {})
    # a real autopilot publishes its hover thrust (MPC_THR_HOVER, MOT_THST_HOVER): fly it unless the user set one
    hover_param = None if bundled or user_hover or output != "attitude" else "auto"
    if bundled:
        if not user_hover:
            hover = default_hover_thrust(vehicle)  # the bundled SITL's own model (quadfo_mav/mavlink/actuator_scaling)
        tk = {k: v for k, v in (("hold_until_liftoff", False), ("ramp_s", 0.0))
              if k not in (user.get("takeoff", {}) or {})}
        if tk:
            # the bundled vehicle has no ARMING_DELAY, no spool-up and no EKF: it leaves the ground within 0.1 s
            # (nothing winds up: first-step overshoot 0.2-1.5 % for PTFSMC/PTTSMM, issue 14), and its flight
            # reproduces quadfo-mav sim's, which flies the scenario's first step as it is
            settings = offboard_from_dict(deep_merge(settings.raw, {"takeoff": tk}),
                                          "config/offboard.yaml (embedded SITL)")
        if "settle_timeout_s" not in (user.get("landing", {}) or {}):
            # no EKF whose velocity can be off the truth (quadfo_mav/offboard/handover.py): hand over at the start
            # of the final descent, so that the bundled flight stays the one it was
            settings = offboard_from_dict(deep_merge(settings.raw, {"landing": {"settle_timeout_s": 0.0}}),
                                          "config/offboard.yaml (embedded SITL)")
        if "tick_on" not in user.get("telemetry", {}):
            # the SITL's lockstep frame carries ATTITUDE then LOCAL_POSITION_NED of one stamp (docs/sitl.md):
            # step on the pair, not on the attitude with the previous period's position
            settings = offboard_from_dict(deep_merge(settings.raw, {"telemetry": {"tick_on": "attitude_and_position"}}),
                                          "config/offboard.yaml (embedded SITL)")
    setup = PilotSetup(output=output, rate_hz=rate, duration_s=sc.duration_s, hover_thrust=hover, dry_run=dry_run,
                       allow_takeover=takeover or settings["sequence"]["allow_takeover"], hover_param=hover_param,
                       lockstep=bundled)
    return FlightPlan(vehicle, sc, controller, gains, fractional_method, settings, setup,
                      facts={"connect": connect or "embedded SITL", "scenario_source": scenario,
                             "config_file": config_file}, land_detector=land)


def plan_from_config(config: Mapping[str, Any], source: str, overrides: Mapping[str, Any] | None = None) -> FlightPlan:
    """Rebuild the plan of a recorded flight from its ``config.yaml`` (plus optional overrides)."""
    from ..controllers import GAIN_SCHEMAS
    from ..scenario import scenario_from_dict
    from ..config import validate

    if not isinstance(config, Mapping) or not all(k in config for k in ("flight", "vehicle", "scenario", "controllers",
                                                                         "offboard")):
        raise ConfigError(f"{source}: not the config.yaml of a flight (needs flight, vehicle, scenario, controllers, "
                          "offboard)")
    from ..controllers import load_gains
    from ..config import load_vehicle

    ov = dict(overrides or {})
    f = dict(config["flight"])
    name = f.get("controller")
    if name not in GAIN_SCHEMAS:
        raise ConfigError(f"{source}: key 'flight.controller' = {name!r} is not a known controller")
    # Keys that a schema gained after the recording take today's bundled defaults; recorded values win.
    vehicle = vehicle_from_dict(deep_merge(deep_merge(load_vehicle().as_config(), config["vehicle"]), ov.get("vehicle", {})),
                                source)
    scn = deep_merge(config["scenario"], ov.get("scenario", {}))
    sc = scenario_from_dict(scn, source)
    gains = {k: v for k, v in config["controllers"][name].items() if k != "switching_gain_used"}
    current = {k: v for k, v in load_gains(name).items() if k in GAIN_SCHEMAS[name]}
    gains = validate(deep_merge(deep_merge(current, gains), ov.get(name, {})), GAIN_SCHEMAS[name],
                     f"{source} ({name} gains)")
    recorded = config["offboard"]
    for section, keys in _BEFORE.items():  # what a recording from before these keys flew with
        for k, v in keys.items():
            if k not in (recorded.get(section) or {}):
                recorded = deep_merge(recorded, {section: {k: v}})
    settings = offboard_from_dict(deep_merge(deep_merge(dict(load_offboard().raw), recorded),
                                             ov.get("offboard", {})), source)
    from ..land_detector import land_detector_from_dict, load_land_detector
    land = land_detector_from_dict(deep_merge(deep_merge(load_land_detector().as_config(),
                                                         config.get("land_detector") or {}),
                                              ov.get("land_detector", {})), source)
    try:
        setup = PilotSetup(output=f["output"], rate_hz=float(f["rate_hz"]), duration_s=float(f["duration_s"]),
                           hover_thrust=float(f["hover_thrust"]), dry_run=bool(f.get("dry_run", False)),
                           allow_takeover=bool(f.get("allow_takeover", False)),
                           hover_param=f.get("hover_param"), lockstep=bool(f.get("lockstep", False)))
    except (KeyError, TypeError, ValueError) as e:
        raise ConfigError(f"{source}: key 'flight' is incomplete or invalid ({e})") from None
    return FlightPlan(vehicle, sc, name, gains, f.get("fractional_method"), settings, setup,
                      facts={k: f[k] for k in ("connect", "scenario_source", "config_file") if k in f},
                      land_detector=land)
