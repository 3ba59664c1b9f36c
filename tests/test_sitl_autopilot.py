"""The vehicle without sockets: modes, arming, offboard acceptance, failsafe timing, bad setpoints, physics guards."""

import math

import pytest
from hypothesis import given, settings, strategies as st

from quadfo_mav.mavlink import px4
from sitl import autopilot as A
from sitl.server import Sitl, SitlOptions

NAN = float("nan")
LEVEL_Q = (1.0, 0.0, 0.0, 0.0)


def make(**params):
    return Sitl(SitlOptions(links=(), params=params))


def att_sp(s, thrust=0.5, mask=px4.ATT_MASK_ATTITUDE_THRUST, q=LEVEL_Q, rates=(0.0, 0.0, 0.0)):
    return s.autopilot.attitude_setpoint(s.vehicle.t_us, mask, q, rates, thrust, (0.0, 0.0, 0.0))


def events(s):
    s.flush_events()
    out = [t for _, _, t in s.statustexts]
    s.statustexts.clear()
    return out


def test_boot_state():
    s = make()
    ap = s.autopilot
    assert ap.mode == A.HOLD and not ap.armed
    assert ap.custom_mode == px4.custom_mode(4, 3)
    assert ap.system_status == px4.MAV_STATE_STANDBY
    assert ap.landed_state == px4.MAV_LANDED_STATE_ON_GROUND


def test_arm_refusal_reasons_and_force():
    s = make(QF_SIM_ARM_FAIL=1)
    ap = s.autopilot
    assert ap.command(px4.MAV_CMD_COMPONENT_ARM_DISARM, (1, 0, 0, 0, 0, 0, 0)) == A.TEMP_REJECTED
    assert any("Preflight Fail" in t for t in events(s))
    assert not ap.armed
    assert ap.command(px4.MAV_CMD_COMPONENT_ARM_DISARM, (1, px4.ARM_FORCE_MAGIC, 0, 0, 0, 0, 0)) == A.ACCEPTED
    assert ap.armed
    # out-of-range param1 is DENIED, NaN too
    assert ap.command(px4.MAV_CMD_COMPONENT_ARM_DISARM, (2, 0, 0, 0, 0, 0, 0)) == A.DENIED
    assert ap.command(px4.MAV_CMD_COMPONENT_ARM_DISARM, (NAN, 0, 0, 0, 0, 0, 0)) == A.DENIED


def test_arm_refused_in_offboard_without_stream_and_in_land():
    s = make()
    ap = s.autopilot
    att_sp(s)
    assert ap.set_mode(*A.OFFBOARD) == A.ACCEPTED
    s.step(1500)  # stream dies (disarmed: no failsafe action needed)
    assert ap.arm() == A.TEMP_REJECTED
    assert any("offboard" in t.lower() for t in events(s))
    ap.set_mode(*A.LAND)
    assert ap.arm() == A.TEMP_REJECTED


def test_offboard_rejected_without_stream_accepted_with_one():
    s = make()
    ap = s.autopilot
    assert ap.set_mode(*A.OFFBOARD) == A.TEMP_REJECTED
    assert any("Offboard denied" in t for t in events(s))
    # a thrust-ignoring setpoint is not a live stream
    assert att_sp(s, mask=px4.ATT_MASK_ATTITUDE_THRUST | px4.ATT_IGNORE_THRUST) == "not_live"
    assert ap.set_mode(*A.OFFBOARD) == A.TEMP_REJECTED
    assert att_sp(s) == "ok"
    assert ap.set_mode(*A.OFFBOARD) == A.ACCEPTED
    assert ap.mode == A.OFFBOARD


def test_offboard_min_stream_duration_param():
    s = make(QF_OFB_MIN_T=1.0)
    ap = s.autopilot
    att_sp(s)
    assert ap.set_mode(*A.OFFBOARD) == A.TEMP_REJECTED
    for _ in range(11):
        s.step(100)
        att_sp(s)
    assert ap.set_mode(*A.OFFBOARD) == A.ACCEPTED


