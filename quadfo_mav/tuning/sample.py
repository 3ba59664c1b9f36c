"""The Monte-Carlo sample a gain set is scored over: one dict per flight, drawn up front and seeded.

Keys of a sample (factors are on the nominal value; the controller is always designed for the nominal vehicle
and scenario, as in ``quadfo-mav sim --runs``): ``mass``, ``inertia`` (all three moments), ``motor_time_constant``,
``disturbance`` (every disturbance of the scenario), ``initial_error_m`` and ``initial_error_dir_rad`` (a
horizontal start offset), ``sensor_noise`` (factor on the settings' white-noise profile) and ``seed`` (of that
noise and of the sensing regime's estimator); with ``sample.control_dt_s`` set, also ``control_dt_s`` (sample k
flies the k-th period of that list, cyclically: a gain set is scored at every controller rate it will fly at); and
``sensors``, the sensing profile, cycling through ``sample.sensors`` once per cycle of the periods (with two
periods and two profiles, four flights fly every pair). Plain floats, ints and profile names, so any engine (the
scalar ``simulate`` here, a batched one) can read them.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from ..model import VehicleParams
from ..scenario import Scenario

FACTORS = ("mass", "inertia", "motor_time_constant", "disturbance", "initial_error_m", "sensor_noise")


def draw(sample_cfg: Mapping[str, Any], size: int, seed: int) -> list[dict[str, float]]:
    """``size`` samples from the ranges of ``sample_cfg`` (the ``sample`` section of config/tuning.yaml)."""
    rng = np.random.default_rng(seed)
    rates = list(sample_cfg.get("control_dt_s") or ())
    profiles = list(sample_cfg.get("sensors") or ("perfect",))
    out = []
    for i in range(size):
        s: dict[str, Any] = {}
        for k in FACTORS:
            lo, hi = sample_cfg[k]
            s[k] = float(rng.uniform(lo, hi)) if hi > lo else float(lo)
        s["initial_error_dir_rad"] = float(rng.uniform(0.0, 2.0 * math.pi))
        s["seed"] = int(rng.integers(0, 2**31 - 1))
        if rates:
            s["control_dt_s"] = float(rates[i % len(rates)])
        s["sensors"] = profiles[(i // max(1, len(rates))) % len(profiles)]
        out.append(s)
    return out


def plant_vehicle(nominal: VehicleParams, s: Mapping[str, float]) -> VehicleParams:
    return nominal.replace(mass_kg=nominal.mass_kg * s["mass"],
                           inertia_kg_m2=tuple(i * s["inertia"] for i in nominal.inertia_kg_m2),
                           motor_time_constant_s=nominal.motor_time_constant_s * s["motor_time_constant"])


def flight_scenario(nominal: Scenario, s: Mapping[str, float], noise_profile: Mapping[str, float]) -> Scenario:
    sx, sy, sz = nominal.start_pos_nwu_m
    r, a = s["initial_error_m"], s["initial_error_dir_rad"]
    return nominal.replace(disturbance_scale=nominal.disturbance_scale * s["disturbance"],
                           start_pos_nwu_m=(sx + r * math.cos(a), sy + r * math.sin(a), sz),
                           sensor_noise={k: float(v) * s["sensor_noise"] for k, v in noise_profile.items()})
