"""Setpoint encoding, the never-NaN guard, the thrust model and the telemetry assembler, without sockets."""
import math

import pytest
from hypothesis import given, strategies as st

from quadfo_mav import frames
from quadfo_mav.config import ConfigError, load_vehicle
from quadfo_mav.mavlink import px4
from quadfo_mav.mavlink.actuator_scaling import actuator_to_wrench
from quadfo_mav.mavlink.codec import Codec, mavlink2
from quadfo_mav.offboard.settings import load_offboard
from quadfo_mav.offboard.setpoints import (
    ActuatorSetpoint, AttitudeSetpoint, SetpointGuard, actuator_setpoint, attitude_setpoint, idle_actuator,
    idle_attitude, limit_tilt)
from quadfo_mav.offboard.telemetry import TelemetryAssembler
from quadfo_mav.offboard.thrust_model import ThrustModel, ThrustModelConfig

VEHICLE = load_vehicle()
angle = st.floats(-1.2, 1.2)


def roundtrip(msg):
    tx, rx = Codec(1, 191), Codec(255, 0)
    out = rx.decode(tx.encode(msg))
    assert len(out) == 1
    return out[0]


def close(a, b, tol=1e-6):
    return all(abs(x - y) <= tol for x, y in zip(a, b))


# ---------------------------------------------------------------- attitude
def test_attitude_setpoint_quaternion_is_ned_to_frd_of_known_angles():
    h = math.radians(10) / 2
    # roll right 10° (same sign in both frames)
    assert close(attitude_setpoint(0, (math.radians(10), 0, 0), 0.5).q, (math.cos(h), math.sin(h), 0, 0))
    # NWU pitch +10° is nose down: NED pitch −10°
    assert close(attitude_setpoint(0, (0, math.radians(10), 0), 0.5).q, (math.cos(h), 0, -math.sin(h), 0))
    # NWU yaw +10° (towards west) is NED heading −10°
    assert close(attitude_setpoint(0, (0, 0, math.radians(10)), 0.5).q, (math.cos(h), 0, 0, -math.sin(h)))


@given(st.tuples(angle, angle, st.floats(-3.1, 3.1)), st.floats(0.0, 1.0), st.integers(0, 2**32 - 1))
def test_attitude_setpoint_encodes_and_decodes_to_the_same_attitude(e, thrust, t_ms):
    sp = attitude_setpoint(t_ms, e, thrust)
    m = roundtrip(sp.message(1, 1))
    assert m.get_type() == "SET_ATTITUDE_TARGET"
    assert (m.time_boot_ms, m.target_system, m.target_component, m.type_mask) == (t_ms, 1, 1, 7)
    assert abs(m.thrust - thrust) < 1e-6
    back = frames.euler_ned_to_nwu(frames.quat_to_euler(tuple(m.q)))
    assert close(back[:2], e[:2], 1e-5) and abs(frames.wrap_pi(back[2] - e[2])) < 1e-5


@given(st.tuples(st.floats(-3.0, 3.0), st.floats(-1.5, 1.5), st.floats(-3, 3)), st.floats(0.1, 1.2))
def test_tilt_limit_keeps_direction_and_bounds_the_tilt(e, tmax):
    out, active = limit_tilt(e, tmax)
    tilt = math.acos(max(-1.0, min(1.0, math.cos(out[0]) * math.cos(out[1]))))
    tilt_in = math.acos(max(-1.0, min(1.0, math.cos(e[0]) * math.cos(e[1]))))
    assert tilt <= tmax + 1e-9
    assert active == (tilt_in > tmax + 1e-12) or abs(tilt_in - tmax) < 1e-9
    assert out[2] == e[2]
    if not active:
        assert out == e


def test_tilt_limit_example():
    out, active = limit_tilt((0.0, math.radians(50), 0.1), math.radians(35))
    assert active and close(out, (0.0, math.radians(35), 0.1), 1e-12)