def _hover_in_offboard(s, thrust=0.5, secs=1.0):
    ap = s.autopilot
    att_sp(s, thrust)
    assert ap.arm() == A.ACCEPTED
    assert ap.set_mode(*A.OFFBOARD) == A.ACCEPTED
    for _ in range(int(secs * 50)):
        att_sp(s, thrust)
        s.step(20)


def test_thrust_above_hover_climbs():
    s = make()
    _hover_in_offboard(s, 0.6, 1.0)
    assert s.vehicle.published().pos_ned[2] < -0.3
    assert s.vehicle.published().vel_ned[2] < 0


@pytest.mark.parametrize("timeout_s", [1.0, 0.5])
def test_offboard_loss_failsafe_timing(timeout_s):
    s = make(COM_OF_LOSS_T=timeout_s)
    _hover_in_offboard(s, 0.6, 1.0)
    last = s.autopilot.last_live_us
    events(s)
    while s.autopilot.mode == A.OFFBOARD and s.vehicle.t_us < last + 5_000_000:
        s.step(1)
    dt = (s.autopilot.failsafe_t_us - last) * 1e-6
    assert timeout_s <= dt <= timeout_s + 0.004  # within one 4 ms control period
    assert s.autopilot.mode == A.LAND and s.autopilot.failsafe == "offboard_loss"
    assert s.autopilot.system_status == px4.MAV_STATE_CRITICAL
    assert any("Failsafe" in t for t in events(s))
    # it lands and disarms, never keeps the stale setpoint
    s.step(20_000)
    assert not s.autopilot.armed and s.vehicle.on_ground()


@pytest.mark.parametrize("action,mode", [(0, A.POSCTL), (5, A.HOLD), (1, A.ALTCTL), (3, A.RTL)])
def test_offboard_loss_actions(action, mode):
    s = make(COM_OBL_RC_ACT=action)
    _hover_in_offboard(s, 0.6, 1.0)
    s.step(1100)
    assert s.autopilot.mode == mode
    s.step(3000)
    assert s.vehicle.x[10] > 0.2 or mode == A.RTL  # still flying (RTL may be landing later)


def test_offboard_loss_disarm_and_terminate():
    for act in (6, 7):
        s = make(COM_OBL_RC_ACT=act)
        _hover_in_offboard(s, 0.6, 1.0)
        s.step(1100)
        assert s.autopilot.terminated or not s.autopilot.armed
        s.step(3000)
        assert s.vehicle.on_ground() and s.vehicle.x[10] == 0.0


@pytest.mark.parametrize("bad", [
    dict(q=(NAN, 0, 0, 0)), dict(thrust=math.inf), dict(q=(0, 0, 0, 0)), dict(thrust=1.5),
    dict(mask=px4.ATT_MASK_RATES_THRUST, rates=(0.0, NAN, 0.0)),
    dict(mask=px4.ATT_IGNORE_ATTITUDE | px4.ATT_IGNORE_BODY_RATES),
])
def test_bad_attitude_setpoints_rejected(bad):
    s = make()
    before = s.autopilot.sp
    assert att_sp(s, **bad) in ("nonfinite", "bad_quaternion", "out_of_range", "invalid")
    assert s.autopilot.sp is before and s.autopilot.last_live_us is None


def test_bad_position_and_actuator_setpoints_rejected():
    s = make()
    ap = s.autopilot
    assert ap.position_setpoint(0, px4.MAV_FRAME_LOCAL_NED, 0, (NAN, 0, 0), (0, 0, 0), (0, 0, 0), 0, 0) == "nonfinite"
    assert ap.position_setpoint(0, 99, 0, (0, 0, 0), (0, 0, 0), (0, 0, 0), 0, 0) == "invalid"
    all_ignored = px4.POS_IGNORE_POSITION | px4.POS_IGNORE_VELOCITY | px4.POS_IGNORE_ACCEL
    assert ap.position_setpoint(0, px4.MAV_FRAME_LOCAL_NED, all_ignored, (0,) * 3, (0,) * 3, (0,) * 3, 0, 0) == "not_live"
    assert ap.actuator_setpoint(0, 1, (0, 0, 0, 0.5)) == "invalid"
    assert ap.actuator_setpoint(0, 0, (0, math.inf, 0, 0.5)) == "nonfinite"
    assert ap.last_live_us is None


