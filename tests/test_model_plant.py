import math

import pytest
from hypothesis import given, strategies as st

from quadfo_mav.config import load_vehicle
from quadfo_mav.model import Coefficients, allocate, mix
from quadfo_mav.plant import NO_DISTURBANCE, Plant

P = load_vehicle()


def test_table1_coefficients():
    c = Coefficients.of(P)
    assert c.lam[0] == pytest.approx((0.016 - 0.032) / 0.016)
    assert c.lam[1] == pytest.approx(-2.8385e-5 / 0.016)
    assert c.lam[4] == pytest.approx(2.8385e-5 / 0.016)
    assert c.lam[8] == pytest.approx(-0.01 / 2.0)
    assert c.b == pytest.approx((0.25 / 0.016, 0.25 / 0.016, 1 / 0.032))
    assert P.hover_rotor_speed_rad_s == pytest.approx(405.2, abs=0.1)
    assert P.rotor_speed_max_rad_s == pytest.approx(573.1, abs=0.1)


@given(st.floats(5.0, 30.0), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-0.02, 0.02))
def test_allocation_and_mixing_are_inverse_within_limits(t, tx, ty, tz):
    omega, clamped = allocate(P, t, (tx, ty, tz))
    t2, tau, _ = mix(P, omega)
    if clamped:  # infeasible wrench: the produced one must differ from it
        assert (t2, *tau) != pytest.approx((t, tx, ty, tz), abs=1e-6)
        return
    assert t2 == pytest.approx(t, rel=1e-9)
    assert tau == pytest.approx((tx, ty, tz), abs=1e-9)


def test_allocation_signs_follow_the_documented_layout():
    omega, _ = allocate(P, P.weight_n, (0.1, 0.0, 0.0))
    assert omega[0] > omega[2]  # roll +x: left rotor (1) faster than right (3)
    omega, _ = allocate(P, P.weight_n, (0.0, 0.1, 0.0))
    assert omega[1] > omega[3]  # pitch +y (nose down in FLU): back rotor (2) faster than front (4)
    omega, _ = allocate(P, P.weight_n, (0.0, 0.0, 0.01))
    assert omega[0] > omega[1] and omega[2] > omega[3]  # yaw +z: clockwise rotors 1, 3 faster


def test_allocation_reports_saturation():
    omega, clamped = allocate(P, 3 * P.thrust_max_n, (0.0, 0.0, 0.0))
    assert clamped and max(omega) == P.rotor_speed_max_rad_s


def test_hover_is_an_equilibrium():
    plant = Plant(P)
    w = P.hover_rotor_speed_rad_s
    x = plant.initial_state((0.0, 0.0, 1.0), rotor_speed_rad_s=w)
    for _ in range(1000):
        x = plant.step(x, (w, w, w, w), NO_DISTURBANCE, 1e-3)
    assert abs(x[10] - 1.0) < 1e-9 and max(abs(v) for v in x[:10]) < 1e-9


def test_free_fall_matches_the_closed_form_and_stops_at_the_ground():
    plant = Plant(P)
    x = plant.initial_state((0.0, 0.0, 2.0))
    for _ in range(500):
        x = plant.step(x, (0.0,) * 4, NO_DISTURBANCE, 1e-3)
    k = 0.01 / 2.0  # drag λ11; z(t) with linear drag
    t = 0.5
    z = 2.0 - P.gravity_m_s2 / k * (t - (1 - math.exp(-k * t)) / k)
    assert x[10] == pytest.approx(z, abs=1e-6)
    for _ in range(2000):
        x = plant.step(x, (0.0,) * 4, NO_DISTURBANCE, 1e-3)
    assert x[10] == 0.0 and x[11] == 0.0 and plant.on_ground(x)


def test_resting_vehicle_is_held_by_the_ground_against_disturbances():
    plant = Plant(P)
    x = plant.initial_state()
    d = (0.3, 0.2, 0.0, 0.5, 0.5, 1.0)
    for _ in range(1000):
        x = plant.step(x, (100.0,) * 4, d, 1e-3)
    assert x[6:12] == (0.0,) * 6 and x[0:4] == (0.0,) * 4


def test_thrust_above_weight_lifts_off_and_tilt_accelerates_forward():
    plant = Plant(P)
    x = plant.initial_state()
    w = 1.1 * P.hover_rotor_speed_rad_s
    for _ in range(1000):
        x = plant.step(x, (w,) * 4, NO_DISTURBANCE, 1e-3)
    assert x[10] > 0.05 and x[11] > 0.0
    # Positive pitch (FLU, nose down) accelerates along +x (north): SPEC §3 sign check.
    x = (0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 5.0, 0.0) + (P.hover_rotor_speed_rad_s,) * 4
    x = plant.step(x, x[12:], NO_DISTURBANCE, 1e-3)
    assert x[7] > 0.0