# ---------------------------------------------------------------- actuator
def test_actuator_setpoint_normalises_with_the_vehicle_limits_and_round_trips_with_the_sitl_scaling():
    mx, my, mz = VEHICLE.torque_max_flu_nm
    sp, clipped = actuator_setpoint(4000, VEHICLE.weight_n, (0.5 * mx, 0.25 * my, -0.1 * mz), VEHICLE)
    assert not clipped
    assert close(sp.controls, (0.5, -0.25, 0.1, VEHICLE.weight_n / VEHICLE.thrust_max_n), 1e-12)
    thrust, torque = actuator_to_wrench(VEHICLE, sp.controls)  # the SITL's own inverse
    assert abs(thrust - VEHICLE.weight_n) < 1e-9 and close(torque, (0.5 * mx, 0.25 * my, -0.1 * mz), 1e-9)
    m = roundtrip(sp.message(1, 1))
    assert (m.time_usec, m.group_mlx) == (4000, 0) and len(m.controls) == 8 and m.controls[4:] == [0.0] * 4


def test_actuator_setpoint_clamps():
    sp, clipped = actuator_setpoint(0, 1e3, (1e3, -1e3, 1e3), VEHICLE)
    assert clipped and sp.controls == (1.0, 1.0, -1.0, 1.0)
    sp, clipped = actuator_setpoint(0, -5.0, (0, 0, 0), VEHICLE)
    assert clipped and sp.controls[3] == 0.0
    mx = VEHICLE.torque_max_flu_nm[0]
    sp, clipped = actuator_setpoint(0, VEHICLE.thrust_max_n, (mx, 0, 0), VEHICLE)  # at the bounds: not clipped
    assert not clipped and sp.controls == (1.0, 0.0, 0.0, 1.0)
    for bad in (math.nan, math.inf):  # never clamped into a valid command
        sp, clipped = actuator_setpoint(0, 1.0, (bad, 0, 0), VEHICLE)
        assert not clipped and all(math.isnan(v) for v in sp.controls)


# ---------------------------------------------------------------- guard
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_guard_never_lets_a_non_finite_setpoint_out(bad):
    g = SetpointGuard()
    good = attitude_setpoint(10, (0.1, 0.0, 0.0), 0.5)
    assert g.check(good, idle_attitude(10, 0.0)) == (good, True)
    sp, ok = g.check(attitude_setpoint(14, (bad, 0.0, 0.0), 0.5), idle_attitude(14, 0.0))
    assert not ok and sp == good.restamp(14)
    sp, ok = g.check(AttitudeSetpoint(18, (1.0, 0.0, 0.0, 0.0), bad), idle_attitude(18, 0.0))
    assert not ok and sp.time_boot_ms == 18 and sp.thrust == 0.5
    # nothing safe sent yet: the idle fallback
    g2 = SetpointGuard()
    sp, ok = g2.check(actuator_setpoint(4000, bad, (0, 0, 0), VEHICLE)[0], idle_actuator(4000))
    assert not ok and sp == ActuatorSetpoint(4000, (0.0, 0.0, 0.0, 0.0))
    sp, ok = g2.check(None, idle_actuator(8000))
    assert not ok and sp.time_usec == 8000
    assert all(math.isfinite(v) for v in sp.values())


# ---------------------------------------------------------------- thrust model
def cfg(**kw):
    base = dict(hover_thrust=0.5, thrust_min=0.0, thrust_max=1.0)
    base.update(kw)
    return ThrustModelConfig(**base)


def test_thrust_model_is_linear_through_the_hover_thrust():
    m = ThrustModel(cfg(hover_thrust=0.4), 2.0, 9.8)
    assert m.normalise(19.6) == pytest.approx(0.4)
    assert m.normalise(9.8) == pytest.approx(0.2)
    assert m.thrust_n(0.4) == pytest.approx(19.6)
    assert m.normalise(1e3) == 1.0 and m.clamped
    assert m.normalise(-1.0) == 0.0 and m.clamped
    assert math.isnan(m.normalise(math.inf)) and math.isnan(m.normalise(math.nan))