def test_position_setpoint_flies_there():
    s = make()
    ap = s.autopilot
    ap.arm()
    ap.command(px4.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, NAN, NAN, NAN, NAN))
    s.step(8000)
    assert ap.mode == A.HOLD and s.vehicle.x[10] == pytest.approx(2.5, abs=0.1)
    mask = px4.POS_IGNORE_VELOCITY | px4.POS_IGNORE_ACCEL | px4.POS_IGNORE_YAW_RATE
    for _ in range(200):
        ap.position_setpoint(s.vehicle.t_us, px4.MAV_FRAME_LOCAL_NED, mask, (2.0, -1.0, -3.0), (0,) * 3, (0,) * 3, 0.0, 0)
        if ap.mode != A.OFFBOARD:
            assert ap.set_mode(*A.OFFBOARD) == A.ACCEPTED
        s.step(50)
    p = s.vehicle.published().pos_ned
    assert p == pytest.approx((2.0, -1.0, -3.0), abs=0.15)


def test_actuator_hover_thrust_holds_altitude_roughly():
    s = make()
    ap = s.autopilot
    ap.arm()
    ap.actuator_setpoint(0, 0, (0.0, 0.0, 0.0, 0.6))
    ap.set_mode(*A.OFFBOARD)
    for _ in range(50):
        ap.actuator_setpoint(s.vehicle.t_us, 0, (0.0, 0.0, 0.0, 0.6))
        s.step(10)
    assert s.vehicle.x[10] > 0.1  # 0.6 of full scale = 1.2 weights: climbs
    assert abs(s.vehicle.x[0]) < 1e-6 and abs(s.vehicle.x[2]) < 1e-6  # zero torque, no tilt


def test_rejected_commands_and_unsupported():
    s = make()
    ap = s.autopilot
    assert ap.command(12345, (0,) * 7) == A.UNSUPPORTED
    assert ap.command(px4.MAV_CMD_DO_SET_MODE, (1, 99, 0, 0, 0, 0, 0)) == A.DENIED
    assert ap.command(px4.MAV_CMD_DO_SET_MODE, (0, 4, 3, 0, 0, 0, 0)) == A.DENIED
    assert ap.command(px4.MAV_CMD_DO_SET_MODE, (1, 1, 0, 0, 0, 0, 0)) == A.TEMP_REJECTED  # MANUAL: no RC
    assert ap.command(px4.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, NAN, NAN, NAN, NAN)) == A.TEMP_REJECTED  # disarmed
    ap.arm()
    assert ap.command(px4.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, NAN, NAN, NAN, -50.0)) == A.DENIED  # below home
    assert ap.command(px4.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, NAN, NAN, NAN, math.inf)) == A.DENIED
    assert ap.command(px4.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, NAN, NAN, NAN, 488.0 + 5.0)) == A.ACCEPTED
    assert ap.hold_pos[2] == pytest.approx(5.0)


def test_disarm_in_air_needs_force():
    s = make()
    _hover_in_offboard(s, 0.6, 1.0)
    assert s.autopilot.disarm() == A.TEMP_REJECTED
    assert s.autopilot.disarm(force=True) == A.ACCEPTED
    s.step(3000)
    assert s.vehicle.on_ground() and s.vehicle.x[10] == 0.0


