"""Robustness F9: the excursion failsafe (quadfo_mav/offboard/excursion.py, config/offboard.yaml ``failsafe``).

A flight that diverges from its reference (the attitude output over a delayed link oscillates with growing
amplitude, the tilt setpoint pinned at its limit) is stopped: LAND (``failsafe.action``), exit 3, the reason
logged with the measured value. Pure monitor, then the pilot fed a diverging vehicle, then end to end through
the delay relay (50 ms each way; ~15 s wall).
"""
from __future__ import annotations

import asyncio
import math

import pytest

from quadfo_mav.config import ConfigError, load_vehicle
from quadfo_mav.mavlink import px4
from quadfo_mav.mavlink.codec import Codec, mavlink2 as m
from quadfo_mav.offboard.excursion import ExcursionConfig, ExcursionMonitor, at_tilt_limit, tilt_limit_cos
from quadfo_mav.offboard.pilot import Pilot, PilotSetup
from quadfo_mav.offboard.settings import load_offboard
from quadfo_mav.offboard.state_machine import EXIT_FAILSAFE, Phase
from quadfo_mav.scenario import load_scenario
from quadfo_mav.state import SAT_TILT, Command, ControlOutput
from quadfo_mav.testing.impair import Impairment

VEHICLE = load_vehicle()
RATE = 250.0
TILT_MAX = math.radians(35.0)


