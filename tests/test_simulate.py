"""The in-process closed loop (quadfo_mav.simulate): mechanics with a small test controller, then the paper
scenario with the project's controllers."""
import math

import numpy as np
import pytest

from quadfo_mav.config import load_vehicle
from quadfo_mav.model import allocate
from quadfo_mav.plant import Plant
from quadfo_mav.scenario import load_scenario
from quadfo_mav.simulate import check_steps, simulate
from quadfo_mav.state import Command, ControlOutput
from quadfo_mav.state import SAT_ROTOR

VEHICLE = load_vehicle()


class PD:
    """A minimal cascaded PD (position → tilt → torque) used only to exercise the loop."""

    def __init__(self, p=VEHICLE, fail_at=None, fail="nan"):
        self.p, self.fail_at, self.fail = p, fail_at, fail
        self.states, self.calls = [], 0

    def reset(self):
        self.states, self.calls = [], 0

    def update(self, s, r):
        self.calls += 1
        self.states.append(s)
        p = self.p
        m, g = p.mass_kg, p.gravity_m_s2
        if self.fail_at is not None and s.t_s >= self.fail_at:
            if self.fail == "raise":
                raise ArithmeticError("controller blew up")
            return ControlOutput(Command(s.t_s, math.nan, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), (0.0,) * 6, (0.0,) * 6)
        e = [s.pos_nwu_m[i] - r.pos_nwu_m[i] for i in range(3)]
        ev = [s.vel_nwu_m_s[i] - r.vel_nwu_m_s[i] for i in range(3)]
        ua = r.acc_nwu_m_s2[0] - 2 * e[0] - 2.5 * ev[0]
        ub = r.acc_nwu_m_s2[1] - 2 * e[1] - 2.5 * ev[1]
        uc = g + r.acc_nwu_m_s2[2] - 4 * e[2] - 4 * ev[2]
        thrust = m * math.sqrt(ua * ua + ub * ub + uc * uc)
        psi = r.yaw_rad
        phid = math.asin(max(-0.5, min(0.5, m * (ua * math.sin(psi) - ub * math.cos(psi)) / thrust)))
        thd = math.atan2(ua * math.cos(psi) + ub * math.sin(psi), uc)
        (phi, th, ps), (dphi, dth, dps) = s.euler_rad, s.euler_rate_rad_s
        ixx, iyy, izz = p.inertia_kg_m2
        tq = (ixx * (-100 * (phi - phid) - 20 * dphi), iyy * (-100 * (th - thd) - 20 * dth),
              izz * (-50 * (ps - psi) - 14 * dps))
        return ControlOutput(Command(s.t_s, thrust, tq, (phid, thd, psi), saturation=0),
                             (*e, phi - phid, th - thd, ps - psi), (e[0], 0.0, 0.0, 0.0, 0.0, 0.0))


@pytest.fixture(scope="module")
def paper():
    return load_scenario("paper")


def test_records_every_plant_sample(paper):
    res = simulate(PD(), Plant(VEHICLE), paper, duration_s=3.0)
    s = res.series
    assert res.diverged_at_s is None and res.steps == 3000 and len(s) == 3001
    assert s.t_s[-1] == pytest.approx(3.0) and np.all(np.diff(s.t_s) > 0)
    for name in ("pos_nwu_m", "euler_rad", "thrust_n", "torque_flu_nm", "sigma", "rotor_speed_rad_s"):
        assert np.isfinite(getattr(s, name)).all(), name
    ref = paper.reference_arrays(s.t_s)
    assert np.array_equal(s.ref_pos_nwu_m, ref["pos"]) and np.array_equal(s.ref_yaw_rad, ref["yaw"])
    assert np.array_equal(s.disturbance, paper.disturbance_array(s.t_s))
    assert s.pos_nwu_m[0] == pytest.approx((0, 0, 0)) and s.pos_nwu_m[-1, 2] > 0.3  # it took off
    for k in (0, 777, 3000):  # the recorded rotor commands are the allocation of the recorded command
        omega, clamped = allocate(VEHICLE, s.thrust_n[k], tuple(s.torque_flu_nm[k]))
        assert s.rotor_cmd_rad_s[k] == pytest.approx(omega)
        assert bool(s.saturation[k] & SAT_ROTOR) == clamped
    assert s.sigma[:, 0] == pytest.approx(s.ctrl_error[:, 0])  # controller internals pass through
    assert s.meta["step_times_s"] == [0.0] and s.meta["dt_s"] == 1e-3