def test_param_change_acts_at_once():
    s = make()
    ap = s.autopilot
    s.params.set("MPC_THR_HOVER", 0.25)
    att_sp(s, 0.25)
    assert ap.sp.thrust_n == pytest.approx(s.vehicle.params.weight_n)
    s.params.set("QF_MASS", 3.0)
    assert s.vehicle.params.mass_kg == 3.0 and ap.vehicle.mass_kg == 3.0


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["att", "rates", "act", "pos"]),
                          st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), min_size=8, max_size=8),
                          st.integers(0, 255)), min_size=1, max_size=30))
def test_physics_never_blows_up(seq):
    s = make()
    ap = s.autopilot
    ap.arm(force=True)
    for kind, f, mask in seq:
        t = s.vehicle.t_us
        if kind == "att":
            ap.attitude_setpoint(t, mask, tuple(f[:4]), tuple(f[4:7]), f[7], (0.0, 0.0, f[7]))
        elif kind == "rates":
            ap.attitude_setpoint(t, mask | 128, tuple(f[:4]), tuple(f[4:7]), f[7], (0.0, 0.0, 0.0))
        elif kind == "act":
            ap.actuator_setpoint(t, 0, tuple(f[:4]))
        else:
            ap.position_setpoint(t, 1, mask << 3, tuple(f[:3]), tuple(f[3:6]), (0.0, 0.0, f[6]), f[7], 0.0)
        if ap.mode != A.OFFBOARD:
            ap.set_mode(*A.OFFBOARD)
        s.step(25)
        x = s.vehicle.x
        assert all(math.isfinite(v) for v in x)
        assert x[10] >= 0.0
    assert s.vehicle.counters["physics_guard"] == 0


@pytest.mark.parametrize("scale", [1.0, 0.0])
def test_scenario_disturbance_acts_from_offboard_entry(scale):
    s = Sitl(SitlOptions(links=(), scenario="paper", params={"SIM_DIST_SCALE": scale}))
    ap = s.autopilot
    ap.arm()
    ap.actuator_setpoint(0, 0, (0.0, 0.0, 0.0, 0.55))
    s.step(500)
    assert s.vehicle.dist_t0_us is None  # not before OFFBOARD
    ap.set_mode(*A.OFFBOARD)
    for _ in range(100):
        ap.actuator_setpoint(s.vehicle.t_us, 0, (0.0, 0.0, 0.0, 0.55))
        s.step(20)
    assert s.vehicle.dist_t0_us is not None
    moved = abs(s.vehicle.x[8]) + abs(s.vehicle.x[0]) + abs(s.vehicle.x[4])
    assert (moved > 1e-3) if scale else (moved < 1e-9)


def _torque_flight(stale_t):
    """Hover on a 250 Hz torque stream for 1 s, then one roll-torque setpoint and silence."""
    s = make(QF_ACT_STALE_T=stale_t)
    ap = s.autopilot
    ap.arm()
    hover = s.vehicle.params.weight_n / s.vehicle.params.thrust_max_n
    ap.actuator_setpoint(0, 0, (0.0, 0.0, 0.0, hover + 0.05))
    ap.set_mode(*A.OFFBOARD)
    for _ in range(250):
        assert ap.actuator_setpoint(s.vehicle.t_us, 0, (0.0, 0.0, 0.0, hover + 0.05)) == "ok"
        s.step(4)
    ap.actuator_setpoint(s.vehicle.t_us, 0, (0.0, 0.0, 0.0, hover))
    s.step(4)
    events(s)
    z0 = s.vehicle.x[10]
    ap.actuator_setpoint(s.vehicle.t_us, 0, (0.3, 0.0, 0.0, hover))  # the stream stops after this one
    return s, ap, z0


