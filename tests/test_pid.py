"""The PX4-style cascade PID: closed loop on the Plant, its loops used alone, anti-windup."""
import numpy as np
import pytest

from quadfo_mav.config import ConfigError, load_vehicle
from quadfo_mav.controllers import build_controller, load_gains
from quadfo_mav.controllers.pid import AttitudeLoop, CascadePID, PositionLoop
from quadfo_mav.model import allocate
from quadfo_mav.plant import NO_DISTURBANCE, Plant
from quadfo_mav.state import SAT_TILT, Reference, VehicleState

from controller_helpers import fly_step, step_metrics

P = load_vehicle()
DT = 1e-3
GAINS = load_gains("pid")
PLANT = Plant(P)
HOVER = PLANT.initial_state((0.0, 0.0, 5.0), rotor_speed_rad_s=P.hover_rotor_speed_rad_s)


def fly(command, T, x0=HOVER):
    x, log = x0, []
    for k in range(int(round(T / DT))):
        cmd = command(PLANT.to_vehicle_state(k * DT, x))
        w, _ = allocate(P, cmd.thrust_n, cmd.torque_flu_nm)
        x = PLANT.step(x, w, NO_DISTURBANCE, DT)
        log.append(x)
    return np.array(log)


PX4_DEFAULTS = load_gains("pid", {"position": {"p": [0.95, 0.95, 1.0]},
                                   "velocity": {"p": [1.8, 1.8, 4.0], "i": [0.4, 0.4, 2.0], "d": [0.2, 0.2, 0.0]}})
"""PX4's default position and velocity gains (pid.yaml flies tuned ones)."""


def test_full_plant_step():
    """With PX4's default gains. Measured: 1 cm in 6.85 s, overshoot 8.5 cm in x and y (PX4's velocity integrator
    winds up during the approach; PX4 itself smooths position steps with a trajectory generator, which this
    benchmark does not use), |e| over the last second 1.1 mm, tilt 0.080 rad, yaw within 5e-4 rad after 1 s, never
    saturated. Bounds ~20 % above."""
    settle, overshoot, final, tilt, yaw, sat = step_metrics(fly_step("pid", gains=PX4_DEFAULTS))
    assert settle < 8.0
    assert 0.05 < overshoot < 0.1
    assert final < 0.0015
    assert tilt < 0.1
    assert yaw < 6e-4
    assert sat == 0.0


def test_full_plant_step_with_the_shipped_gains():
    """pid.yaml's position and velocity gains (quadfo-mav tune): faster and with less overshoot than PX4's defaults, at
    the cost of tilt. Measured: 1 cm in 2.88 s, overshoot 2.8 cm, |e| over the last second 2.2 mm, tilt 0.22 rad,
    the tilt limit 0.7 % of the time. Bounds ~20 % above."""
    settle, overshoot, final, tilt, yaw, sat = step_metrics(fly_step("pid"))
    assert settle < 3.5
    assert overshoot < 0.035
    assert final < 0.003
    assert tilt < 0.27
    assert sat < 0.01


def test_attitude_loop_alone_tracks_an_attitude_setpoint():
    """Hovering at constant thrust (the SITL's SET_ATTITUDE_TARGET path): roll/pitch settle to 2 % in < 0.6 s
    (measured 0.47 s) with < 5 % overshoot."""
    att = AttitudeLoop(P, DT, GAINS)
    sp = (0.1, -0.1, 0.0)
    log = fly(lambda s: att.update(s, sp, P.weight_n), 2.0)
    for i, col in ((0, 0), (1, 2)):
        e = log[:, col] - sp[i]
        settle = (np.flatnonzero(np.abs(e) > 0.02 * abs(sp[i]))[-1] + 1) * DT
        assert settle < 0.6
        assert (np.sign(sp[i]) * e).max() < 0.05 * abs(sp[i])


def test_rate_setpoint_path():
    """Body-rate setpoint + thrust → torques: a 0.5 rad/s roll rate is reached within 10 % in 0.5 s; a yaw-rate
    setpoint gives the matching Euler yaw rate at level attitude."""
    att = AttitudeLoop(P, DT, GAINS)
    log = fly(lambda s: att.update_body_rates(s, (0.5, 0.0, 0.0), P.weight_n), 0.5)
    assert log[-1, 1] == pytest.approx(0.5, rel=0.1)
    att.reset()
    log = fly(lambda s: att.update_body_rates(s, (0.0, 0.0, 0.3), P.weight_n), 6.0)
    assert log[-1, 5] == pytest.approx(0.3, rel=0.05)
    assert abs(log[-1, 1]) < 1e-3 and abs(log[-1, 3]) < 1e-3


def test_velocity_setpoint_entry_point():
    pid = CascadePID(P, DT, GAINS)
    target = (0.5, -0.3, 0.2)
    log = fly(lambda s: pid.update_velocity(s, target, 0.0).command, 10.0)
    assert log[-1, [7, 9, 11]] == pytest.approx(target, abs=0.01)


def test_velocity_integrator_does_not_wind_up_at_the_tilt_limit():
    """A vehicle held 10 m from its setpoint: tilt saturated throughout. Without anti-windup the x integrator
    would climb to its clamp (9.8 m/s²); PX4's tracking anti-windup keeps it bounded and small with PX4's gains. Its
    equilibrium is I = a_max - kp e / 2 (e the velocity error): with pid.yaml's gains (kp 3.66, e 12 m/s)
    that lies beyond the clamp, and the integrator sits at -9.8 m/s² (a property of PX4's scheme at a high kp)."""
    loop = PositionLoop(P, DT, PX4_DEFAULTS)
    s = VehicleState(0.0, (0.0, 0.0, 5.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    for _ in range(10000):
        sp = loop.update(s, Reference(0.0, (10.0, 0.0, 5.0)))
    assert sp.saturation & SAT_TILT
    assert abs(loop._integral[0]) < 2.0 and abs(loop._integral[2]) < 1e-9


def test_build_and_gain_errors():
    c = build_controller("pid", P, DT)
    assert isinstance(c, CascadePID) and c.name == "pid" and c.dt_s == DT
    with pytest.raises(ConfigError, match=r"pid\.yaml.*rate\.p"):
        load_gains("pid", {"rate": {"p": [0.1, 0.1]}})
    with pytest.raises(ConfigError, match="unknown key 'velocity.ff'"):
        load_gains("pid", {"velocity": {"ff": 1.0}})
