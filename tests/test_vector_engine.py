"""The batched simulator (quadfo_mav.vector) against the scalar reference simulate(), flight by flight.

Each flight gets its own sampled plant (mass, inertia, motor lag), start offset, disturbance scale, sensor
noise and seed, and its own controller gains; the short scenario has two reference steps, every disturbance
channel switching on and off, and a landing that the land detector declares. Every recorded signal of every
flight must equal simulate()'s within 1e-9 of that signal's peak (it is bit for bit on the reference
machine; the bound leaves room for another BLAS).
"""
import copy
import math

import numpy as np
import pytest

from quadfo_mav.controllers import build_controller
from quadfo_mav.experiment import prepare
from quadfo_mav.plant import Plant
from quadfo_mav.scenario import load_scenario, scenario_from_dict
from quadfo_mav.simulate import simulate
from quadfo_mav.vector import simulate_flights

REL = 1e-9
FIELDS = ("pos_nwu_m", "vel_nwu_m_s", "euler_rad", "euler_rate_rad_s", "euler_sp_rad", "thrust_n", "torque_flu_nm",
          "saturation", "ctrl_error", "sigma", "rotor_speed_rad_s", "rotor_cmd_rad_s", "landed")


def short_scenario():
    """The paper scenario squeezed into 8 s: steps at 0 and 2 s, landing reference from 4 s, eq. 50's
    disturbance segments at a tenth of their times."""
    d = load_scenario("paper").to_dict()
    d["duration_s"] = 8.0
    d["reference"]["waypoints"] = [{"t_s": 0.0, "pos_nwu_m": [0.6, 0.6, 0.6]},
                                   {"t_s": 2.0, "pos_nwu_m": [0.3, 0.5, 0.7]},
                                   {"t_s": 4.0, "pos_nwu_m": [0.3, 0.5, 0.0]}]
    for segs in d["disturbance"].values():
        for s in segs:
            s["from_s"], s["to_s"] = s["from_s"] / 10.0, s["to_s"] / 10.0
    return scenario_from_dict(d, "short test scenario")


def _gains(name, g, rng):
    if name == "ptfsmc":
        return {**g, "position": {**g["position"], "gamma": rng.uniform(3.0, 6.0), "Td": rng.uniform(3.0, 5.0)},
                "attitude": {**g["attitude"], "Tc": rng.uniform(0.7, 1.0)}}
    if name == "pttsmm":
        return {**g, "position": {**g["position"], "Td": rng.uniform(3.0, 5.0)},
                "attitude": {**g["attitude"], "Tc": rng.uniform(0.7, 1.0)}}
    return {**g, "velocity": {**g["velocity"], "p": [rng.uniform(1.5, 2.0)] * 3},
            "rate": {**g["rate"], "p": [rng.uniform(0.12, 0.18)] * 2 + [0.5]}}


@pytest.mark.parametrize("name", ["ptfsmc", "pttsmm", "pid"])
def test_each_flight_equals_simulate(name):
    sc = short_scenario()
    exp = prepare(controllers=[name])
    v = exp.vehicle
    rng = np.random.default_rng({"ptfsmc": 1, "pttsmm": 2, "pid": 3}[name])
    n = 3
    plants, ctrls, starts, scale, seeds, noise = [], [], [], [], [], []
    for i in range(n):
        plants.append(v.replace(mass_kg=v.mass_kg * rng.uniform(0.8, 1.2),
                                inertia_kg_m2=tuple(x * rng.uniform(0.8, 1.2) for x in v.inertia_kg_m2),
                                motor_time_constant_s=rng.uniform(0.015, 0.03)))
        ctrls.append(build_controller(name, v, exp.dt_s, gains=_gains(name, exp.gains[name], rng),
                                      disturbance=sc.disturbance, duration_s=sc.duration_s))
        r, a = rng.uniform(0.0, 0.3), rng.uniform(0.0, 2.0 * math.pi)
        starts.append((r * math.cos(a), r * math.sin(a), 0.0))
        scale.append(rng.uniform(0.0, 1.5))
        seeds.append(int(rng.integers(0, 1000)))
        noise.append([0.001, 0.002, 0.001, 0.003] if i == 1 else [0.0] * 4)
    res = simulate_flights([copy.deepcopy(c) for c in ctrls], plants, sc, models=[v] * n,
                           starts_nwu_m=np.array(starts), disturbance_scale=np.array(scale), noise_seed=seeds,
                           sensor_noise=np.array(noise), land_detector=exp.land_detector, record_every=1)
    landings = 0
    for i in range(n):
        sci = sc.replace(start_pos_nwu_m=starts[i], disturbance_scale=sc.disturbance_scale * scale[i],
                         sensor_noise=dict(zip(("pos_m", "vel_m_s", "euler_rad", "euler_rate_rad_s"), noise[i])))
        ref = simulate(ctrls[i], Plant(plants[i]), sci, seed=seeds[i], alloc_params=v,
                       land_detector=exp.land_detector)
        got = res.series(i, sci)
        assert ref.diverged_at_s is None and math.isnan(res.diverged_at_s[i])
        assert len(got) == len(ref.series)
        assert got.meta["landed_at_s"] == ref.series.meta["landed_at_s"]
        landings += ref.series.meta["landed_at_s"] is not None
        for f in FIELDS:
            a, b = getattr(got, f).astype(float), getattr(ref.series, f).astype(float)
            peak = max(float(np.max(np.abs(b))), 1e-300)
            assert float(np.max(np.abs(a - b))) <= REL * peak, (name, i, f)
    assert landings >= 2  # the comparison covers the land detector and the frozen controller


