"""The evaluator seam of ``quadfo-mav tune``: gain sets × Monte-Carlo samples → per-flight metrics.

    evaluate(gain_sets: list[dict[str, float]], samples: list[dict]) -> np.ndarray  # [G, S, len(METRICS)]

``gain_sets`` are ``{key: value}`` dicts over the tuning space (:mod:`.space`), ``samples`` the dicts of
:mod:`.sample`, and the result's last axis is :data:`.objective.METRICS`. :class:`Problem` holds what every
flight shares (controller, output, nominal vehicle, base gains, flight settings) and says how one flight is
flown; :class:`ScalarEvaluator` flies each with the scalar :func:`~quadfo_mav.simulate.simulate` (the reference),
one task per gain set over a process pool. A batched engine replaces it by implementing the same
``evaluate`` (with :meth:`Problem.gains_for` for each gain set's full gains and :mod:`.sample` for each
flight's plant and scenario); nothing else in the tuner changes.
"""
from __future__ import annotations

import copy
import math
import signal
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Mapping, Protocol, Sequence

import numpy as np

from ..controllers import build_controller, load_gains
from ..land_detector import LandDetectorConfig
from ..metrics import compute_metrics
from ..model import VehicleParams
from ..plant import Plant
from ..pools import stop_now
from ..scenario import Scenario
from ..simulate import simulate
from . import sample as sampling
from .objective import METRICS, flight_metrics, scored
from .space import Param, apply


class Evaluator(Protocol):
    def evaluate(self, gain_sets: Sequence[Mapping[str, float]], samples: Sequence[Mapping[str, Any]]) -> np.ndarray:
        """Metrics ``[len(gain_sets), len(samples), len(METRICS)]``; a failed flight has ``diverged`` = 1."""
        ...


@dataclass(frozen=True)
class Problem:
    """Everything one tuning flight needs besides its gain set and its sample."""

    controller: str
    output: str
    """'torque' (the controller's own attitude law) or 'attitude' (the autopilot's attitude loop flies its
    setpoint: :class:`~quadfo_mav.controllers.autopilot_attitude.AutopilotAttitude`)."""
    vehicle: VehicleParams
    """Nominal vehicle: what the controller is designed for; each sample perturbs the plant's copy."""
    gains: Mapping[str, Any]
    space: tuple[Param, ...]
    scenario: Scenario
    """Nominal scenario, already cut to the flight's duration."""
    dt_s: float
    control_dt_s: float
    attitude_dt_s: float
    noise_profile: Mapping[str, float]
    sensors: Any = None
    """:class:`~quadfo_mav.sensing.SensorConfig` (config/sensors.yaml and --config) whose profiles the samples'
    ``sensors`` name; None: every flight perfect."""
    land_detector: LandDetectorConfig | None = None
    fractional_method: str | None = None
    autopilot_gains: Mapping[str, Any] = field(default_factory=lambda: load_gains("pid"))

    def sensors_of(self, s: Mapping[str, Any]):
        """The sensing regime of sample ``s`` for simulate() (None: the truth, with its white noise)."""
        profile = s.get("sensors", "perfect")
        if profile == "perfect":
            return None
        if self.sensors is None:
            raise ValueError(f"sample flies {profile!r} but the problem has no sensor configuration")
        return self.sensors.with_profile(profile)

    def gains_for(self, gain_set: Mapping[str, float]) -> dict[str, Any]:
        return apply(self.gains, self.space, gain_set)

    def control_dt_of(self, s: Mapping[str, Any]) -> float:
        """The controller period of sample ``s``: its own ``control_dt_s`` when it has one (the sample cycles
        through ``sample.control_dt_s``), else the flight's."""
        return float(s.get("control_dt_s") or self.control_dt_s)

    def sim_control_dt(self, control_dt_s: float) -> float:
        """The step the simulation calls a controller built for ``control_dt_s`` at: with attitude output
        ``attitude_dt_s`` (the autopilot's loop, the outer law every ``control_dt_s / attitude_dt_s`` calls)."""
        return self.attitude_dt_s if self.output == "attitude" else control_dt_s

    def build(self, gain_set: Mapping[str, float], control_dt_s: float | None = None):
        """The controller for the nominal vehicle and scenario at ``control_dt_s`` (default the flight's),
        wrapped for attitude output (then the simulation steps it every ``attitude_dt_s``, the autopilot
        loop's period, and it runs its own law every ``control_dt_s / attitude_dt_s`` steps)."""
        cdt = self.control_dt_s if control_dt_s is None else control_dt_s
        g = self.gains_for(gain_set)
        ctrl = build_controller(self.controller, self.vehicle, cdt, gains=g,
                                fractional_method=self.fractional_method, disturbance=self.scenario.disturbance,
                                duration_s=self.scenario.duration_s)
        if self.output != "attitude":
            return ctrl
        from ..controllers.autopilot_attitude import AutopilotAttitude
        from ..controllers.pid import AttitudeLoop

        every = int(round(cdt / self.attitude_dt_s))
        return AutopilotAttitude(ctrl, AttitudeLoop(self.vehicle, self.attitude_dt_s, self.autopilot_gains), every)

    def fly(self, controller, s: Mapping[str, Any]) -> np.ndarray:
        """One flight of ``controller`` (fresh or reset, built for this sample's control period) on sample
        ``s``: its METRICS row."""
        sim_cdt = self.sim_control_dt(self.control_dt_of(s))
        res = simulate(controller, Plant(sampling.plant_vehicle(self.vehicle, s)),
                       sampling.flight_scenario(self.scenario, s, self.noise_profile), dt_s=self.dt_s,
                       control_dt_s=sim_cdt, seed=int(s["seed"]), alloc_params=self.vehicle,
                       escape_m=100.0, land_detector=self.land_detector, sensors=self.sensors_of(s))
        return flight_metrics(compute_metrics(scored(res.series)), self.vehicle.torque_max_flu_nm,
                              self.scenario.duration_s, res.diverged_at_s is not None)

    def evaluate_one(self, gain_set: Mapping[str, float], samples: Sequence[Mapping[str, Any]]) -> np.ndarray:
        """``[len(samples), len(METRICS)]`` for one gain set (the controller built once per control period,
        copied per flight)."""
        out = np.empty((len(samples), len(METRICS)))
        protos: dict[float, Any] = {}
        for k, s in enumerate(samples):
            cdt = self.control_dt_of(s)
            try:
                if cdt not in protos:
                    protos[cdt] = self.build(gain_set, cdt)
                out[k] = self.fly(copy.deepcopy(protos[cdt]), s)
            except (ValueError, ArithmeticError):  # gains the law cannot be built or flown with: a failed flight
                out[k] = failed_row(self.scenario.duration_s)
        return out


