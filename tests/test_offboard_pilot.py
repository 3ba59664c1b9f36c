"""The deterministic pilot core without sockets: messages in, messages out, with a stub controller."""
import math

import pytest

from quadfo_mav.config import deep_merge, load_vehicle
from quadfo_mav.mavlink import px4
from quadfo_mav.mavlink.codec import Codec, mavlink2 as m
from quadfo_mav.offboard.pilot import Pilot, PilotSetup
from quadfo_mav.offboard.settings import load_offboard
from quadfo_mav.offboard.state_machine import EXIT_FAILSAFE, Phase
from quadfo_mav.scenario import load_scenario
from quadfo_mav.state import Command, ControlOutput

VEHICLE = load_vehicle()
VEH = Codec(1, 1)


class Stub:
    """Hover thrust, level; ``bad_after`` steps later NaN (or an exception)."""

    name = "stub"

    def __init__(self, bad_after=None, exc=False):
        self.n, self.bad_after, self.exc = 0, bad_after, exc

    def reset(self):
        pass  # ``n`` counts the flight's steps: the fake vehicle never lifts off, so the pilot resets before each

    reset_integrals = reset

    def update(self, state, ref):
        self.n += 1
        bad = self.bad_after is not None and self.n > self.bad_after
        if bad and self.exc:
            raise ZeroDivisionError("boom")
        t = math.nan if bad else VEHICLE.weight_n
        return ControlOutput(Command(state.t_s, t, (0.0, 0.0, 0.0), (0.0, 0.0, 0.001)), (0.0,) * 6, (0.0,) * 6)


def rx(msg, src=(1, 1)):
    c = Codec(*src)
    return c.decode(c.encode(msg))[0]


def hb(mode=px4.custom_mode(px4.MAIN_AUTO, px4.SUB_AUTO_LOITER), armed=False):
    main, sub = px4.decode_custom_mode(mode)
    return rx(m.MAVLink_heartbeat_message(2, 12, px4.base_mode(main, sub, armed), mode, 3, 3))


def ack(cmd, result=0):
    return rx(m.MAVLink_command_ack_message(cmd, result, 0, 0, 1, 191))


def frame(t_ms):
    return [rx(m.MAVLink_attitude_message(t_ms, 0, 0, 0, 0, 0, 0)),
            rx(m.MAVLink_local_position_ned_message(t_ms, 0, 0, 0, 0, 0, 0))]


class Run:
    def __init__(self, output="torque", lockstep=False, ctrl=None, rate=250.0, offboard=None):
        # the fake vehicle below accepts every stream but sends only ATTITUDE and LOCAL_POSITION_NED
        settings = load_offboard(overrides=deep_merge({"telemetry": {"status_hz": 0.0}}, offboard or {}))
        self.p = Pilot(PilotSetup(output=output, rate_hz=rate, duration_s=2.0, hover_thrust=0.5, lockstep=lockstep),
                       settings, VEHICLE, ctrl or Stub(), load_scenario("paper"))
        self.now = 0.0
        self.t_ms = 0
        self.sent = list(self.p.start(0.0))

    def feed(self, msg, auto_ack=True):
        out = self.p.handle(msg, self.now)
        self.sent += out
        # a vehicle that accepts every command at once
        pending = [o for o in out if o.get_type() == "COMMAND_LONG"] if auto_ack else []
        while pending:
            more = self.p.handle(ack(pending.pop(0).command), self.now)
            self.sent += more
            out = out + more
            pending += [o for o in more if o.get_type() == "COMMAND_LONG"]
        return out

    def step(self, n=1, auto_ack=True):
        outs = []
        for _ in range(n):
            self.now += 0.0002
            for msg in frame(self.t_ms):
                outs += self.feed(msg, auto_ack)
            self.t_ms += 4
        return outs

    def to_fly(self):
        self.feed(hb())
        self.step(260)
        self.feed(hb(px4.custom_mode(px4.MAIN_OFFBOARD), armed=True))
        assert self.p.seq.phase == Phase.FLY


def setpoints(msgs):
    return [o for o in msgs if o.get_type() in ("SET_ATTITUDE_TARGET", "SET_ACTUATOR_CONTROL_TARGET")]


@pytest.mark.parametrize("exc", [False, True])
def test_bad_controller_output_holds_the_last_safe_setpoint_and_lands(exc):
    r = Run(ctrl=Stub(bad_after=20, exc=exc))
    r.to_fly()
    r.step(30)
    sps = setpoints(r.sent)
    for s in sps:
        assert all(math.isfinite(v) for v in s.controls)
    assert r.p.finished is not None and r.p.finished.code == EXIT_FAILSAFE or r.p.seq.phase == Phase.FAILSAFE
    lands = [o for o in r.sent if o.get_type() == "COMMAND_LONG" and o.command == px4.MAV_CMD_NAV_LAND]
    assert lands
    held = [s for s in sps if s.time_usec > 0][-1]
    good = sps[-2]
    assert held.controls == good.controls and held.time_usec > good.time_usec  # re-stamped, same values
    text = " ".join(t for _, _, t in r.p.logs)
    assert ("controller error" in text and "ZeroDivisionError" in text) if exc else "non-finite setpoint" in text
    n = len(setpoints(r.sent))
    r.step(5)
    assert len(setpoints(r.sent)) == n  # nothing after the failsafe