def test_sensing_replaces_the_measurements():
    """A caller's sensing function is what the controller sees: a 5 cm height bias holds the vehicle 5 cm low."""
    exp = prepare(controllers=["pid"], duration_s=4.5)
    c = exp.build("pid")
    v = exp.vehicle

    def biased(t, X):
        return X[6:12:2] + np.array([[0.0], [0.0], [0.05]]), X[7:12:2], X[0:6:2], X[1:6:2], X[12] - X[13] + X[14] - X[15]

    res = simulate_flights([c, c], [v, v], exp.scenario, models=[v, v], record_every=100,
                           sensing=biased)
    z = res.series(0, exp.scenario).pos_nwu_m[-1, 2]
    assert abs(z - (0.6 - 0.05)) < 0.01


def test_flights_of_different_designs_in_one_call():
    """Per-flight α (another operator design) and another controller kind in the same call: each flight still
    equals simulate(), in the caller's order."""
    exp = prepare(controllers=["ptfsmc", "pid"], duration_s=1.0)
    v, sc = exp.vehicle, exp.scenario
    g = exp.gains["ptfsmc"]
    g2 = {**g, "position": {**g["position"], "alpha": 0.5}}
    ctrls = [exp.build("ptfsmc"), exp.build("pid"),
             build_controller("ptfsmc", v, exp.dt_s, gains=g2, disturbance=sc.disturbance, duration_s=sc.duration_s)]
    res = simulate_flights([copy.deepcopy(c) for c in ctrls], [v] * 3, sc, models=[v] * 3, record_every=1,
                           land_detector=exp.land_detector)
    for i, c in enumerate(ctrls):
        ref = simulate(c, Plant(v), sc, alloc_params=v, land_detector=exp.land_detector).series
        assert np.array_equal(res.series(i, sc).torque_flu_nm, ref.torque_flu_nm), i
    assert not np.array_equal(res.series(0, sc).torque_flu_nm, res.series(2, sc).torque_flu_nm)


@pytest.mark.parametrize("name", ["ptfsmc", "pttsmm", "pid"])
def test_slower_controller_noise_and_thinned_record(name):
    """Control every 4 ms (command filter sub-steps), sensor noise with two seeds, every 7th sample recorded."""
    exp = prepare(controllers=[name], duration_s=1.0, control_dt_s=0.004)
    noise = {"pos_m": 0.001, "vel_m_s": 0.001, "euler_rad": 0.001, "euler_rate_rad_s": 0.001}
    sc = exp.scenario.replace(sensor_noise=noise)
    v = exp.vehicle
    c = exp.build(name)
    plants = [v, v.replace(mass_kg=2.2)]
    res = simulate_flights([c, c], plants, sc, models=[v, v], noise_seed=[3, 4], control_dt_s=0.004,
                           record_every=7, land_detector=exp.land_detector)
    for i, seed in enumerate((3, 4)):
        ref = simulate(copy.deepcopy(c), Plant(plants[i]), sc, control_dt_s=0.004, seed=seed, alloc_params=v,
                       record_every=7, land_detector=exp.land_detector).series
        got = res.series(i, sc)
        for f in FIELDS:
            a, b = getattr(got, f).astype(float), getattr(ref, f).astype(float)
            assert float(np.max(np.abs(a - b))) <= REL * max(float(np.max(np.abs(b))), 1e-300), (i, f)


def test_oustaloup_operators():
    """The paper's Oustaloup filters (Caputo starts, two states per σ channel) batch bit for bit as well."""
    exp = prepare(controllers=["ptfsmc"], duration_s=1.0, fractional_method="oustaloup")
    v, sc, c = exp.vehicle, exp.scenario, exp.build("ptfsmc")
    plants = [v, v.replace(mass_kg=2.3)]
    res = simulate_flights([c, c], plants, sc, models=[v, v], record_every=1, land_detector=exp.land_detector)
    for i, pv in enumerate(plants):
        ref = simulate(copy.deepcopy(c), Plant(pv), sc, alloc_params=v, land_detector=exp.land_detector).series
        got = res.series(i, sc)
        for f in ("torque_flu_nm", "sigma", "pos_nwu_m"):
            b = getattr(ref, f)
            assert float(np.max(np.abs(getattr(got, f) - b))) <= REL * float(np.max(np.abs(b))), (i, f)
