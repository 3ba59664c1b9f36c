"""The flight sequence as a pure state machine: events in, actions out, no sockets, no clock."""

import pytest
from hypothesis import given, settings, strategies as st

from quadfo_mav.mavlink import px4
from quadfo_mav.offboard.state_machine import (
    EXIT_FAILED, EXIT_FAILSAFE, EXIT_INTERRUPTED, EXIT_LEFT_OFFBOARD, EXIT_OK, Finish, FlightSequence, Log, Phase,
    RequestParam, SelectRate, SendCommand, SequenceConfig, Stream, UseHoverThrust, VehicleStatus)

OFFBOARD = px4.custom_mode(px4.MAIN_OFFBOARD)
POSCTL = px4.custom_mode(px4.MAIN_POSCTL)
LAND = px4.custom_mode(px4.MAIN_AUTO, px4.SUB_AUTO_LAND)
ACCEPTED = px4.MAV_RESULT_ACCEPTED
RATES = ((30, 4000.0), (32, 4000.0))


def hb(mode=POSCTL, armed=False, mav_type=px4.MAV_TYPE_QUADROTOR, autopilot=px4.MAV_AUTOPILOT_PX4):
    return VehicleStatus(mav_type, autopilot, px4.base_mode(*px4.decode_custom_mode(mode), armed), mode,
                         px4.MAV_STATE_STANDBY)


class Driver:
    """Feeds a FlightSequence and keeps every action; wall time and vehicle time advance explicitly."""

    def __init__(self, **cfg):
        cfg.setdefault("rate_requests", RATES)
        cfg.setdefault("duration_s", 2.0)
        self.seq = FlightSequence(SequenceConfig(**cfg))
        self.now = 0.0
        self.t = 0.0
        self.actions = list(self.seq.start(self.now))
        self.streamed = []

    def _keep(self, acts):
        self.actions += acts
        return acts

    def commands(self):
        return [a for a in self.actions if isinstance(a, SendCommand)]

    def last_command(self):
        return self.commands()[-1]

    def heartbeat(self, **kw):
        return self._keep(self.seq.on_heartbeat(hb(**kw), self.now))

    def ack(self, command, result=ACCEPTED):
        return self._keep(self.seq.on_ack(command, result, self.now))

    def tick(self, dt=0.004, n=1):
        for _ in range(n):
            self.t += dt
            self.now += dt / 20.0
            s = self.seq.on_tick(self.t, self.now)
            self._keep(self.seq.take())
            self.streamed.append(s)
        return self.streamed[-1]

    def wait(self, seconds, step=0.1):
        end = self.now + seconds
        while self.now < end and self.seq.active:
            self.now = min(end, self.now + step)
            self._keep(self.seq.on_timer(self.now))

    @property
    def finish(self):
        return self.seq.finished

    def to_prestream(self):
        self.heartbeat()
        self.tick()
        for msgid, _ in RATES:
            assert self.last_command().command == px4.MAV_CMD_SET_MESSAGE_INTERVAL
            assert self.last_command().params[0] == msgid
            self.ack(px4.MAV_CMD_SET_MESSAGE_INTERVAL)
        assert self.seq.phase == Phase.PRESTREAM and self.seq.stream == Stream.IDLE

    def to_fly(self):
        self.to_prestream()
        self.tick(n=251)
        assert self.seq.phase == Phase.OFFBOARD
        c = self.last_command()
        assert (c.command, c.params[:3]) == (px4.MAV_CMD_DO_SET_MODE, (1.0, 6.0, 0.0))
        self.ack(px4.MAV_CMD_DO_SET_MODE)
        assert self.seq.phase == Phase.ARM
        assert self.last_command().command == px4.MAV_CMD_COMPONENT_ARM_DISARM and self.last_command().params[0] == 1
        self.heartbeat(mode=OFFBOARD)
        self.ack(px4.MAV_CMD_COMPONENT_ARM_DISARM)
        assert self.seq.phase == Phase.FLY and self.seq.stream == Stream.CONTROL
        self.heartbeat(mode=OFFBOARD, armed=True)


