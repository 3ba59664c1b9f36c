"""Thrust vector and tilt (SPEC §3), its saturations, and the torque limits shared by all controllers."""
import math

import pytest
from hypothesis import given, strategies as st

from quadfo_mav.config import load_vehicle
from quadfo_mav.controllers.attitude_reference import CommandFilter
from quadfo_mav.controllers.thrust_vector import ThrustVectorLimits, thrust_vector, thrust_vector_limited, torque_limits
from quadfo_mav.model import allocate, mix
from quadfo_mav.state import SAT_THRUST, SAT_TILT, SAT_VERTICAL

P = load_vehicle()
M, G = P.mass_kg, P.gravity_m_s2
LIM = ThrustVectorLimits.of(P, uc_min_m_s2=2.0, tilt_max_deg=35.0)
WIDE = ThrustVectorLimits.of(P, uc_min_m_s2=1e-3, tilt_max_deg=80.0)


def test_hover():
    t, phi, theta, flags = thrust_vector(0.0, 0.0, G, 0.0, M, LIM)
    assert t == pytest.approx(M * G) and phi == 0.0 and theta == 0.0 and flags == 0


def test_signs_of_spec_3():
    _, phi, theta, _ = thrust_vector(0.0, 1.0, G, 0.0, M, LIM)
    assert phi < 0.0 and theta == pytest.approx(0.0)  # +Ub (towards +y, west) → roll negative
    _, phi, theta, _ = thrust_vector(1.0, 0.0, G, 0.0, M, LIM)
    assert theta > 0.0 and phi == pytest.approx(0.0)  # +Ua (north) → pitch positive (nose down in FLU)
    # with yaw 90° (nose west), a west acceleration is a pitch, not a roll
    _, phi, theta, _ = thrust_vector(0.0, 1.0, G, math.pi / 2, M, LIM)
    assert theta > 0.0 and phi == pytest.approx(0.0, abs=1e-12)


@given(st.floats(-8, 8), st.floats(-8, 8), st.floats(3, 25), st.floats(-math.pi, math.pi))
def test_attitude_reproduces_the_commanded_force(ua, ub, uc, psi):
    """Unsaturated: the model's thrust direction (SPEC §2) at (φd, θd, ψd) times T/m gives back (Ua, Ub, Uc)."""
    t, phi, th, flags = thrust_vector(ua, ub, uc, psi, M, WIDE)
    if flags:
        return
    cp, sp, ct, st_, cs, ss = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
    f = (t / M) * (cp * st_ * cs + sp * ss), (t / M) * (cp * st_ * ss - sp * cs), (t / M) * cp * ct
    assert f == pytest.approx((ua, ub, uc), abs=1e-9)


def test_saturation_flags():
    _, _, _, flags = thrust_vector(0.0, 0.0, -5.0, 0.0, M, LIM)
    assert flags & SAT_VERTICAL
    t, phi, theta, flags, ua, ub, uc = thrust_vector_limited(30.0, 0.0, G, 0.0, M, LIM)
    assert flags & SAT_TILT and not flags & SAT_VERTICAL
    assert theta == pytest.approx(math.radians(35.0)) and uc == pytest.approx(G)
    t, *_, flags2 = thrust_vector(0.0, 0.0, 100.0, 0.0, M, LIM)
    assert flags2 & SAT_THRUST and t == pytest.approx(P.thrust_max_n)
    assert thrust_vector(0.0, 0.0, G, 0.0, M, LIM)[3] == 0


@given(st.floats(-50, 50), st.floats(-50, 50), st.floats(-50, 50), st.floats(-4, 4))
def test_tilt_never_exceeds_the_limit(ua, ub, uc, psi):
    t, phi, theta, _ = thrust_vector(ua, ub, uc, psi, M, LIM)
    tilt = math.acos(math.cos(phi) * math.cos(theta))
    assert tilt <= math.radians(35.0) + 1e-9
    assert P.thrust_min_n <= t <= P.thrust_max_n


CLAMP = torque_limits(P)


@given(st.floats(0.0, 1.0), st.floats(-5, 5), st.floats(-5, 5), st.floats(-0.5, 0.5))
def test_torque_clamp_is_feasible_and_minimal(frac, tx, ty, tz):
    thrust = P.thrust_min_n + frac * (P.thrust_max_n - P.thrust_min_n)
    cx, cy, cz, sat = CLAMP(thrust, tx, ty, tz)
    omega, _ = allocate(P, thrust, (cx, cy, cz))
    t2, tau, _ = mix(P, omega)
    assert t2 == pytest.approx(thrust, abs=1e-9)
    assert tau == pytest.approx((cx, cy, cz), abs=1e-9)  # producible as clamped
    if not sat:
        assert (cx, cy, cz) == (tx, ty, tz)
    else:
        assert (cx, cy, cz) != (tx, ty, tz)
        assert abs(cx) <= abs(tx) and abs(cy) <= abs(ty) and abs(cz) <= abs(tz)


def test_command_filter_tracks_a_step_with_consistent_derivatives():
    dt = 1e-3
    f = CommandFilter(dt, 50.0, 1.0, channels=1, rate_max=3.0, acc_max=100.0)
    xs, vs, accs = [], [], []
    f.update([0.0])
    for _ in range(2000):
        x, v, a = f.update([0.5])
        xs.append(x[0]), vs.append(v[0]), accs.append(a[0])
    assert xs[-1] == pytest.approx(0.5, abs=1e-6)
    assert max(abs(a) for a in accs) <= 100.0 + 1e-9 and max(abs(v) for v in vs) <= 3.0 + 1e-9
    assert max(xs) <= 0.5 + 1e-9  # critically damped: no overshoot
    # reported rate and acceleration are the derivatives of the reported reference
    for k in range(1, 1999):
        assert (xs[k + 1] - xs[k]) / dt == pytest.approx(vs[k] + 0.5 * accs[k] * dt, abs=1e-9)
        assert (vs[k + 1] - vs[k]) / dt == pytest.approx(accs[k], abs=1e-6)


@pytest.mark.parametrize("dt", (1e-3, 4e-3, 0.02, 0.1))
def test_command_filter_is_stable_at_any_controller_step(dt):
    f = CommandFilter(dt, 50.0, 1.0, channels=2, rate_max=3.0, acc_max=100.0)
    x = None
    for _ in range(int(round(3.0 / dt))):
        x, v, a = f.update([0.3, -0.2])
    assert x == pytest.approx([0.3, -0.2], abs=1e-4) and max(abs(vi) for vi in v) < 1e-3
