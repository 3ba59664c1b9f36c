"""The batched simulator with a sensing regime (mocap, gps) against simulate() with the same one, flight by flight.

Each flight has its own sampled plant, gains, start, disturbance scale and noise seed; the flights see the
regime's estimate (each from its own seeded stream), fly the scenario relative to where their estimate starts
and land on it. Every recorded signal, the estimate as the state and the truth beside it, must equal
simulate()'s within 1e-9 of its peak. The reference is simulate() itself, so a change of the estimator
(quadfo_mav.sensing) is checked in both engines at once.
"""
import copy
import math

import numpy as np
import pytest
from test_vector_engine import FIELDS, REL, _gains, short_scenario

from quadfo_mav.controllers import build_controller
from quadfo_mav.experiment import prepare
from quadfo_mav.plant import Plant
from quadfo_mav.sensing import load_sensors
from quadfo_mav.simulate import simulate
from quadfo_mav.vector import simulate_flights

SENSED_FIELDS = FIELDS + ("true_pos_nwu_m", "true_vel_nwu_m_s", "true_euler_rad", "ref_pos_nwu_m", "ref_yaw_rad")


def _close(got, ref, fields, what):
    for f in fields:
        a, b = getattr(got, f).astype(float), getattr(ref, f).astype(float)
        assert a.shape == b.shape, (what, f)
        peak = max(float(np.max(np.abs(b))), 1e-300)
        assert float(np.max(np.abs(a - b))) <= REL * peak, (what, f, float(np.max(np.abs(a - b))))


@pytest.mark.parametrize("name, profile", [("ptfsmc", "gps"), ("pttsmm", "gps"), ("pid", "gps"), ("ptfsmc", "mocap"),
                                           ("pid", "mocap")])
def test_each_sensed_flight_equals_simulate(name, profile):
    sc = short_scenario()
    exp = prepare(controllers=[name])
    sensors = load_sensors(profile=profile)
    v = exp.vehicle
    rng = np.random.default_rng({"ptfsmc": 11, "pttsmm": 12, "pid": 13}[name] + (profile == "mocap"))
    n = 3
    plants, ctrls, starts, scale, seeds = [], [], [], [], []
    for _ in range(n):
        plants.append(v.replace(mass_kg=v.mass_kg * rng.uniform(0.8, 1.2),
                                inertia_kg_m2=tuple(x * rng.uniform(0.8, 1.2) for x in v.inertia_kg_m2),
                                motor_time_constant_s=rng.uniform(0.015, 0.03)))
        ctrls.append(build_controller(name, v, exp.dt_s, gains=_gains(name, exp.gains[name], rng),
                                      disturbance=sc.disturbance, duration_s=sc.duration_s))
        r, a = rng.uniform(0.0, 0.3), rng.uniform(0.0, 2.0 * math.pi)
        starts.append((r * math.cos(a), r * math.sin(a), 0.0))
        scale.append(rng.uniform(0.0, 1.5))
        seeds.append(int(rng.integers(0, 1000)))
    res = simulate_flights([copy.deepcopy(c) for c in ctrls], plants, sc, models=[v] * n,
                           starts_nwu_m=np.array(starts), disturbance_scale=np.array(scale), noise_seed=seeds,
                           land_detector=exp.land_detector, record_every=1, sensors=sensors)
    landings = 0
    for i in range(n):
        sci = sc.replace(start_pos_nwu_m=starts[i], disturbance_scale=sc.disturbance_scale * scale[i])
        ref = simulate(ctrls[i], Plant(plants[i]), sci, seed=seeds[i], alloc_params=v,
                       land_detector=exp.land_detector, sensors=sensors)
        got, want = res.series(i, sci), ref.series
        if ref.diverged_at_s is None:
            assert math.isnan(res.diverged_at_s[i])
            assert len(got) == len(want)
        else:
            # A flight that diverges (sampled gains on the gps estimate) diverges in both engines, the batched one
            # at its non-finite rotor command, simulate() at its next escape check (every 100 steps); up to
            # there the two trajectories are the same.
            assert abs(res.diverged_at_s[i] - ref.diverged_at_s) <= 0.1, (res.diverged_at_s[i], ref.diverged_at_s)
            k = min(len(got), len(want)) - 1
            got, want = got.head(k), want.head(k)
        for k in ("landed_at_s", "truth_offset_at_start_m", "sensors"):
            assert got.meta[k] == ref.series.meta[k], k
        landings += ref.series.meta["landed_at_s"] is not None
        _close(got, want, SENSED_FIELDS, (name, profile, i))
    # This sample's PID flights on gps are still descending at 8 s; since GNSS is the gps profile's height reference
    # (EKF2_HGT_REF), its PTFSMC flights are too, and one of them diverges at 6.6 s (sampled gains). Landing on gps
    # is covered by PTTSMM here and by tests/test_gps_landing.py.
    if (name, profile) not in (("pid", "gps"), ("ptfsmc", "gps")):
        assert landings >= 1  # the land detector on the estimate, and the frozen controller
    assert len({tuple(res.truth_offset_m[i]) for i in range(n)}) == n  # each flight its own noise