def test_happy_path_runs_every_step_in_order():
    d = Driver()
    d.to_fly()
    t_arm = d.t
    assert d.tick() == Stream.CONTROL
    assert d.seq.fly_t0_s == pytest.approx(t_arm + 0.004)
    d.tick(n=500)  # 2 s of vehicle time: the scenario ends, land is commanded, setpoints keep going
    assert d.seq.phase == Phase.LAND and d.last_command().command == px4.MAV_CMD_NAV_LAND
    assert d.tick() == Stream.CONTROL
    d.ack(px4.MAV_CMD_NAV_LAND)
    assert d.tick() == Stream.NONE  # the vehicle lands on its own: setpoints stop at once
    d.heartbeat(mode=LAND, armed=True)  # leaving OFFBOARD for AUTO.LAND is expected now
    assert d.seq.active
    d._keep(d.seq.on_landed_state(px4.MAV_LANDED_STATE_ON_GROUND, d.now))
    assert d.seq.phase == Phase.DISARM and d.last_command().params[0] == 0
    d.ack(px4.MAV_CMD_COMPONENT_ARM_DISARM)
    assert d.finish == Finish(EXIT_OK, "flight complete: landed and disarmed")
    names = [p for _, p in d.seq.history]
    assert names == ["WAIT_HEARTBEAT", "PRECHECK", "REQUEST_RATES", "POSITION", "PRESTREAM", "OFFBOARD", "ARM", "FLY", "LAND",
                     "DISARM"]


def test_prestream_lasts_one_second_of_vehicle_time_before_offboard():
    d = Driver()
    d.to_prestream()
    d.tick(n=250)  # 0.996 s since the first streamed sample
    assert d.seq.phase == Phase.PRESTREAM
    d.tick()
    assert d.seq.phase == Phase.OFFBOARD


def test_prestream_refuses_a_stream_too_slow_for_offboard():
    d = Driver()
    d.to_prestream()
    d.tick(dt=0.6, n=3)  # 1.67 Hz
    assert d.finish.code == EXIT_FAILED and "Hz" in d.finish.reason


def test_prestream_refuses_telemetry_slower_than_the_controller_rate():
    d = Driver(control_rate_hz=250.0)
    d.to_prestream()
    d.tick(dt=0.01, n=101)  # the vehicle streams at 100 Hz
    assert d.finish.code == EXIT_FAILED and "--rate 100" in d.finish.reason
    d = Driver(control_rate_hz=250.0)
    d.to_prestream()
    d.tick(n=251)
    assert d.seq.phase == Phase.OFFBOARD


def test_no_heartbeat_times_out_with_a_clear_message():
    d = Driver(heartbeat_timeout_s=3.0)
    d.wait(2.9)
    assert d.seq.active
    d.wait(0.2)
    assert d.finish.code == EXIT_FAILED and "no HEARTBEAT" in d.finish.reason


@pytest.mark.parametrize("kw, words", [
    ({"mav_type": 1}, "vehicle type"),
    ({"autopilot": 8}, "autopilot type 8"),
    ({"armed": True, "mode": POSCTL}, "already armed in mode POSCTL"),
])
def test_prechecks_refuse_the_wrong_vehicle(kw, words):
    d = Driver()
    d.heartbeat(**kw)
    d.tick()
    assert d.finish.code == EXIT_FAILED and words in d.finish.reason
    assert not d.commands()


def test_precheck_waits_for_a_position_and_times_out_without_one():
    d = Driver(precheck_timeout_s=2.0)
    d.heartbeat()
    for _ in RATES:
        d.ack(px4.MAV_CMD_SET_MESSAGE_INTERVAL)
    assert d.seq.phase == Phase.POSITION
    d.wait(2.1)
    assert d.finish.code == EXIT_FAILED and "position" in d.finish.reason