def test_thrust_model_adapts_towards_the_true_hover_thrust():
    true_h = 0.6
    m = ThrustModel(cfg(hover_thrust=0.5, adapt=True, adapt_time_constant_s=0.5), 2.0, 9.8)
    vz, t, dt = 0.0, 0.0, 0.004
    for _ in range(5000):  # hover controller with integral action on top: u keeps the vehicle level
        u = m.normalise(19.6 * true_h / m.hover)  # the controller asks what truly hovers
        acc = 9.8 * u / true_h - 9.8
        vz += acc * dt
        t += dt
        m.observe(t, vz, 0.0, 0.0, airborne=True)
    assert abs(m.hover - true_h) < 0.01
    # and from a biased command: it moves the right way
    m = ThrustModel(cfg(hover_thrust=0.5, adapt=True, adapt_time_constant_s=1.0), 2.0, 9.8)
    vz = 0.0
    for i in range(1, 500):
        u = m.normalise(19.6)
        vz += (9.8 * u / true_h - 9.8) * dt
        m.observe(i * dt, vz, 0.0, 0.0, airborne=True)
    assert m.hover > 0.5


def test_thrust_model_does_not_adapt_when_off_or_on_ground():
    m = ThrustModel(cfg(), 2.0, 9.8)
    m.normalise(19.6)
    for i in range(100):
        m.observe(i * 0.01, -i * 0.1, 0, 0, airborne=True)
    assert m.hover == 0.5
    m = ThrustModel(cfg(adapt=True), 2.0, 9.8)
    m.normalise(19.6)
    for i in range(100):
        m.observe(i * 0.01, -i * 0.1, 0, 0, airborne=False)
    assert m.hover == 0.5


# ---------------------------------------------------------------- telemetry
def att(t_ms, roll=0.0, pitch=0.0, yaw=0.0, p=0.0, q=0.0, r=0.0):
    return mavlink2.MAVLink_attitude_message(t_ms, roll, pitch, yaw, p, q, r)


def pos(t_ms, x=0.0, y=0.0, z=0.0, vx=0.0, vy=0.0, vz=0.0):
    return mavlink2.MAVLink_local_position_ned_message(t_ms, x, y, z, vx, vy, vz)


def test_state_is_assembled_in_the_paper_frame_and_stamped_with_vehicle_time():
    a = TelemetryAssembler()
    assert a.feed(pos(996, 1.0, 2.0, -3.0, 0.1, 0.2, -0.3)) is None
    s = a.feed(att(1000, 0.1, 0.2, 0.3, 0.01, 0.02, 0.03))
    assert s is not None and s.t_s == 1.0 and a.tick_stamp_us == 1_000_000
    assert s.pos_nwu_m == (1.0, -2.0, 3.0) and s.vel_nwu_m_s == (0.1, -0.2, 0.3)
    ref = frames.state_from_ned(1.0, (1.0, 2.0, -3.0), (0.1, 0.2, -0.3), (0.1, 0.2, 0.3), (0.01, 0.02, 0.03))
    assert s == ref
    assert a.position_age_s == pytest.approx(0.004)


def test_duplicates_and_out_of_order_samples_never_move_time_backwards():
    a = TelemetryAssembler(control_period_s=0.004)
    a.feed(pos(0))
    times = []
    for t in (4, 8, 8, 4, 12, 0, 16, 16, 20):
        s = a.feed(att(t))
        if s is not None:
            times.append(s.t_s)
    assert times == [0.004, 0.008, 0.012, 0.016, 0.020]
    assert a.counters["attitude_duplicate"] == 2 and a.counters["attitude_out_of_order"] == 2


def test_non_finite_implausible_and_jumping_samples_are_dropped_and_counted():
    a = TelemetryAssembler()
    a.feed(pos(0))
    assert a.feed(att(4, roll=math.nan)) is None
    assert a.feed(att(4, p=1e6)) is None
    assert a.feed(pos(4, x=math.inf)) is None
    assert a.feed(pos(4, x=2e5, vz=math.nan)) is None  # non-finite wins over implausible
    assert a.feed(pos(4, vx=-250.0)) is None
    assert a.feed(att(4)) is not None
    assert a.feed(att(4 + 5000)) is None  # 5 s jump: a corrupt stamp must not lock out the real ones
    assert a.feed(att(8)) is not None
    c = a.counters
    assert (c["attitude_nonfinite"], c["attitude_implausible"], c["position_nonfinite"], c["attitude_time_jump"]) == (1, 1, 2, 1)
    assert c["position_implausible"] == 1


def test_faster_telemetry_is_decimated_to_the_control_rate_on_vehicle_time():
    a = TelemetryAssembler(control_period_s=0.004)
    a.feed(pos(0))
    ticks = [s.t_s for t in range(1, 41) if (s := a.feed(att(t))) is not None]
    assert len(ticks) == 10 and ticks[0] == 0.001 and ticks[1] == 0.005