def test_motor_lag_is_first_order():
    plant = Plant(P)
    x = plant.initial_state((0.0, 0.0, 10.0), rotor_speed_rad_s=0.0)
    for _ in range(20):
        x = plant.step(x, (400.0,) * 4, NO_DISTURBANCE, 1e-3)
    assert x[12] == pytest.approx(400.0 * (1 - math.exp(-1.0)), rel=1e-9)


def test_non_finite_rotor_command_is_refused():
    plant = Plant(P)
    with pytest.raises(ValueError, match="not finite"):
        plant.step(plant.initial_state(), (math.nan, 0.0, 0.0, 0.0), NO_DISTURBANCE, 1e-3)


def _spec_derivative(y, thrust, torque, residual, d):
    """SPEC §2 (paper eq. 9 and 14) written out from Table 1's definitions, independently of the plant."""
    ixx, iyy, izz = P.inertia_kg_m2
    kax, kay, kaz = P.drag_rotational_n_m_s2
    kdx, kdy, kdz = P.drag_translational_n_s_m
    jr, m, g, l = P.rotor_inertia_kg_m2, P.mass_kg, P.gravity_m_s2, P.arm_length_m
    phi, dphi, th, dth, psi, dpsi, _, vx, _, vy, _, vz = y
    tau_phi, tau_th, tau_psi = torque[0] / l, torque[1] / l, torque[2]  # T1 − T3, T2 − T4, τψ
    return (
        dphi, (iyy - izz) / ixx * dth * dpsi - jr / ixx * residual * dth - kax / ixx * dphi ** 2
        + l / ixx * tau_phi + d[3],
        dth, (izz - ixx) / iyy * dphi * dpsi + jr / iyy * residual * dphi - kay / iyy * dth ** 2
        + l / iyy * tau_th + d[4],
        dpsi, (ixx - iyy) / izz * dphi * dth - kaz / izz * dpsi ** 2 + tau_psi / izz + d[5],
        vx, -kdx / m * vx + thrust / m * (math.cos(phi) * math.sin(th) * math.cos(psi)
                                          + math.sin(phi) * math.sin(psi)) + d[0],
        vy, -kdy / m * vy + thrust / m * (math.cos(phi) * math.sin(th) * math.sin(psi)
                                          - math.sin(phi) * math.cos(psi)) + d[1],
        vz, -kdz / m * vz + thrust / m * math.cos(phi) * math.cos(th) - g + d[2],
    )


_STATE = st.tuples(*[st.floats(-2.0, 2.0)] * 12)
_DIST = st.tuples(*[st.floats(-1.0, 1.0)] * 6)


@given(_STATE, st.floats(0.0, 40.0), st.tuples(*[st.floats(-1.0, 1.0)] * 3), st.floats(-200.0, 200.0), _DIST)
def test_derivative_is_the_papers_model(y, thrust, torque, residual, d):
    got = Plant(P).derivative(y, thrust, torque, residual, d)
    assert got == pytest.approx(_spec_derivative(y, thrust, torque, residual, d), rel=1e-12, abs=1e-12)


@given(_STATE, st.tuples(*[st.floats(0.0, 600.0)] * 4), st.tuples(*[st.floats(0.0, 600.0)] * 4), _DIST,
       st.sampled_from([1e-3, 4e-3]))
def test_step_is_rk4_of_the_model_with_exact_rotor_lag(y, w0, cmd, d, dt):
    """Airborne: one step is classical RK4 of SPEC §2 under the wrench model.mix gives for the rotor speeds
    of the first-order lag at the stage times t, t + dt/2, t + dt."""
    y = y[:10] + (5.0 + y[10], y[11])  # well above the ground
    lo, hi = P.rotor_speed_min_rad_s, P.rotor_speed_max_rad_s
    c = [min(max(v, lo), hi) for v in cmd]

    def f(state, tau):
        a = math.exp(-tau / P.motor_time_constant_s)
        w = tuple(ci + (wi - ci) * a for wi, ci in zip(w0, c))
        return _spec_derivative(state, *mix(P, w), d), w

    k1, _ = f(y, 0.0)
    k2, _ = f([a + 0.5 * dt * b for a, b in zip(y, k1)], 0.5 * dt)
    k3, _ = f([a + 0.5 * dt * b for a, b in zip(y, k2)], 0.5 * dt)
    k4, w1 = f([a + dt * b for a, b in zip(y, k3)], dt)
    want = [a + dt / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4)]
    got = Plant(P).step(y + w0, cmd, d, dt)
    assert got[:12] == pytest.approx(want, rel=1e-9, abs=1e-12)
    assert got[12:] == pytest.approx(w1, rel=1e-12)