def test_state_before_the_first_heartbeat_counts_for_the_position_check():
    d = Driver()
    d.tick()
    d.heartbeat()
    for _ in RATES:
        d.ack(px4.MAV_CMD_SET_MESSAGE_INTERVAL)
    assert d.seq.phase == Phase.PRESTREAM


def test_lockstep_order_rates_first_then_the_first_sample_starts_the_stream():
    # a lockstep vehicle publishes nothing until its ATTITUDE rate is set, then waits for the answer
    d = Driver()
    d.heartbeat()
    assert d.seq.phase == Phase.REQUEST_RATES
    for _ in RATES:
        d.ack(px4.MAV_CMD_SET_MESSAGE_INTERVAL)
    assert d.seq.phase == Phase.POSITION and d.seq.stream == Stream.NONE
    assert d.tick() == Stream.IDLE and d.seq.phase == Phase.PRESTREAM


def test_takeover_of_an_armed_vehicle_when_allowed_skips_arming():
    d = Driver(allow_takeover=True)
    d.heartbeat(armed=True, mode=POSCTL)
    d.tick()
    for _ in RATES:
        d.ack(px4.MAV_CMD_SET_MESSAGE_INTERVAL)
    d.tick(n=251)
    d.heartbeat(armed=True, mode=OFFBOARD)
    assert d.seq.phase == Phase.FLY
    assert not [c for c in d.commands() if c.command == px4.MAV_CMD_COMPONENT_ARM_DISARM]


def test_commands_are_retried_then_the_step_fails():
    d = Driver(command_retries=3, ack_timeout_s=0.5, offboard_timeout_s=100.0)
    d.to_prestream()
    d.tick(n=251)
    d.wait(1.9, step=0.05)
    modes = [c for c in d.commands() if c.command == px4.MAV_CMD_DO_SET_MODE]
    assert [c.attempt for c in modes] == [0, 1, 2, 3]
    d.wait(0.2, step=0.05)
    assert d.finish.code == EXIT_FAILED and "no COMMAND_ACK after 4 attempts" in d.finish.reason


def test_refused_offboard_and_arm_fail_with_the_vehicles_reason():
    d = Driver()
    d.to_prestream()
    d.tick(n=251)
    d._keep(d.seq.on_statustext(px4.MAV_SEVERITY_CRITICAL, "Arming denied: no offboard signal", d.now))
    d.ack(px4.MAV_CMD_DO_SET_MODE, px4.MAV_RESULT_DENIED)
    assert d.finish.code == EXIT_FAILED and "refused OFFBOARD" in d.finish.reason
    assert "no offboard signal" in d.finish.reason


def test_temporarily_rejected_is_retried_within_the_phase_timeout():
    d = Driver(offboard_timeout_s=3.0)
    d.to_prestream()
    d.tick(n=251)
    d.ack(px4.MAV_CMD_DO_SET_MODE, px4.MAV_RESULT_TEMPORARILY_REJECTED)
    d.wait(0.6)
    assert d.last_command().attempt == 1
    d.ack(px4.MAV_CMD_DO_SET_MODE)
    assert d.seq.phase == Phase.ARM


def test_leaving_offboard_in_flight_stops_setpoints_at_once():
    d = Driver()
    d.to_fly()
    d.tick(n=10)
    acts = d.heartbeat(mode=POSCTL, armed=True)
    assert d.seq.stream == Stream.NONE and d.tick() == Stream.NONE
    assert d.finish.code == EXIT_LEFT_OFFBOARD and "left OFFBOARD" in d.finish.reason and "POSCTL" in d.finish.reason
    assert not [a for a in acts if isinstance(a, SendCommand)]  # the pilot has it: no land command


def test_a_late_heartbeat_right_after_the_ack_does_not_count_as_leaving():
    d = Driver()
    d.to_prestream()
    d.tick(n=251)
    d.ack(px4.MAV_CMD_DO_SET_MODE)
    d.heartbeat(mode=POSCTL)  # sent before the mode switch
    assert d.seq.active
    d.ack(px4.MAV_CMD_COMPONENT_ARM_DISARM)
    d.heartbeat(mode=POSCTL, armed=True)  # second contradicting heartbeat: it never entered OFFBOARD
    assert d.finish.code == EXIT_LEFT_OFFBOARD and "did not enter OFFBOARD" in d.finish.reason