def test_controller_period_holds_commands(paper):
    ctl = PD()
    res = simulate(ctl, Plant(VEHICLE), paper, dt_s=1e-3, control_dt_s=4e-3, duration_s=1.0)
    s = res.series
    assert ctl.calls == 251 and len(s) == 1001
    thrust = s.thrust_n[:1000].reshape(-1, 4)
    assert np.all(thrust == thrust[:, :1])               # held over each 4 ms period ...
    assert np.any(np.diff(thrust[:, 0]) != 0)            # ... and updated at each tick
    assert [st.t_s for st in ctl.states[:3]] == pytest.approx([0.0, 0.004, 0.008])
    assert s.meta["control_dt_s"] == pytest.approx(4e-3)


def test_sensor_noise_is_seeded(paper):
    noisy = paper.replace(sensor_noise={"pos_m": 0.01, "vel_m_s": 0.0, "euler_rad": 0.001, "euler_rate_rad_s": 0.0})

    def seen(scenario, seed):
        ctl = PD()
        res = simulate(ctl, Plant(VEHICLE), scenario, duration_s=0.5, seed=seed)
        got = np.array([st.pos_nwu_m + st.euler_rad + st.vel_nwu_m_s for st in ctl.states])
        true = np.column_stack([res.series.pos_nwu_m, res.series.euler_rad, res.series.vel_nwu_m_s])
        return got - true, res.series

    clean, _ = seen(paper, 0)
    assert np.all(clean == 0.0)                            # no noise configured: exact state
    a, sa = seen(noisy, 1)
    b, sb = seen(noisy, 1)
    c, _ = seen(noisy, 2)
    assert np.array_equal(a, b) and np.array_equal(sa.pos_nwu_m, sb.pos_nwu_m)
    assert not np.array_equal(a, c)
    assert np.std(a[:, 0]) == pytest.approx(0.01, rel=0.15) and np.std(a[:, 3]) == pytest.approx(0.001, rel=0.15)
    assert np.all(a[:, 6:] == 0.0)                         # velocity noise is 0 here


@pytest.mark.parametrize("fail, at", [("nan", 0.5), ("raise", 0.5), ("nan", 1.023), ("raise", 1.024)])
def test_divergence_truncates_the_series(paper, fail, at):
    """At a control tick early in the run and either side of 1.024 s (rows are written one at a time: no
    boundary may matter)."""
    res = simulate(PD(fail_at=at, fail=fail), Plant(VEHICLE), paper, duration_s=2.0)
    assert res.diverged_at_s == pytest.approx(at)
    assert ("ArithmeticError" if fail == "raise" else "ValueError") in res.reason
    s = res.series
    k = int(round(at * 1000))
    assert len(s) == k and s.t_s[-1] == pytest.approx(at - 0.001)
    assert np.isfinite(s.thrust_n).all() and np.isfinite(s.pos_nwu_m).all()
    assert s.meta["diverged_at_s"] == pytest.approx(at)


def test_record_every_thins_the_series(paper):
    full = simulate(PD(), Plant(VEHICLE), paper, duration_s=1.0).series
    thin = simulate(PD(), Plant(VEHICLE), paper, duration_s=1.0, record_every=7).series
    assert len(thin) == 144 and thin.t_s[-1] == pytest.approx(1.0)  # 0, 7, ..., 994 and the last sample
    idx = np.r_[np.arange(0, 1001, 7), 1000]
    assert np.array_equal(thin.pos_nwu_m, full.pos_nwu_m[idx]) and np.array_equal(thin.t_s, full.t_s[idx])
    assert np.array_equal(thin.ref_pos_nwu_m, full.ref_pos_nwu_m[idx])
    assert thin.meta["recorded_every"] == 7
    with pytest.raises(ValueError):
        simulate(PD(), Plant(VEHICLE), paper, duration_s=1.0, record_every=0)