def test_pair_rule_ticks_once_both_samples_of_a_stamp_are_in_whatever_the_order():
    a = TelemetryAssembler(tick_on="attitude_and_position")
    assert a.feed(att(4)) is None and a.feed(pos(4)) is not None
    assert a.feed(pos(8)) is None and a.feed(att(8)) is not None
    assert a.feed(att(8)) is None  # duplicate


def test_position_age_flags_stale_position():
    a = TelemetryAssembler(max_position_age_s=0.5)
    a.feed(pos(0))
    a.feed(att(400))
    assert not a.position_stale
    a.feed(att(600))
    assert a.position_stale


def test_odometry_with_body_velocity_and_quaternion_attitude():
    a = TelemetryAssembler(attitude_source="ODOMETRY", position_source="ODOMETRY")
    yaw = math.radians(90)  # facing east: body forward speed is east speed
    q = frames.euler_to_quat((0.0, 0.0, yaw))
    m = mavlink2.MAVLink_odometry_message(2_000_000, 1, 12, 1.0, 2.0, -3.0, q, 1.0, 0.0, 0.0, 0, 0, 0.1,
                                          [math.nan] * 21, [math.nan] * 21)
    s = a.feed(m)
    assert s is not None and s.t_s == 2.0
    assert close(s.vel_nwu_m_s, (0.0, -1.0, 0.0)) and close(s.euler_rad, (0.0, 0.0, -yaw))
    a2 = TelemetryAssembler(attitude_source="ATTITUDE_QUATERNION")
    a2.feed(pos(0))
    s = a2.feed(mavlink2.MAVLink_attitude_quaternion_message(4, *frames.euler_to_quat((0.1, 0.2, 0.3)), 0, 0, 0))
    assert close(s.euler_rad, (0.1, -0.2, -0.3), 1e-6)


# ---------------------------------------------------------------- settings
def test_bundled_offboard_config_loads_and_overrides_are_validated():
    c = load_offboard()
    assert c.rate_hz == 250.0 and c["failsafe"]["action"] == "land"
    assert load_offboard(overrides={"control": {"rate_hz": 100}}).rate_hz == 100
    for ov, word in [({"control": {"rate_hz": 0}}, "control.rate_hz"),
                     ({"failsafe": {"action": "explode"}}, "failsafe.action"),
                     ({"telemetry": {"stale_timout_s": 1}}, "telemetry.stale_timout_s"),
                     ({"thrust_model": {"thrust_min": 0.9, "thrust_max": 0.8}}, "thrust_model.thrust_min"),
                     ({"thrust_model": {"hover_thrust": 0.95}}, "thrust_model.hover_thrust")]:
        with pytest.raises(ConfigError, match=word.replace(".", r"\.")):
            load_offboard(overrides=ov)


def test_sequence_config_asks_attitude_at_the_control_period():
    s = load_offboard().sequence(duration_s=5.0, rate_hz=200.0)
    # the ATTITUDE rate last (it engages a lockstep simulator), after the position and the streams turned off
    assert s.rate_requests[-1] == (mavlink2.MAVLINK_MSG_ID_ATTITUDE, 5000.0)
    assert s.rate_requests[-2] == (mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 5000.0)
    assert (mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU, -1.0) in s.rate_requests
    assert s.duration_s == 5.0 and s.allowed_types == (px4.MAV_TYPE_QUADROTOR,)


def test_a_corrupt_first_stamp_does_not_lock_the_stream_out_and_time_never_goes_back():
    a = TelemetryAssembler()
    a.feed(att(2**32 - 1))  # corrupt first attitude stamp, no tick yet (no position)
    ticks = [s.t_s for t in range(1000, 1200, 4) if (a.feed(pos(t)), s := a.feed(att(t)))[1] is not None]
    assert ticks and ticks == sorted(ticks) and ticks[0] < 2.0
    assert a.counters["attitude_reanchor_accepted"] == 1
    # once a tick has used a stamp, nothing older is ever accepted again
    b = TelemetryAssembler()
    b.feed(pos(0))
    assert b.feed(att(5000)) is not None
    assert all(b.feed(att(t)) is None for t in range(100, 400, 4))