def test_a_contradicting_heartbeat_after_a_state_sample_counts_at_once():
    d = Driver()
    d.to_prestream()
    d.tick(n=251)
    d.ack(px4.MAV_CMD_DO_SET_MODE)
    d.ack(px4.MAV_CMD_COMPONENT_ARM_DISARM)
    d.tick()  # sent by the vehicle after it acted on the commands: a heartbeat after it is current
    d.heartbeat(mode=POSCTL, armed=True)
    assert d.finish.code == EXIT_LEFT_OFFBOARD and "left OFFBOARD" in d.finish.reason


def test_disarm_in_flight_is_an_error_but_auto_disarm_after_landing_is_not():
    d = Driver()
    d.to_fly()
    d.heartbeat(mode=OFFBOARD, armed=False)
    assert d.finish.code == EXIT_LEFT_OFFBOARD and "disarmed" in d.finish.reason
    d = Driver()
    d.to_fly()
    d._keep(d.seq.on_landed_state(px4.MAV_LANDED_STATE_ON_GROUND, d.now))
    d.heartbeat(mode=OFFBOARD, armed=False)
    assert d.finish.code == EXIT_OK


def test_fault_in_flight_commands_land_then_exits_nonzero():
    d = Driver()
    d.to_fly()
    d._keep(d.seq.on_fault("telemetry lost for 0.50 s", d.now))
    assert d.seq.stream == Stream.NONE and d.seq.phase == Phase.FAILSAFE
    assert d.last_command().command == px4.MAV_CMD_NAV_LAND
    d.ack(px4.MAV_CMD_NAV_LAND)
    assert d.finish.code == EXIT_FAILSAFE and "telemetry lost" in d.finish.reason and "accepted" in d.finish.reason


def test_fault_without_an_answer_still_exits_within_the_failsafe_timeout():
    d = Driver(failsafe_command_timeout_s=2.0)
    d.to_fly()
    d._keep(d.seq.on_fault("telemetry lost", d.now))
    d.wait(1.9)
    assert d.seq.active
    d.wait(0.3)
    assert d.finish.code == EXIT_FAILSAFE
    assert len([c for c in d.commands() if c.command == px4.MAV_CMD_NAV_LAND]) == 4


@pytest.mark.parametrize("action, command", [("hold", px4.MAV_CMD_DO_SET_MODE), ("rtl", px4.MAV_CMD_NAV_RETURN_TO_LAUNCH)])
def test_failsafe_action_is_configurable(action, command):
    d = Driver(failsafe_action=action)
    d.to_fly()
    d._keep(d.seq.on_fault("x", d.now))
    assert d.last_command().command == command


def test_fault_before_arming_just_exits():
    d = Driver()
    d.to_prestream()
    d._keep(d.seq.on_fault("telemetry lost", d.now))
    assert d.finish.code == EXIT_FAILSAFE and not [c for c in d.commands() if c.command == px4.MAV_CMD_NAV_LAND]


def test_interrupt_in_flight_lands_first_then_exits_130():
    d = Driver()
    d.to_fly()
    d.tick(n=5)
    d._keep(d.seq.on_interrupt(d.now))
    assert d.seq.phase == Phase.LAND and d.last_command().command == px4.MAV_CMD_NAV_LAND
    d.ack(px4.MAV_CMD_NAV_LAND)
    d.heartbeat(mode=LAND, armed=False)
    assert d.finish.code == EXIT_INTERRUPTED and "landed" in d.finish.reason


def test_interrupt_on_the_ground_exits_at_once():
    d = Driver()
    d.heartbeat()
    d._keep(d.seq.on_interrupt(d.now))
    assert d.finish.code == EXIT_INTERRUPTED
    assert all(c.command == px4.MAV_CMD_SET_MESSAGE_INTERVAL for c in d.commands())


