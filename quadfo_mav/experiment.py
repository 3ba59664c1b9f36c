"""One in-process experiment: configuration → controllers → simulations → metrics document.

The glue between the config files and the pure pieces (:mod:`.scenario`, :mod:`.simulate`,
:mod:`.metrics`); used by ``quadfo-mav sim`` and by its batch mode (:mod:`.batch`), whose worker
processes rebuild an :class:`Experiment` from its plain-data :meth:`Experiment.spec`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

from .config import ConfigError, load_overrides, load_vehicle
from .metrics import compute_metrics_with_truth, definitions
from .model import VehicleParams
from .plant import Plant
from .report import metrics_document
from .scenario import Scenario, load_scenario
from .simulate import SimResult, check_steps, simulate

DT_MAX_S = 0.01
"""Largest plant step accepted: RK4 of the 20 ms motor lag and the attitude dynamics needs much less."""
CONTROL_DT_MAX_S = 0.1


def package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("quadfo-mav")
    except PackageNotFoundError:  # running from a source tree that was not installed
        return "unknown"


def controller_names() -> tuple[str, ...]:
    from .controllers import CONTROLLERS
    return tuple(CONTROLLERS)


def _plain(x: Any) -> Any:
    """Tuples → lists, recursively (for YAML/JSON)."""
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if hasattr(x, "item") and callable(x.item):  # numpy scalar
        return x.item()
    return x


def check_number(name: str, value: Any, lo: float, hi: float, unit: str, lo_open: bool = True) -> float:
    """A command-line number in (lo, hi] (or [lo, hi]), else a one-line ConfigError naming the option."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} {value!r} is not allowed: expected a number in "
                          f"{'(' if lo_open else '['}{lo:g}, {hi:g}] {unit}") from None
    if not math.isfinite(v) or v > hi or v < lo or (lo_open and v == lo):
        raise ConfigError(f"{name} {value!r} is not allowed: expected a number in "
                          f"{'(' if lo_open else '['}{lo:g}, {hi:g}] {unit}")
    return v


@dataclass
class Experiment:
    """Everything a run needs, resolved and validated."""

    scenario: Scenario
    vehicle: VehicleParams
    controllers: tuple[str, ...]
    gains: dict[str, dict[str, Any]]
    dt_s: float = 1e-3
    control_dt_s: float | None = None
    seed: int = 0
    fractional_method: str | None = None
    scenario_ref: str = "paper"
    config_file: str | None = None
    overrides: dict[str, Any] = field(default_factory=dict)
    land_detector: Any = None
    """:class:`~quadfo_mav.land_detector.LandDetectorConfig` (``config/land_detector.yaml``); None: no land
    detection (the controller flies to the end of the run, also on the ground)."""
    output: str = "torque"
    """'torque': the controller's own torque law; 'attitude': its attitude setpoint and thrust are flown by an
    autopilot's attitude loop (:class:`~quadfo_mav.controllers.autopilot_attitude.AutopilotAttitude`, PX4's
    gains of pid.yaml) every plant step, as over SET_ATTITUDE_TARGET; the gains are load_gains(output=...)'s."""
    sensors: Any = None
    """:class:`~quadfo_mav.sensing.SensorConfig` (``config/sensors.yaml``): what the controllers see (None or profile
    ``perfect``: the plant state)."""

    @property
    def sensor_profile(self) -> str:
        return "perfect" if self.sensors is None else self.sensors.profile

    @property
    def duration_s(self) -> float:
        return self.scenario.duration_s

    @property
    def control_period_s(self) -> float:
        return self.dt_s if self.control_dt_s is None else self.control_dt_s

    @property
    def sim_control_dt_s(self) -> float | None:
        """The step simulate() calls the controller at: with attitude output every plant step (the autopilot's
        attitude loop; the outer law keeps its own period inside), else ``control_dt_s``."""
        return self.dt_s if self.output == "attitude" else self.control_dt_s

    def build(self, name: str, scenario: Scenario | None = None):
        """A fresh controller ``name`` for the *nominal* vehicle and scenario (what its designer knows)."""
        from .controllers import build_controller

        sc = self.scenario if scenario is None else scenario
        ctrl = build_controller(name, self.vehicle, self.control_period_s, gains=self.gains[name],
                                fractional_method=self.fractional_method, disturbance=sc.disturbance,
                                duration_s=sc.duration_s)
        if self.output != "attitude":
            return ctrl
        from .controllers import load_gains
        from .controllers.autopilot_attitude import AutopilotAttitude
        from .controllers.pid import AttitudeLoop

        every = int(round(self.control_period_s / self.dt_s))
        return AutopilotAttitude(ctrl, AttitudeLoop(self.vehicle, self.dt_s, load_gains("pid")), every)

    def run(self, name: str, plant_vehicle: VehicleParams | None = None, scenario: Scenario | None = None,
            controller: Any = None, progress: Callable[[int, int], None] | None = None, seed: int | None = None,
            sensors: Any = None) -> SimResult:
        """Simulate controller ``name``. ``plant_vehicle``/``scenario`` change the *true* plant and flight
        (batch variations); the controller is still designed for the nominal ones. ``seed``/``sensors``: a
        campaign run's own noise seed and sensing regime (default the experiment's)."""
        ctrl = self.build(name) if controller is None else controller
        plant = Plant(self.vehicle if plant_vehicle is None else plant_vehicle)
        return simulate(ctrl, plant, self.scenario if scenario is None else scenario, dt_s=self.dt_s,
                        control_dt_s=self.sim_control_dt_s,
                        seed=self.seed if seed is None else seed,
                        alloc_params=self.vehicle, progress=progress, meta={"controller": name},
                        land_detector=self.land_detector, sensors=self.sensors if sensors is None else sensors)

    def run_facts(self) -> dict[str, Any]:
        """The ``run`` block of metrics.json: what was run, nothing about when or how fast."""
        return {
            "scenario": self.scenario.name,
            "scenario_source": self.scenario_ref,
            "controllers": list(self.controllers),
            "duration_s": self.duration_s,
            "dt_s": self.dt_s,
            "control_dt_s": self.control_period_s,
            "seed": self.seed,
            "fractional_method": self.fractional_method,
            "output": self.output,
            "config_file": self.config_file,
            "sensors": self.sensor_profile,
            "version": package_version(),
        }

    def resolved_config(self, switching_gains: Mapping[str, Sequence[float]] | None = None) -> dict[str, Any]:
        """config.yaml: every value the run used (bundled files merged with ``--config``)."""
        ctl = {n: _plain(g) for n, g in self.gains.items()}
        for g in ctl.values():  # --fractional-method overrides the file's method: show the one used
            if self.fractional_method is not None and "fractional_method" in g:
                g["fractional_method"] = self.fractional_method
        for n, h in (switching_gains or {}).items():
            ctl.setdefault(n, {})["switching_gain_used"] = [float(v) for v in h]
        return {
            "sim": _plain(self.run_facts()),
            "vehicle": _plain(self.vehicle.as_config()),
            "scenario": _plain(self.scenario.to_dict()),
            "controllers": ctl,
            **({"land_detector": _plain(self.land_detector.as_config())} if self.land_detector is not None else {}),
            **({"sensors": _plain(self.sensors.as_config())} if self.sensors is not None else {}),
        }

    def metrics_doc(self, results: Mapping[str, SimResult]) -> dict[str, Any]:
        return metrics_document(self.run_facts(), {n: compute_metrics_with_truth(r.series) for n, r in results.items()},
                                definitions())

    def spec(self) -> dict[str, Any]:
        """Plain data from which :func:`prepare` rebuilds this experiment (for worker processes)."""
        return {"scenario": self.scenario_ref, "controllers": list(self.controllers), "config_file": self.config_file,
                "fractional_method": self.fractional_method, "duration_s": self.duration_s, "dt_s": self.dt_s,
                "control_dt_s": self.control_dt_s, "seed": self.seed, "output": self.output,
                "sensors": self.sensor_profile}


