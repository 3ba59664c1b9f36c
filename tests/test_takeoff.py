"""Takeoff without windup (issue 14): the liftoff detector, the reference ramp, and first steps on the bundled SITL."""
import asyncio
import math

import pytest

from quadfo_mav.offboard.flight import plan_from_options
from quadfo_mav.offboard.session import run_flight
from quadfo_mav.offboard.takeoff import LiftoffDetector, TakeoffConfig, TakeoffRamp
from quadfo_mav.state import Reference

ON_GROUND, IN_AIR = 1, 2


def test_liftoff_needs_the_height_and_the_vehicle_no_longer_saying_on_ground():
    d = LiftoffDetector(TakeoffConfig(liftoff_height_m=0.15), ground_z_m=2.0)
    assert not d.update(0.0, 2.10, IN_AIR)  # ArduCopter SITL: 5-13 cm of EKF height while still held level
    assert not d.update(0.1, 2.20, ON_GROUND)
    assert d.update(0.2, 2.16, IN_AIR) and d.liftoff_t_s == 0.2
    assert d.update(0.3, 2.0, ON_GROUND)  # latched
    assert LiftoffDetector(TakeoffConfig(hold_until_liftoff=False), 0.0).airborne


@pytest.mark.parametrize("v0", [0.0, 0.3, 1.1, -0.2])
def test_ramp_reaches_the_target_at_rest_without_passing_it(v0):
    scn = Reference(0.0, (1.0, 2.0, 0.6), yaw_rad=0.3)
    r = TakeoffRamp(1.0, 3.0, (0.0, 2.0, 0.25), (v0, 0.0, v0), (1.0, 2.0, 0.6))
    start = r.reference(1.0, scn)
    assert start.pos_nwu_m == (0.0, 2.0, 0.25) and start.yaw_rad == 0.3
    end = r.reference(4.0, scn)
    assert all(math.isclose(a, b, abs_tol=1e-12) for a, b in zip(end.pos_nwu_m, (1.0, 2.0, 0.6)))
    assert all(abs(v) < 1e-12 for v in (*end.vel_nwu_m_s, *end.acc_nwu_m_s2))
    path = [r.reference(1.0 + 3.0 * k / 300, scn) for k in range(301)]
    assert max(p.pos_nwu_m[0] for p in path) <= 1.0 + 1e-9 and max(p.pos_nwu_m[2] for p in path) <= 0.6 + 1e-9
    # velocity is the derivative of position (finite differences)
    for a, b in zip(path[100:110], path[101:111]):
        fd = (b.pos_nwu_m[2] - a.pos_nwu_m[2]) / 0.01
        assert abs(fd - 0.5 * (a.vel_nwu_m_s[2] + b.vel_nwu_m_s[2])) < 1e-3


def _first_step_overshoot(tmp_path, controller, output, offboard):
    plan = plan_from_options(connect=None, controller=controller, output=output, duration_s=9.0)
    from quadfo_mav.config import deep_merge
    from quadfo_mav.offboard.settings import offboard_from_dict
    plan.settings = offboard_from_dict(deep_merge(plan.settings.raw, offboard), "test")
    plan.scenario = plan.scenario.replace(disturbance_scale=0.0)
    pilot_out = asyncio.run(run_flight(plan, tmp_path / "run", plots=False))
    assert pilot_out.code == 0, pilot_out.reason
    m = pilot_out.metrics["controllers"][controller]
    return {k: m[k]["overshoot"][0] for k in "xyz"}


@pytest.mark.parametrize("controller,output", [("ptfsmc", "torque"), ("pttsmm", "torque"), ("pid", "torque"),
                                               ("ptfsmc", "attitude"), ("pttsmm", "attitude"), ("pid", "attitude")])
def test_first_step_within_10_percent_on_the_bundled_sitl_with_the_takeoff_of_real_autopilots(tmp_path, controller,
                                                                                           output):
    """The hold and the ramp real autopilots fly with (config/offboard.yaml), on the bundled SITL, without the
    paper's disturbances (the PID's integrator takes ~10 s to reject the 0.2 m/s² y push: 21 % with it)."""
    over = _first_step_overshoot(tmp_path, controller, output, {"takeoff": {"hold_until_liftoff": True,
                                                                            "ramp_s": 3.0}})
    assert all(v is not None and v <= 0.10 for v in over.values()), over


@pytest.mark.parametrize("controller", ["ptfsmc", "pttsmm", "pid"])
def test_first_step_within_10_percent_on_the_bundled_sitl_as_flown_by_default(tmp_path, controller):
    """Issue 14 on the bundled SITL: ``quadfo-mav --controller X`` as it is (torque output, the paper's eq. 50
    disturbances, the scenario's first step without a takeoff ramp), the first step's window. Measured 18 Dec 2026:
    PTFSMC 0.4 / 0.4 / 0.4 %, PTTSMM 0.6 / 0.9 / 0.0 %, the PID 2.8 / 7.4 / 4.8 % with pid.yaml's tuned
    position and velocity gains (15.4 / 28.1 / 0.0 % with PX4's defaults)."""
    plan = plan_from_options(connect=None, controller=controller, duration_s=9.9)  # 10 s: the next step at the end
    r = asyncio.run(run_flight(plan, tmp_path / "run", plots=False))
    assert r.code == 0, r.reason
    m = r.metrics["controllers"][controller]
    over = {k: m[k]["overshoot"][0] for k in "xyz"}
    assert all(v is not None and v <= 0.10 for v in over.values()), over