def test_dry_run_never_arms_nor_streams():
    d = Driver(dry_run=True)
    d.heartbeat()
    d.tick()
    for _ in RATES:
        d.ack(px4.MAV_CMD_SET_MESSAGE_INTERVAL)
    assert d.finish.code == EXIT_OK and "dry run" in d.finish.reason
    assert all(s == Stream.NONE for s in d.streamed)
    assert not [c for c in d.commands() if c.command in (px4.MAV_CMD_COMPONENT_ARM_DISARM, px4.MAV_CMD_DO_SET_MODE)]


def test_refused_rate_request_is_a_warning_not_a_failure():
    d = Driver()
    d.heartbeat()
    d.tick()
    d.ack(px4.MAV_CMD_SET_MESSAGE_INTERVAL, px4.MAV_RESULT_UNSUPPORTED)
    d.ack(px4.MAV_CMD_SET_MESSAGE_INTERVAL)
    assert d.seq.phase == Phase.PRESTREAM
    assert any(isinstance(a, Log) and a.level == "warning" for a in d.actions)


def test_land_timeout_ends_the_run():
    d = Driver(land_timeout_s=5.0)
    d.to_fly()
    d.tick(n=600)
    d.ack(px4.MAV_CMD_NAV_LAND)
    d.wait(5.1)
    assert d.finish.code == EXIT_FAILED and "land" in d.finish.reason


events = st.lists(st.sampled_from(["hb", "hb_off", "hb_off_armed", "hb_armed", "ack_ok", "ack_bad", "tick", "timer",
                                   "fault", "interrupt", "landed", "stream"]), max_size=300)


@settings(max_examples=150, deadline=None)
@given(events)
def test_any_event_sequence_ends_or_stays_consistent(evs):
    """Whatever the vehicle says, in whatever order: no exception, setpoints only while allowed, bounded run."""
    d = Driver()
    for e in evs:
        if e.startswith("hb"):
            d.heartbeat(mode=OFFBOARD if "off" in e else POSCTL, armed="armed" in e)
        elif e.startswith("ack"):
            p = d.seq._pending
            if p is not None:
                d.ack(p.cmd.command, ACCEPTED if e == "ack_ok" else px4.MAV_RESULT_DENIED)
        elif e in ("tick", "stream"):
            s = d.tick(n=1 if e == "tick" else 260)
            if s == Stream.CONTROL:
                assert d.seq.phase in (Phase.FLY, Phase.LAND)
            if s != Stream.NONE:
                assert not d.seq.cfg.dry_run
        elif e == "timer":
            d.wait(0.5)
        elif e == "fault":
            d._keep(d.seq.on_fault("x", d.now))
        elif e == "interrupt":
            d._keep(d.seq.on_interrupt(d.now))
        else:
            d._keep(d.seq.on_landed_state(px4.MAV_LANDED_STATE_ON_GROUND, d.now))
        if d.finish is not None:
            assert d.seq.stream == Stream.NONE and d.tick() == Stream.NONE
    # nothing waits forever: with no more input, the wall clock alone ends the run
    d.wait(200.0, step=0.25)
    assert d.finish is not None
    assert sum(isinstance(a, Finish) for a in d.actions) == 1


def test_an_unanswered_rate_request_is_a_warning_not_a_failure():
    """A lossy link can lose a SET_MESSAGE_INTERVAL and all its retries: the sequence goes on (the stream-rate
    check tells), and timeouts.rates_s runs per request."""
    d = Driver(rate_requests=((30, 4000.0), (32, 20000.0)))
    d.heartbeat()
    assert d.seq.phase == Phase.REQUEST_RATES
    d.wait(2.6)  # 4 attempts of the first request, no ACK
    assert d.finish is None and d.seq.phase == Phase.REQUEST_RATES
    assert any("no COMMAND_ACK after 4 attempts; continuing" in a.text for a in d.actions if hasattr(a, "text"))
    d.wait(2.6)  # nor for the second: on to POSITION, still within rates_s per request
    assert d.finish is None and d.seq.phase in (Phase.POSITION, Phase.PRESTREAM)