# ---------------------------------------------------------------- the pure monitor
def test_monitor_position_error_geofence_and_tilt_saturation():
    mon = ExcursionMonitor(ExcursionConfig(2.0, 3.0, 5.0), (0.0, 0.0, 0.0))
    assert mon.update(0.0, (0.0, 0.0, 0.0), (1.9, 0.0, 0.0), False) is None
    why = mon.update(0.1, (0.0, 0.0, 0.0), (2.1, 0.0, 0.0), False)
    assert "position error 2.10 m" in why and "failsafe.max_position_error_m = 2 m" in why
    assert "position error" in mon.update(0.2, (math.nan, 0.0, 0.0), (0.0, 0.0, 0.0), False)  # NaN is too far
    fence = ExcursionMonitor(ExcursionConfig(0.0, 0.0, 5.0), (1.0, 1.0, 0.0))
    assert fence.update(0.0, (5.0, 3.0, 9.0), (50.0, 0.0, 0.0), False) is None  # 4.47 m; position error off
    assert "geofence: 6.40 m" in fence.update(0.1, (6.0, 5.0, 0.0), (6.0, 5.0, 0.0), False)
    tilt = ExcursionMonitor(ExcursionConfig(0.0, 3.0, 0.0), (0.0, 0.0, 0.0))
    ticks = [i / RATE for i in range(int(2.9 * RATE))]
    assert all(tilt.update(t, (0, 0, 0), (0, 0, 0), True) is None for t in ticks)
    assert tilt.update(2.9 + 1 / RATE, (0, 0, 0), (0, 0, 0), False) is None  # a break restarts the count
    t0 = 3.0
    fired = None
    for i in range(int(4 * RATE)):
        why = tilt.update(t0 + i / RATE, (0, 0, 0), (0, 0, 0), True)
        if why is not None:
            fired = i / RATE
            break
    assert fired == pytest.approx(3.0, abs=1.5 / RATE)
    assert "tilt limit for 3.00 s" in why and "failsafe.max_tilt_saturation_s = 3 s" in why
    off = ExcursionMonitor(ExcursionConfig(0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert not off.cfg.enabled and off.update(99.0, (1e6, 0, 0), (0, 0, 0), True) is None


def test_tilt_limit_margin():
    assert at_tilt_limit((TILT_MAX, 0.0, 1.0), TILT_MAX)
    assert at_tilt_limit((0.0, -math.radians(34.6), 0.0), TILT_MAX)
    assert not at_tilt_limit((math.radians(24.0), 0.0, 0.0), TILT_MAX)
    assert not at_tilt_limit((math.nan, 0.0, 0.0), TILT_MAX)  # non-finite: the setpoint guard's business
    cos_limit = tilt_limit_cos(TILT_MAX)  # precomputed once per flight by the pilot: the same answers
    for e in ((TILT_MAX, 0.0, 1.0), (0.0, -math.radians(34.6), 0.0), (math.radians(24.0), 0.0, 0.0),
              (math.nan, 0.0, 0.0)):
        assert at_tilt_limit(e, TILT_MAX, cos_limit) == at_tilt_limit(e, TILT_MAX)


@pytest.mark.parametrize("key,value", [("max_position_error_m", -1), ("max_tilt_saturation_s", "3 s"),
                                       ("geofence_radius_m", math.nan), ("max_tilt_saturation_s", True)])
def test_bad_failsafe_values_name_the_key(key, value):
    with pytest.raises(ConfigError, match=rf"failsafe\.{key}"):
        load_offboard(overrides={"failsafe": {key: value}})


# ---------------------------------------------------------------- the pilot fed a diverging vehicle
def rx(msg):
    c = Codec(1, 1)
    return c.decode(c.encode(msg))[0]


def hb(mode=px4.custom_mode(px4.MAIN_AUTO, px4.SUB_AUTO_LOITER), armed=False):
    main, sub = px4.decode_custom_mode(mode)
    return rx(m.MAVLink_heartbeat_message(2, 12, px4.base_mode(main, sub, armed), mode, 3, 3))


class Leaner:
    """Hover thrust; leans ``lean_rad`` in roll (its own tilt limit active, as a saturated controller's)."""

    name = "leaner"

    def __init__(self, lean_rad=0.0):
        self.lean = lean_rad

    def reset(self):
        pass

    reset_integrals = reset

    def update(self, state, ref):
        sat = SAT_TILT if self.lean >= TILT_MAX else 0
        return ControlOutput(Command(state.t_s, VEHICLE.weight_n, (0.0, 0.0, 0.0), (self.lean, 0.0, 0.001),
                                     saturation=sat), (0.0,) * 6, (0.0,) * 6)


class Flight:
    """A vehicle that accepts every command; its NWU position follows ``pos(t)`` (t: time since it armed)."""

    def __init__(self, output, ctrl, pos, overrides=None):
        self.p = Pilot(PilotSetup(output=output, rate_hz=RATE, duration_s=20.0, hover_thrust=0.5),
                       load_offboard(overrides=overrides), VEHICLE, ctrl, load_scenario("paper"))
        self.pos, self.now, self.t_ms, self.t_arm_ms = pos, 0.0, 0, None
        self.sent = list(self.p.start(0.0))

    def feed(self, msg):
        out = self.p.handle(msg, self.now)
        pending = [o for o in out if o.get_type() == "COMMAND_LONG"]
        while pending:
            c = pending.pop(0)
            never_sent = c.command == px4.MAV_CMD_SET_MESSAGE_INTERVAL and c.param2 > 0 and \
                int(c.param1) in (m.MAVLINK_MSG_ID_SYS_STATUS, m.MAVLINK_MSG_ID_GPS_RAW_INT)
            result = px4.MAV_RESULT_UNSUPPORTED if never_sent else px4.MAV_RESULT_ACCEPTED  # as a vehicle says so
            more = self.p.handle(rx(m.MAVLink_command_ack_message(c.command, result, 0, 0, 1, 191)), self.now)
            out += more
            pending += [o for o in more if o.get_type() == "COMMAND_LONG"]
        self.sent += out

    def step(self, n=1):
        for _ in range(n):
            self.now += 0.0002
            if self.t_arm_ms is None and self.p.seq.phase == Phase.FLY:
                self.t_arm_ms = self.t_ms  # this sample starts the scenario (its time 0)
            t = 0.0 if self.t_arm_ms is None else (self.t_ms - self.t_arm_ms) / 1000.0
            x, y, z = self.pos(t)
            self.feed(rx(m.MAVLink_attitude_message(self.t_ms, 0, 0, 0, 0, 0, 0)))
            self.feed(rx(m.MAVLink_local_position_ned_message(self.t_ms, x, -y, -z, 0, 0, 0)))
            self.t_ms += 4

    def fly(self, max_s):
        self.feed(hb())
        self.step(260)
        self.feed(hb(px4.custom_mode(px4.MAIN_OFFBOARD), armed=True))
        assert self.p.seq.phase == Phase.FLY
        for _ in range(int(max_s * RATE)):
            self.step()
            if self.p.seq.phase != Phase.FLY:
                break

    def lands(self):
        return [o for o in self.sent if o.get_type() == "COMMAND_LONG" and o.command == px4.MAV_CMD_NAV_LAND]

    def text(self):
        return "\n".join(t for _, _, t in self.p.logs)


def _check_failsafe(f: Flight, what: str):
    assert f.p.finished is not None and f.p.finished.code == EXIT_FAILSAFE, f.text()
    assert len(f.lands()) == 1 and f.lands()[0].param4 != f.lands()[0].param4  # NAV_LAND, NaN yaw: the failsafe's
    assert f"failsafe: excursion: {what}" in f.text()
    n = len([o for o in f.sent if o.get_type().startswith("SET_")])
    f.step(20)
    assert len([o for o in f.sent if o.get_type().startswith("SET_")]) == n  # no setpoint after it


@pytest.mark.parametrize("output", ["attitude", "torque"])
def test_pilot_lands_a_vehicle_drifting_away_from_its_reference(output):
    # the paper reference is (0.6, 0.6, 0.6) m from where the vehicle armed until 10 s, but this vehicle never
    # lifts off (z stays 0), so the takeoff holds the horizontal reference where it armed: (0, 0, 0.6) m
    # (docs/offboard.md, Takeoff). It drifts at 1 m/s in -x: the error crosses failsafe.max_position_error_m
    # (2 m) at t = sqrt(4 - 0.36) = 1.908 s; the failsafe fires at the first sample beyond
    f = Flight(output, Leaner(), lambda t: (-1.0 * t, 0.0, 0.0))
    f.fly(5.0)
    _check_failsafe(f, "position error 2.00 m")
    t = float(f.text().split("at scenario time ")[1].split(" s")[0])
    cross = math.sqrt(4.0 - 0.36)
    assert cross < t <= cross + 2.0 / RATE  # tick_on attitude: the step uses the position of the sample before


@pytest.mark.parametrize("output", ["attitude", "torque"])
def test_pilot_lands_when_the_tilt_limit_stays_active(output):
    # in place (1.04 m from the first reference: within the position limit), leaning 40 deg: the wire limit
    # (35 deg) and the controller's SAT_TILT are active from the first step; failsafe at 3 s scenario time
    f = Flight(output, Leaner(math.radians(40.0)), lambda t: (0.0, 0.0, 0.0))
    f.fly(5.0)
    _check_failsafe(f, "tilt setpoint held at the tilt limit for 3.00 s")
    assert f.p.excursion.longest_tilt_saturation_s == pytest.approx(3.0, abs=1.5 / RATE)


def test_pilot_excursion_checks_can_be_turned_off():
    f = Flight("attitude", Leaner(math.radians(40.0)), lambda t: (-t, 0.0, 0.0),
               overrides={"failsafe": {"max_position_error_m": 0, "max_tilt_saturation_s": 0}})
    f.fly(4.0)
    assert f.p.seq.phase == Phase.FLY and f.p.finished is None and not f.lands()


def test_pilot_geofence():
    f = Flight("attitude", Leaner(), lambda t: (-3.0 * t, 0.0, 0.0),
               overrides={"failsafe": {"max_position_error_m": 0, "geofence_radius_m": 4.0}})
    f.fly(5.0)
    _check_failsafe(f, "geofence")


# ---------------------------------------------------------------- end to end: 50 ms each way
def test_delayed_link_lands_and_exits_3_instead_of_drifting(tmp_path, request):
    """F9 through the delay relay: with 50 ms each way the attitude output, flown with the position-loop gains
    F9 was found with (the torque-tuned ones: ``ptfsmc: {attitude_output: {use: false}}``), oscillates with
    growing amplitude (17.7 m RMSE in 20 s without the failsafe); the excursion failsafe lands it ~5 s into
    the scenario, exit 3. (The attitude-output gains of config/controllers/ptfsmc.yaml fly this link within
    1.04 m, the first step, and stay quiet: measured, not repeated here to keep the wall time short.)"""
    e2e = pytest.importorskip("quadfo_mav.testing.e2e")
    pytest.importorskip("sitl.server")
    delay = Impairment(delay_s=0.05)
    r = asyncio.run(asyncio.wait_for(e2e.fly_through_relay(
        tmp_path, to_vehicle=delay, to_controller=delay, seed=1, duration_s=20.0, output="attitude",
        name="delay50", timeout_s=120.0, config_text="ptfsmc:\n  attitude_output:\n    use: false\n"), 150))
    err = r.controller_stderr
    assert r.rc == EXIT_FAILSAFE, f"exit {r.rc}: {err[-1500:]}"
    assert "Traceback" not in err + r.sitl_stderr
    assert "failsafe: excursion:" in err and "land accepted" in err
    lands = [t for t, d in r.of("COMMAND_LONG") if d[0] == px4.MAV_CMD_NAV_LAND]
    assert lands and "flying" in r.events
    after_s = lands[0] - r.events["flying"]
    # the position error crosses 2 m ~5 s into the scenario; far from the 20 s the flight would have lasted
    assert after_s < 12.0
    # where the vehicle was when the land command left (NED x, y of its last position report before it)
    pos = [d for t, d in r.of("LOCAL_POSITION_NED") if t <= lands[0]]
    h = math.hypot(pos[-1][1], pos[-1][2]) if pos else math.nan
    summ = r.summary
    request.node.user_properties.append(("land_after_s", after_s))
    print(f"\nF9 e2e: LAND {after_s:.2f} s (wall) after the first flying setpoint, {h:.2f} m from the origin; "
          f"{err.strip().splitlines()[-2] if err.strip() else ''}; scenario flown "
          f"{summ.get('scenario_time_flown_s')} s")
    assert h < 4.0