def prepare(scenario: str = "paper", controllers: Sequence[str] | None = None, config_file: str | None = None,
            fractional_method: str | None = None, duration_s: float | None = None, dt_s: float = 1e-3,
            control_dt_s: float | None = None, seed: int = 0, output: str = "torque",
            sensors: str | None = None) -> Experiment:
    """Load and validate everything for a run; raises ConfigError with a one-line message on bad input."""
    from .controllers import load_gains
    from .fractional import METHODS

    names = tuple(controllers) if controllers else controller_names()
    known = controller_names()
    for n in names:
        if n not in known:
            raise ConfigError(f"unknown controller '{n}'; available: {', '.join(known)}")
    if len(set(names)) != len(names):
        raise ConfigError(f"controller listed twice in {', '.join(names)}")
    if fractional_method is not None and fractional_method not in METHODS:
        raise ConfigError(f"fractional method '{fractional_method}' is unknown; allowed: {', '.join(METHODS)}")
    dt = check_number("--dt", dt_s, 0.0, DT_MAX_S, "s")
    cdt = None if control_dt_s is None else check_number("--control-dt", control_dt_s, 0.0, CONTROL_DT_MAX_S, "s")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"--seed {seed!r} is not allowed: expected a whole number >= 0")
    overrides = load_overrides(config_file)
    sc = load_scenario(scenario, overrides.get("scenario"))
    if duration_s is not None:
        sc = sc.replace(duration_s=check_number("--duration", duration_s, 0.0, 1e5, "s"))
    try:
        check_steps(dt, cdt, sc.duration_s)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    vehicle = load_vehicle(overrides=overrides.get("vehicle"))
    from .controllers import OUTPUTS
    if output not in OUTPUTS:
        raise ConfigError(f"--output {output!r} is not allowed: expected one of {', '.join(OUTPUTS)}")
    gains = {n: load_gains(n, overrides.get(n), output=output) for n in names}
    from .land_detector import load_land_detector
    land = load_land_detector(overrides.get("land_detector"))
    from .sensing import load_sensors
    sens = load_sensors(overrides.get("sensors"), sensors)
    return Experiment(land_detector=land, sensors=sens, scenario=sc, vehicle=vehicle, controllers=names, gains=gains, dt_s=dt, control_dt_s=cdt,
                      seed=seed, fractional_method=fractional_method, scenario_ref=str(scenario),
                      config_file=None if config_file is None else str(config_file), overrides=overrides,
                      output=output)