def test_prestream_judges_the_vehicle_rate_from_its_stamps_when_given():
    """F6: through a jittered link only ~95 of 250 samples a second arrive in order; the vehicle's stamps say
    250 Hz, and that is what the fixed-step controller is checked against."""
    d = Driver(control_rate_hz=250.0)
    d.to_prestream()
    for _ in range(100):
        d.t += 0.0105
        d.now += 0.0105
        d.seq.on_tick(d.t, d.now, vehicle_rate_hz=250.0)
        d._keep(d.seq.take())
    assert d.seq.phase == Phase.OFFBOARD and d.finish is None
    d = Driver(control_rate_hz=250.0)
    d.to_prestream()
    for _ in range(300):
        d.t += 0.004
        d.seq.on_tick(d.t, d.now, vehicle_rate_hz=125.0)
        d._keep(d.seq.take())
    assert d.finish.code == EXIT_FAILED and "--rate 125" in d.finish.reason


def test_final_descent_hands_over_to_the_vehicles_land_and_waits_for_its_landed_state():
    """``land_at_s`` (landing.handover: autopilot): LAND is commanded at the first sample of scenario time
    ≥ land_at_s, the controller's setpoints go on only until it is accepted, and the flight ends on the
    vehicle's own landed state (or its auto-disarm), not on the scenario's end."""
    d = Driver(duration_s=10.0, land_at_s=1.0)
    d.to_fly()
    d.tick()
    t0 = d.seq.fly_t0_s
    d.tick(n=249)
    assert d.seq.phase == Phase.FLY and d.t - t0 < 1.0
    d.tick()
    assert d.seq.phase == Phase.LAND and d.last_command().command == px4.MAV_CMD_NAV_LAND
    assert d.seq.handover_s == pytest.approx(1.0) and d.seq.touchdown_s is None
    assert d.tick() == Stream.CONTROL  # until the vehicle takes over
    d.ack(px4.MAV_CMD_NAV_LAND)
    assert d.tick() == Stream.NONE
    d.heartbeat(mode=LAND, armed=True)
    d._keep(d.seq.on_landed_state(px4.MAV_LANDED_STATE_IN_AIR, d.now))
    assert d.seq.phase == Phase.LAND
    d._keep(d.seq.on_landed_state(px4.MAV_LANDED_STATE_ON_GROUND, d.now))
    assert d.seq.phase == Phase.DISARM
    d.heartbeat(mode=LAND, armed=False)  # PX4's own auto-disarm may come first: just as good
    assert d.finish == Finish(EXIT_OK, "flight complete: landed and disarmed")


def test_the_handover_waits_for_the_vehicle_to_settle_and_at_most_settle_timeout_s():
    """From ``land_at_s`` the LAND waits for a sample on which the vehicle has settled (:mod:`.handover`), and
    after ``settle_timeout_s`` of vehicle time hands over anyway, saying so."""
    d = Driver(duration_s=30.0, land_at_s=1.0, settle_timeout_s=2.0)
    d.to_fly()
    d.tick(n=250)
    for _ in range(100):  # 0.4 s past the start of the final descent, not settled: still ours
        d.t += 0.004
        assert d.seq.on_tick(d.t, d.now, settled=False) == Stream.CONTROL
        d._keep(d.seq.take())
    assert d.seq.phase == Phase.FLY and d.seq.handover_s is None
    d.t += 0.004
    d.seq.on_tick(d.t, d.now, settled=True, settle_detail="settled: GNSS ground speed 0.05 m/s")
    logs = [a.text for a in d.seq.take() if isinstance(a, Log)]
    assert d.seq.phase == Phase.LAND and d.seq.handover_s == pytest.approx(1.404, abs=0.005)
    assert any(t.startswith("0.40") and "after the start of the final descent, settled: GNSS" in t for t in logs), logs

    d = Driver(duration_s=30.0, land_at_s=1.0, settle_timeout_s=2.0)
    d.to_fly()
    d.tick(n=250)
    while d.seq.phase == Phase.FLY:
        d.t += 0.004
        d.seq.on_tick(d.t, d.now, settled=False, settle_detail="GNSS ground speed 0.60 m/s")
        logs = [a for a in d.seq.take() if isinstance(a, Log)]
    assert d.seq.handover_s == pytest.approx(3.0, abs=0.005)
    assert any(a.level == "warning" and "not settled 2.00" in a.text and "handing over anyway" in a.text
               for a in logs), logs