def test_long_flights_prepare_inputs_block_by_block(paper):
    """Samples on both sides of a preparation block boundary (8192) match a per-sample evaluation."""
    s = simulate(PD(), Plant(VEHICLE), paper, dt_s=1e-3, control_dt_s=3e-3, duration_s=9.0).series
    for k in (8190, 8191, 8192, 8193, 8194):
        assert s.disturbance[k] == pytest.approx(paper.disturbance(k * 1e-3), abs=1e-12)
    thrust = s.thrust_n[:8196]
    assert np.all(thrust[8190:8193] == thrust[8190]) and thrust[8193] != thrust[8192]  # ticks at 8190, 8193


def test_escape_is_divergence(paper):
    res = simulate(PD(), Plant(VEHICLE), paper, duration_s=3.0, escape_m=0.3)
    assert res.diverged_at_s is not None and 0.0 < res.diverged_at_s < 3.0
    assert np.abs(res.series.pos_nwu_m).max() < 0.3 + 0.05


def test_bad_steps_are_rejected():
    assert check_steps(1e-3, None, 80.0) == (80001, 1)
    assert check_steps(1e-3, 5e-3, 1.0) == (1001, 5)
    for dt, cdt, dur in ((0.0, None, 1.0), (-1e-3, None, 1.0), (math.nan, None, 1.0), (1e-3, 2.5e-3, 1.0),
                         (1e-3, 1e-4, 1.0), (1e-3, None, 0.0)):
        with pytest.raises(ValueError):
            check_steps(dt, cdt, dur)


def test_runs_are_repeatable(paper):
    a = simulate(PD(), Plant(VEHICLE), paper, duration_s=1.0).series
    b = simulate(PD(), Plant(VEHICLE), paper, duration_s=1.0).series
    for name in ("pos_nwu_m", "euler_rad", "thrust_n", "torque_flu_nm", "rotor_speed_rad_s"):
        assert np.array_equal(getattr(a, name), getattr(b, name))


def test_nominal_allocation_with_a_different_plant(paper):
    """Batch runs vary the true vehicle; the mixer keeps the controller's (nominal) vehicle."""
    heavy = VEHICLE.replace(mass_kg=2.4)
    s = simulate(PD(), Plant(heavy), paper, duration_s=2.0, alloc_params=VEHICLE).series
    omega, _ = allocate(VEHICLE, s.thrust_n[1500], tuple(s.torque_flu_nm[1500]))
    assert s.rotor_cmd_rad_s[1500] == pytest.approx(omega)
    assert s.pos_nwu_m[-1, 2] < simulate(PD(), Plant(VEHICLE), paper, duration_s=2.0).series.pos_nwu_m[-1, 2]