def test_messages_from_other_systems_are_ignored():
    r = Run()
    out = r.p.handle(rx(m.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3), src=(255, 190)), 0.0)
    assert out == [] and r.p.seq.phase == Phase.WAIT_HEARTBEAT
    assert r.p.counters["ignored_other_source"] == 1


def test_setpoints_answer_the_state_they_were_computed_from():
    r = Run(output="attitude")
    r.to_fly()
    outs = r.step(3)
    sps = setpoints(outs)
    assert [s.time_boot_ms for s in sps] == [r.t_ms - 12, r.t_ms - 8, r.t_ms - 4]
    assert all(s.type_mask == 7 for s in sps)


def test_lockstep_sends_between_frame_output_with_the_next_answer_setpoint_last():
    r = Run(lockstep=True)
    r.feed(hb())
    while r.p.seq.phase != Phase.OFFBOARD:  # prestream: OFFBOARD is asked inside a frame, before its setpoint
        r.step(1, auto_ack=False)
    phase_out = r.p.handle(ack(px4.MAV_CMD_DO_SET_MODE), r.now)  # the ack arrives between frames
    assert setpoints(phase_out) == [] and not [o for o in phase_out if o.get_type() == "COMMAND_LONG"]
    nxt = r.step(1)
    kinds = [o.get_type() for o in nxt]
    assert "COMMAND_LONG" in kinds and kinds[-1] == "SET_ACTUATOR_CONTROL_TARGET"
    assert kinds.index("COMMAND_LONG") < len(kinds) - 1
    assert r.p.heartbeat_on_vehicle_time
    beats = [i for i, o in enumerate(r.sent) if o.get_type() == "HEARTBEAT"]
    assert beats  # the companion heartbeat rides with the answers, on vehicle time


def test_lockstep_clock_is_handed_back_when_the_stream_stops():
    r = Run(lockstep=True)
    r.to_fly()
    r.step(2 * 250 + 5)  # the 2 s scenario ends: land (accepted at once by this vehicle)
    rel = [o for o in r.sent if o.get_type() == "COMMAND_LONG" and o.command == px4.MAV_CMD_SET_MESSAGE_INTERVAL
           and o.param2 == -1 and int(o.param1) == m.MAVLINK_MSG_ID_ATTITUDE]
    assert len(rel) == 1 and r.p.seq.phase in (Phase.LAND, Phase.DISARM)


class Clock(Stub):
    """Records the scenario time and state of every step."""

    def __init__(self):
        super().__init__()
        self.steps = []

    def update(self, state, ref):
        self.steps.append((round(state.t_s, 6), state.pos_nwu_m))
        return super().update(state, ref)


def test_missed_samples_step_the_fixed_step_controller_once_per_period_on_the_held_state():
    """F6: one controller step per control period of vehicle time; periods no sample answered run on the
    held state before the new sample's step, and only the new sample is answered."""
    c = Clock()
    r = Run(ctrl=c, offboard={"takeoff": {"hold_until_liftoff": False}})  # the fake vehicle never lifts off
    r.to_fly()
    r.step(3)
    n0 = len(c.steps)
    r.t_ms += 8  # two samples lost
    r.feed(rx(m.MAVLink_attitude_message(r.t_ms, 0, 0, 0, 0, 0, 0)))
    out = r.feed(rx(m.MAVLink_local_position_ned_message(r.t_ms, 0, 0, -1, 0, 0, 0)))  # not in the tick (tick_on attitude)
    new = c.steps[n0:]
    assert [t for t, _ in new] == [round(new[0][0] + 0.004 * i, 6) for i in range(3)]
    assert all(p == new[0][1] for _, p in new)  # held, then the new sample (same position here)
    assert r.p.missed_ticks == 2 and r.p.counters["ticks_held"] == 2
    assert len(setpoints(out)) <= 1 and r.p.finished is None


def test_a_gap_longer_than_max_missed_ticks_is_a_failsafe():
    r = Run()
    r.to_fly()
    r.step(3)
    r.t_ms += 4 * 60  # 60 periods without a sample (limit 50)
    r.step(1)
    text = " ".join(t for _, _, t in r.p.logs)
    assert "telemetry gap: 60 control periods" in text
    assert r.p.seq.phase == Phase.FAILSAFE or r.p.finished.code == EXIT_FAILSAFE


def test_attitude_lost_with_positions_still_coming_raises_the_failsafe():
    """F3: the watchdog judges each stream: ATTITUDE gone, LOCAL_POSITION_NED still arriving -> failsafe."""
    r = Run()
    r.to_fly()
    r.step(3)
    for _ in range(150):  # 0.6 s of positions only
        r.now += 0.004
        r.feed(rx(m.MAVLink_local_position_ned_message(r.t_ms, 0, 0, 0, 0, 0, 0)))
        r.t_ms += 4
        r.sent += r.p.timer(r.now)
    text = " ".join(t for _, _, t in r.p.logs)
    assert "telemetry lost" in text and "no new attitude sample" in text
    assert r.p.seq.phase == Phase.FAILSAFE