# ---------------------------------------------------------------- issue 14: readiness, rate selection, hover thrust
AP_HB = dict(autopilot=3, mode=0)  # ArduPilot, STABILIZE
PREARM, AHRS = 0x10000000, 0x200000


def ap_hb(d, armed=False):
    st = VehicleStatus(px4.MAV_TYPE_QUADROTOR, 3, 1 | (128 if armed else 0), 0, px4.MAV_STATE_STANDBY)
    return d._keep(d.seq.on_heartbeat(st, d.now))


def to_ready_wait(d):
    ap_hb(d)
    for _ in RATES:
        d.ack(px4.MAV_CMD_SET_MESSAGE_INTERVAL)
    assert d.seq.phase == Phase.POSITION


def test_ready_wait_holds_until_gps_ekf_and_prearm_pass_and_says_what_is_missing():
    """A cold-started ArduPilot streams a position before its EKF uses GPS: wait (with progress) for all of it."""
    d = Driver(ready_timeout_s=120.0, ready_progress_s=5.0)
    to_ready_wait(d)
    d._keep(d.seq.on_sys_status(PREARM | AHRS, 0, d.now))
    d._keep(d.seq.on_gps(1, 4, d.now))
    d._keep(d.seq.on_statustext(px4.MAV_SEVERITY_CRITICAL, "PreArm: Need Position Estimate", d.now))
    d.tick()
    assert d.seq.phase == Phase.POSITION and d.seq.stream == Stream.NONE
    d.wait(5.1)
    progress = [a.text for a in d.actions if isinstance(a, Log) and a.text.startswith("waiting for the vehicle")]
    assert progress and "GPS fix type 1" in progress[-1] and "EKF" in progress[-1] \
        and "PreArm: Need Position Estimate" in progress[-1]
    d._keep(d.seq.on_gps(3, 10, d.now))
    d._keep(d.seq.on_sys_status(PREARM | AHRS, AHRS, d.now))
    d.tick()
    assert d.seq.phase == Phase.POSITION  # pre-arm checks still failing
    d._keep(d.seq.on_sys_status(PREARM | AHRS, PREARM | AHRS, d.now))
    assert d.seq.phase == Phase.PRESTREAM and d.finish is None


def test_ready_wait_times_out_naming_the_failed_prearm_check_and_never_arms():
    d = Driver(ready_timeout_s=90.0, rate_requests=((1, 500000.0),) + RATES)
    ap_hb(d)
    for _ in range(3):
        d.ack(px4.MAV_CMD_SET_MESSAGE_INTERVAL)
    d.tick()  # a position, but the vehicle agreed to send SYS_STATUS: wait for it
    assert d.seq.phase == Phase.POSITION
    d._keep(d.seq.on_sys_status(PREARM, 0, d.now))
    d._keep(d.seq.on_statustext(px4.MAV_SEVERITY_CRITICAL, "PreArm: Compass not calibrated", d.now))
    d.wait(89.0)
    assert d.finish is None
    d.wait(1.2)
    assert d.finish.code == EXIT_FAILED and "PreArm: Compass not calibrated" in d.finish.reason
    assert not [c for c in d.commands() if c.command == px4.MAV_CMD_COMPONENT_ARM_DISARM]