def test_stale_torque_setpoint_holds_level_until_the_loss_failsafe():
    s, ap, z0 = _torque_flight(0.02)
    omega = ap.sp.omega
    for _ in range(20):  # within QF_ACT_STALE_T the setpoint is flown as it is
        s.step(1)
        assert s.vehicle.omega_cmd == pytest.approx(omega)
    worst = 0.0
    for _ in range(950):  # then the vehicle's own level hold, until COM_OF_LOSS_T
        s.step(1)
        worst = max(worst, abs(s.vehicle.published().euler_ned[0]), abs(s.vehicle.published().euler_ned[1]))
    assert ap.mode == A.OFFBOARD and ap.counters["actuator_stale_hold"] == 1
    assert worst < 0.15 and s.vehicle.x[10] > 0.5 * z0, (worst, s.vehicle.x[10], z0)
    assert "Offboard: actuator setpoint stale, holding level" in events(s)
    s.step(60)
    assert ap.failsafe == "offboard_loss" and ap.mode == A.LAND
    # a fresh torque setpoint after a stale hold is flown at once again (no failsafe here: new flight)
    s2, ap2, _ = _torque_flight(0.02)
    s2.step(40)
    ap2.actuator_setpoint(s2.vehicle.t_us, 0, (0.0, 0.0, 0.0, 0.5))
    s2.step(1)
    assert s2.vehicle.omega_cmd == pytest.approx(ap2.sp.omega)


def test_stale_torque_hold_off_flies_the_last_torques():
    s, ap, z0 = _torque_flight(0.0)
    s.step(500)
    assert ap.counters["actuator_stale_hold"] == 0
    assert abs(s.vehicle.published().euler_ned[0]) > 0.5  # the old behaviour: the held torque rolls it over


def test_long_statustext_goes_out_as_mavlink2_chunks():
    s = make()
    sent = []
    s.broadcast = sent.append
    s.say(px4.MAV_SEVERITY_INFO, "short")
    text = "x" * 60 + "y" * 30
    s.say(px4.MAV_SEVERITY_INFO, text)
    s.say(px4.MAV_SEVERITY_INFO, "z" * 100)  # a full last chunk: an empty one ends the text
    txt = [m.text.encode() if isinstance(m.text, str) else bytes(m.text) for m in sent]
    assert (txt[0], sent[0].id, sent[0].chunk_seq) == (b"short", 0, 0)
    a, b = sent[1:3], sent[3:]
    assert [m.chunk_seq for m in a] == [0, 1] and {m.id for m in a} == {1}
    assert b"".join(txt[1:3]) == text.encode()
    assert [m.chunk_seq for m in b] == [0, 1, 2] and {m.id for m in b} == {2} and txt[-1] == b""
    assert all(len(t) <= 50 for t in txt)


def test_physics_guard_catches_a_state_beyond_physical_values():
    """A tumbling plant (the paper's φ̇² drag term grows without bound for negative rates) must never
    reach telemetry packing with values that overflow float32 (robustness finding F10)."""
    from quadfo_mav.config import load_vehicle
    from sitl.vehicle import SimVehicle

    v = SimVehicle(load_vehicle())
    x = list(v.x)
    x[10], x[1] = 5.0, -2e6  # airborne, rolling at an absurd rate
    v.x = tuple(x)
    v.step((0.0, 0.0, 0.0, 0.0))
    assert v.counters["physics_guard"] == 1
    assert all(abs(a) < 1e3 for a in v.x) and v.x[10] == 5.0


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-2.0, 2.0) | st.sampled_from([-1.0, 1.0, 0.0, -1.001, 1.001, -0.0]), min_size=4, max_size=4),
       st.sampled_from([None, "QF_MASS", "QF_TWR"]))
def test_actuator_rotor_speeds_are_those_of_actuator_to_wrench(controls, changed):
    """The autopilot's bound full scale gives the same rotor speeds, bit for bit, as the shared mapping,
    also after a QF_* change of the true vehicle."""
    from quadfo_mav.mavlink.actuator_scaling import actuator_to_wrench

    s = make()
    ap = s.autopilot
    if changed is not None:
        s.params.set(changed, s.params[changed] * 1.25)
    thrust_n, torque = actuator_to_wrench(ap.vehicle, tuple(controls))
    assert ap._actuator_omega(tuple(controls)) == ap.fc.rotor_speeds(thrust_n, torque)
    assert ap._thrust_n == thrust_n