def failed_row(duration_s: float) -> np.ndarray:
    return np.array([0.0, 0.0, 0.0, 0.0, math.inf, 0.0, duration_s, 1.0])


_PROBLEM: Problem | None = None


def _init(problem: Problem) -> None:
    global _PROBLEM
    _PROBLEM = problem
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the main process's: it stops the pool


def _task(gain_set: Mapping[str, float], samples: Sequence[Mapping[str, Any]]) -> np.ndarray:
    assert _PROBLEM is not None
    return _PROBLEM.evaluate_one(gain_set, samples)


class PooledEvaluator:
    """What both evaluators share: ``jobs`` worker processes set up with the problem by ``init`` (none for 1),
    a map over them that stops them at once when it fails, and the context manager around them."""

    def __init__(self, problem: Problem, jobs: int, init) -> None:
        self.problem, self.jobs = problem, max(1, int(jobs))
        self._pool = (ProcessPoolExecutor(max_workers=self.jobs, initializer=init, initargs=(problem,))
                      if self.jobs > 1 else None)

    def _map(self, fn, *iterables) -> list:
        try:
            return list(self._pool.map(fn, *iterables))
        except BaseException:  # Ctrl-C or a kill of a worker: the batch is lost, the checkpoint is not
            self.close(abort=True)
            raise

    def close(self, abort: bool = False) -> None:
        """Stop the workers; ``abort``: at once, without finishing the flights they are flying."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        if abort:
            stop_now(pool)
        else:
            pool.shutdown(wait=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class ScalarEvaluator(PooledEvaluator):
    """The evaluator on the scalar simulator: one task per gain set, over ``jobs`` worker processes (1: in
    this process). A context manager; the pool lives until :meth:`close`."""

    def __init__(self, problem: Problem, jobs: int = 1):
        super().__init__(problem, jobs, _init)

    def evaluate(self, gain_sets: Sequence[Mapping[str, float]], samples: Sequence[Mapping[str, Any]]) -> np.ndarray:
        if self._pool is None:
            rows = [self.problem.evaluate_one(g, samples) for g in gain_sets]
        else:
            rows = self._map(_task, gain_sets, [samples] * len(gain_sets))
        return np.stack(rows) if rows else np.empty((0, len(samples), len(METRICS)))