def test_a_vehicle_streaming_slower_than_configured_gets_the_controller_at_its_rate():
    d = Driver(control_rate_hz=250.0, select_rate=True, rate_min_hz=50.0)
    d.to_prestream()
    for _ in range(210):
        d.t += 0.005
        d.seq.on_tick(d.t, d.now, vehicle_rate_hz=200.0)
        d._keep(d.seq.take())
    sel = [a for a in d.actions if isinstance(a, SelectRate)]
    assert [a.rate_hz for a in sel] == [200.0] and d.seq.phase == Phase.PRESTREAM  # streams 1 s again
    for _ in range(210):
        d.t += 0.005
        d.seq.on_tick(d.t, d.now, vehicle_rate_hz=200.0)
        d._keep(d.seq.take())
    assert d.seq.phase == Phase.OFFBOARD and d.finish is None and len(sel) == 1
    d = Driver(control_rate_hz=250.0, select_rate=True, rate_min_hz=50.0)  # below the floor: as before
    d.to_prestream()
    for _ in range(60):
        d.t += 0.025
        d.seq.on_tick(d.t, d.now, vehicle_rate_hz=40.0)
        d._keep(d.seq.take())
    assert d.finish.code == EXIT_FAILED and "--rate 40" in d.finish.reason


def test_hover_thrust_is_read_from_the_vehicle_before_the_flight():
    d = Driver(hover_param="auto")
    to_ready_wait(d)
    req = [a for a in d.actions if isinstance(a, RequestParam)]
    assert [r.name for r in req] == ["MOT_THST_HOVER"]
    d.wait(0.6)
    assert [a.attempt for a in d.actions if isinstance(a, RequestParam)] == [0, 1]  # retried
    d.tick()
    d._keep(d.seq.on_param("MOT_THST_HOVER", 0.39, d.now))
    use = [a for a in d.actions if isinstance(a, UseHoverThrust)]
    assert use == [UseHoverThrust(0.39, "MOT_THST_HOVER", adapt=True)] and d.seq.hover_thrust == 0.39


def test_an_unanswered_hover_thrust_read_delays_offboard_2_s_of_vehicle_time_then_flies_the_configured_one():
    d = Driver(hover_param="MPC_THR_HOVER")
    d.to_prestream()
    d.tick(n=251)  # 1 s: PRESTREAM would be over
    assert d.seq.phase == Phase.PRESTREAM
    d.tick(n=500)
    assert d.seq.phase == Phase.OFFBOARD
    assert any(isinstance(a, Log) and "no PARAM_VALUE MPC_THR_HOVER" in a.text for a in d.actions)
    assert not [a for a in d.actions if isinstance(a, UseHoverThrust)]


def test_ground_contact_in_flight_lands_on_idle_setpoints_and_exits_3_once_disarmed():
    """The vehicle on the ground in flight (a height estimate that is off by the flight level): no more
    controller setpoints pushing it across the ground; its LAND, idle until it takes over, disarm, exit 3."""
    d = Driver(duration_s=10.0, land_at_s=5.0)
    d.to_fly()
    d.tick(n=100)
    d._keep(d.seq.on_ground_contact(2.5, 0.61, d.now))
    assert d.seq.phase == Phase.LAND and d.last_command().command == px4.MAV_CMD_NAV_LAND
    assert d.seq.ground_contact_s == 2.5
    assert any(isinstance(a, Log) and "ground contact in flight" in a.text and "0.61 m up" in a.text
               for a in d.actions)
    assert d.tick() == Stream.IDLE
    d.ack(px4.MAV_CMD_NAV_LAND)
    assert d.tick() == Stream.NONE
    d.heartbeat(mode=LAND, armed=True)
    d._keep(d.seq.on_landed_state(px4.MAV_LANDED_STATE_ON_GROUND, d.now))
    assert d.seq.phase == Phase.DISARM
    d.ack(px4.MAV_CMD_COMPONENT_ARM_DISARM)
    d.heartbeat(mode=LAND, armed=False)
    assert d.finish.code == EXIT_FAILSAFE and "ground contact in flight at scenario time 2.500 s" in d.finish.reason