# ---------------------------------------------------------------------------------------------------------
# The paper scenario (80 s, 1 ms) with each of the project's controllers. Bounds were measured on a full run
# of each controller with the bundled gains (controllers at ecf4855, PTFSMC preset "tuned") and set about 25 %
# above the measured values, so a real regression fails (the loop is deterministic: there is no run-to-run
# noise to allow for). Measured: RMSE x/y/z ptfsmc 0.068/0.068/0.070 m, pttsmm 0.058/0.058/0.065 m,
# pid 0.085/0.094/0.075 m; worst steady error (last second of every step; angles only for steps that end in
# the air) ptfsmc 0.0109 m / 0.0059 rad, pttsmm 0.0071 m / 0.0097 rad, pid 0.0414 m / 0.0396 rad; max
# airborne angle error after 1 s ptfsmc 0.090, pttsmm 0.016, pid 0.059 rad. max |e| of the positions after
# the first second cannot be below 0.6 m (the 0.6 m z step at 50 s); above 0.62 m would mean an excursion
# beyond a step. If gains change on purpose, re-measure and update these numbers with the reason.
# With the land detector (config/land_detector.yaml; measured on the same run): landed at 51.55 / 52.20 /
# 52.87 s (ptfsmc / pttsmm / pid), after which nothing saturates (total saturation ptfsmc 27.9 s -> 0.45 s,
# pttsmm 0.07 s, pid 0). The PID used to hover 0.3-17 mm above the ground to the end while its y error decayed;
# now it is landed (rotors idle) where it is, 0.177 m off in y (it descends slowly and was still recovering
# from the dy sign change at 50 s): its y RMSE rose 0.094 -> 0.137 m and the landed window's final error is
# bounded by "landed_pos" (airborne windows keep "steady_pos"). PTFSMC/PTTSMM land within 1.1 cm / 0.6 cm.
# 18 Dec 2026, pid.yaml's tuned position/velocity gains (issue 14): PID RMSE x/y/z 0.070/0.082/0.052 m, steady
# 0.037 m / 0.040 rad, landed 51.87 s 0.072 m off in y, saturated 0.10 s; its stiffer position loop moves the attitude
# setpoint faster, and the max airborne angle error after 1 s rose 0.059 -> 0.146 rad (bound 0.075 -> 0.18).
PAPER_BOUNDS = {
    "ptfsmc": {"rmse_pos": 0.085, "steady_pos": 0.014, "steady_ang": 0.0075, "max_ang": 0.11},
    "pttsmm": {"rmse_pos": 0.075, "steady_pos": 0.009, "steady_ang": 0.012, "max_ang": 0.02},
    "pid": {"rmse_pos": 0.17, "steady_pos": 0.052, "steady_ang": 0.05, "max_ang": 0.18, "landed_pos": 0.22},
}


@pytest.fixture(scope="module")
def paper_runs():
    pytest.importorskip("quadfo_mav.controllers")
    from quadfo_mav.experiment import prepare
    from quadfo_mav.metrics import compute_metrics

    exp = prepare()
    out = {}
    for name in exp.controllers:
        res = exp.run(name)
        out[name] = (res, compute_metrics(res.series))
    return out


@pytest.mark.parametrize("name", list(PAPER_BOUNDS))
def test_paper_scenario_tracks_within_measured_bounds(paper_runs, name):
    res, m = paper_runs[name]
    b = PAPER_BOUNDS[name]
    s = res.series
    assert res.diverged_at_s is None and len(s) == 80001 and m["step_times_s"] == [0, 10, 20, 30, 40, 50]
    for field in ("pos_nwu_m", "euler_rad", "thrust_n", "torque_flu_nm", "sigma", "rotor_speed_rad_s"):
        assert np.isfinite(getattr(s, field)).all(), field
    assert s.thrust_n.max() <= VEHICLE.thrust_max_n * 1.001 and s.thrust_n.min() >= 0.0
    airborne_steps = [k for k, g in enumerate(m["on_ground_at_step_end"]) if not g]
    assert len(airborne_steps) == 5  # on the ground only after the z = 0 step at 50 s
    assert 0.55 <= m["z"]["max_abs_err"]
    for c in ("x", "y", "z"):
        assert m[c]["rmse"] <= b["rmse_pos"], (c, m[c]["rmse"])
        assert m[c]["max_abs_err"] <= 0.62, (c, m[c]["max_abs_err"])
        assert max(m[c]["steady_abs_err"][k] for k in airborne_steps) <= b["steady_pos"], (c, m[c]["steady_abs_err"])
        assert m[c]["steady_abs_err"][5] <= b.get("landed_pos", b["steady_pos"]), (c, m[c]["steady_abs_err"])
    # landed (land detector) within a few seconds of the z = 0 step, and from then on no saturation at all
    assert 50.5 <= m["landed_at_s"] <= 54.0 and m["landed_s"] >= 26.0, (m["landed_at_s"], m["landed_s"])
    k = int(np.searchsorted(s.t_s, m["landed_at_s"]))
    assert np.all(s.landed[k:] == 1) and not np.any(s.saturation[k:]), name
    assert m["saturation_s"]["any"] <= 0.6, m["saturation_s"]
    for c in ("phi", "theta", "psi"):
        assert m[c]["max_abs_err_airborne"] <= b["max_ang"], (c, m[c]["max_abs_err_airborne"])
        assert max(m[c]["steady_abs_err"][k] for k in airborne_steps) <= b["steady_ang"], c