def test_sensing_with_white_noise_and_slow_control():
    """A 4 ms controller and the scenario's white noise on top of the gps estimate (two streams of the same
    seed, as simulate() draws them), every 5th sample recorded, the metrics' columns only."""
    from quadfo_mav.metrics import compute_metrics
    from quadfo_mav.vector.engine import metric_columns

    exp = prepare(controllers=["pttsmm"], duration_s=1.5, control_dt_s=0.004)
    sensors = load_sensors(profile="gps")
    noise = {"pos_m": 0.001, "vel_m_s": 0.001, "euler_rad": 0.001, "euler_rate_rad_s": 0.001}
    sc = exp.scenario.replace(sensor_noise=noise)
    v = exp.vehicle
    c = exp.build("pttsmm")
    plants = [v, v.replace(mass_kg=2.2)]
    res = simulate_flights([c, c], plants, sc, models=[v, v], noise_seed=[3, 4], control_dt_s=0.004,
                           record_every=5, land_detector=exp.land_detector, sensors=sensors)
    slim = simulate_flights([c, c], plants, sc, models=[v, v], noise_seed=[3, 4], control_dt_s=0.004,
                            record_every=1, land_detector=exp.land_detector, sensors=sensors,
                            record_columns=metric_columns(True))
    for i, seed in enumerate((3, 4)):
        ref = simulate(copy.deepcopy(c), Plant(plants[i]), sc, control_dt_s=0.004, seed=seed, alloc_params=v,
                       record_every=5, land_detector=exp.land_detector, sensors=sensors).series
        _close(res.series(i, sc), ref, SENSED_FIELDS, i)
        full = simulate(copy.deepcopy(c), Plant(plants[i]), sc, control_dt_s=0.004, seed=seed, alloc_params=v,
                        land_detector=exp.land_detector, sensors=sensors).series
        assert compute_metrics(slim.series(i, sc)) == compute_metrics(full)


@pytest.mark.parametrize("name, profile", [("ptfsmc", "perfect"), ("pttsmm", "perfect"), ("pid", "perfect"),
                                           ("pttsmm", "gps")])
def test_attitude_output_equals_simulate(name, profile):
    """--output attitude: the controller every 2 ms (its attitude setpoint and thrust held), the autopilot's
    attitude loop every 1 ms plant step; per-flight plants, gains, starts, disturbances and seeds; a landing."""
    from quadfo_mav.controllers import load_gains
    from quadfo_mav.controllers.autopilot_attitude import AutopilotAttitude
    from quadfo_mav.controllers.pid import AttitudeLoop

    sc = short_scenario()
    exp = prepare(controllers=[name], output="attitude", control_dt_s=0.002)
    sensors = load_sensors(profile=profile)
    v = exp.vehicle
    rng = np.random.default_rng({"ptfsmc": 21, "pttsmm": 22, "pid": 23}[name])
    n = 3
    plants, ctrls, starts, scale, seeds = [], [], [], [], []
    for _ in range(n):
        plants.append(v.replace(mass_kg=v.mass_kg * rng.uniform(0.8, 1.2),
                                inertia_kg_m2=tuple(x * rng.uniform(0.8, 1.2) for x in v.inertia_kg_m2),
                                motor_time_constant_s=rng.uniform(0.015, 0.03)))
        outer = build_controller(name, v, 0.002, gains=_gains(name, exp.gains[name], rng), disturbance=sc.disturbance,
                                 duration_s=sc.duration_s)
        ctrls.append(AutopilotAttitude(outer, AttitudeLoop(v, exp.dt_s, load_gains("pid")), 2))
        r, a = rng.uniform(0.0, 0.3), rng.uniform(0.0, 2.0 * math.pi)
        starts.append((r * math.cos(a), r * math.sin(a), 0.0))
        scale.append(rng.uniform(0.0, 1.5))
        seeds.append(int(rng.integers(0, 1000)))
    res = simulate_flights([copy.deepcopy(c) for c in ctrls], plants, sc, models=[v] * n,
                           starts_nwu_m=np.array(starts), disturbance_scale=np.array(scale), noise_seed=seeds,
                           land_detector=exp.land_detector, record_every=1, sensors=sensors)
    landings = 0
    for i in range(n):
        sci = sc.replace(start_pos_nwu_m=starts[i], disturbance_scale=sc.disturbance_scale * scale[i])
        ref = simulate(ctrls[i], Plant(plants[i]), sci, seed=seeds[i], alloc_params=v,
                       land_detector=exp.land_detector, sensors=sensors)
        got = res.series(i, sci)
        if ref.diverged_at_s is None:
            assert math.isnan(res.diverged_at_s[i])
        else:  # a diverging flight (sampled gains on the gps estimate) must diverge the same way
            assert res.diverged_at_s[i] == ref.diverged_at_s and res.reason[i] == ref.reason, (ref.reason, res.reason[i])
        assert got.meta["landed_at_s"] == ref.series.meta["landed_at_s"]
        landings += ref.series.meta["landed_at_s"] is not None
        _close(got, ref.series, SENSED_FIELDS if profile != "perfect" else FIELDS, (name, profile, i))
    if profile == "perfect":  # (on gps this sample is still descending at 8 s; the gps landings are above)
        assert landings >= 1
