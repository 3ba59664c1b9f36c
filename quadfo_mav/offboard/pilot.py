"""The deterministic core of the offboard client: vehicle messages in, MAVLink messages out.

:class:`Pilot` joins the flight sequence (:mod:`.state_machine`), the state assembly (:mod:`.telemetry`), a
controller, the scenario, the thrust model and the setpoint encoding. It owns no socket and reads no clock:
the asyncio shell (:mod:`.client`) and the replay (:mod:`.replay`) both drive it with

    out = pilot.start(now)          # messages to send
    out = pilot.handle(msg, now)    # one message received from the vehicle
    out = pilot.timer(now)          # wall-clock housekeeping (retries, timeouts, stale telemetry)
    out = pilot.interrupt(now)      # Ctrl-C

``now`` (seconds, any monotonic origin) decides only failures and retries. The setpoints are a function of
the received messages and their order alone, so feeding a recorded flight's vehicle messages again
reproduces every setpoint bit for bit (:mod:`.replay`):

- the controller steps once per control period of vehicle time, inline with the message that completes a
  state sample (no second task that another message could overtake), at the fixed step ``1 / rate``: when
  samples were lost or dropped (a lossy, jittered link), the periods no sample answered are stepped first on
  the last state the controller had (held, with the reference of their time), their output not sent; more than
  ``telemetry.max_missed_ticks`` of them in a row is a failsafe;
- each setpoint carries the vehicle stamp of the state it answers (the SITL's lockstep needs exactly that);
- the scenario starts at the first sample after the vehicle armed, at the position (and heading) the vehicle
  has then, and its time is the vehicle time since then;
- a scenario that ends on the ground has its final descent handed over to the vehicle's LAND
  (``landing.handover: autopilot``, :meth:`~quadfo_mav.scenario.Scenario.final_descent_s`): from that time on the
  reference is held at its pre-descent value until the vehicle has settled over it (:mod:`.handover`, GNSS
  velocity from GPS_RAW_INT) and then until it accepts the LAND;
- with a land detector (:mod:`quadfo_mav.land_detector`), checked at every sample of the flight on the state, the
  reference and the thrust the controller demanded last: a landed vehicle ends the scenario there (the sequence
  streams idle setpoints, lands and disarms, as at the scenario's end) instead of being pushed into the ground;
- with ``estimate.height_source: baro`` the state's z is the barometer's height from the scenario's start on
  (:mod:`.baro_height`, fed with every ALTITUDE; the autopilot's z again, said in the log, if it stops or disagrees);
- while the sequence streams, the latest state sample is answered exactly once (also when streaming starts
  between two samples: a lockstep vehicle waits for that answer before it steps again).

Every answered sample is recorded (:attr:`Pilot.record`) for the run directory: vehicle time, phase, state,
reference, command, controller internals, the normalised setpoint.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable

from ..mavlink import px4
from ..mavlink.codec import mavlink2
from ..model import VehicleParams
from ..state import SAT_TILT, ZERO3, Reference, VehicleState
from .autopilot import MULTIROTOR_TYPES
from .baro_height import BaroHeight, BaroHeightConfig
from .settings import OffboardConfig
from .setpoints import (SetpointGuard, actuator_scales, actuator_setpoint, attitude_setpoint, idle_actuator,
                        idle_attitude, limit_tilt)
from .state_machine import (Finish, FlightSequence, Log, Phase, RequestParam, SelectRate, SendCommand, Stream,
                            UseHoverThrust, VehicleStatus)
from .excursion import ExcursionConfig, ExcursionMonitor, at_tilt_limit, tilt_limit_cos
from .handover import SettleConfig, SettleGate
from .record import TickRecorder
from .takeoff import LiftoffDetector, TakeoffConfig, TakeoffRamp
from .telemetry import TelemetryAssembler
from .thrust_model import ThrustModel

PHASE_CODES = {p: i for i, p in enumerate(Phase)}

# The members the per-tick path compares with, bound once: on Python 3.11 every attribute read on an Enum class goes
# through EnumType's __getattr__ hook (about 0.1 µs, several per tick).
_FLY, _PRESTREAM = Phase.FLY, Phase.PRESTREAM
_NO_STREAM, _IDLE = Stream.NONE, Stream.IDLE

SETPOINT_TYPES = ("SET_ATTITUDE_TARGET", "SET_ACTUATOR_CONTROL_TARGET")


@dataclass(frozen=True)
class PilotSetup:
    """Everything that shapes the setpoints; saved in the run directory so that a replay rebuilds it."""

    output: str
    """'attitude' (SET_ATTITUDE_TARGET) or 'torque' (SET_ACTUATOR_CONTROL_TARGET group 0)."""
    rate_hz: float
    duration_s: float
    hover_thrust: float
    dry_run: bool = False
    allow_takeover: bool = False
    hover_param: str | None = None
    """Read the hover thrust from this vehicle parameter and fly it instead of ``hover_thrust`` (MPC_THR_HOVER,
    MOT_THST_HOVER, or 'auto': the connected autopilot's); None: fly ``hover_thrust``."""
    lockstep: bool = False
    """The vehicle is a lockstep simulator whose clock waits for our setpoints (the bundled SITL): when the
    stream stops (landing, failsafe, takeover) the pilot hands the clock back by turning ATTITUDE off
    (SET_MESSAGE_INTERVAL −1, docs/sitl.md), so that the vehicle runs on by itself."""


class Pilot:
    def __init__(self, setup: PilotSetup, settings: OffboardConfig, vehicle: VehicleParams, controller: Any,
                 scenario: Any, log: Callable[[str, str], None] | None = None, land_detector: Any = None,
                 controller_factory: Callable[[float], Any] | None = None):
        """``controller_factory(rate_hz)`` builds the controller again at another fixed step: with it, a vehicle
        that streams slower than ``setup.rate_hz`` is flown at the rate it streams (the sequence's
        :class:`SelectRate`), without it the flight stops there."""
        if setup.output not in ("attitude", "torque"):
            raise ValueError(f"output {setup.output!r}: expected 'attitude' or 'torque'")
        self.setup = setup
        self.settings = settings
        self.vehicle = vehicle
        self.controller = controller
        self.scenario = scenario
        self._log_fn = log
        ident = settings["identity"]
        self.target = (ident["target_system"], ident["target_component"])
        self.source = (ident["source_system"], ident["source_component"])
        tel = settings["telemetry"]
        self.stale_timeout_s = tel["stale_timeout_s"]
        self.max_missed_ticks = tel["max_missed_ticks"]
        self._period_us = int(round(1e6 / setup.rate_hz))
        self._ctl_stamp_us: int | None = None
        """Vehicle stamp of the last controller step (real or held)."""
        self._ctl_local: VehicleState | None = None
        """The state (scenario time) of the last controller step on a real sample: what missed periods hold."""
        self.missed_ticks = 0
        """Control periods stepped on a held state (no sample for them), over the flight."""
        self.telemetry = TelemetryAssembler(
            attitude_source=tel["attitude_source"], position_source=tel["position_source"], tick_on=tel["tick_on"],
            control_period_s=1.0 / setup.rate_hz, max_position_age_s=tel["position_max_age_s"],
            max_jump_s=tel["max_time_jump_s"])
        self.controller_factory = controller_factory
        self.rate_hz = setup.rate_hz
        """The control rate in force: ``setup.rate_hz``, or the vehicle's stream rate once the sequence selected it."""
        self.hover_source = "config"
        """Where the hover thrust in force came from: 'config' or the vehicle parameter's name."""
        landing = settings["landing"]
        self.descent_s = scenario.final_descent_s(landing["handover_below_m"], until_s=setup.duration_s)
        """Scenario time of the start of the final descent, or None (the scenario does not end on the ground)."""
        self.land_at_s = self.descent_s if landing["handover"] == "autopilot" else None
        """Scenario time of the start of the final descent, from which the flight is handed over to the vehicle's
        LAND (once settled: :attr:`settle`), or None."""
        self.settle = SettleGate(SettleConfig.from_settings(landing))
        self.seq = FlightSequence(settings.sequence(duration_s=setup.duration_s, rate_hz=setup.rate_hz,
                                                    dry_run=setup.dry_run, allow_takeover=setup.allow_takeover,
                                                    land_at_s=self.land_at_s,
                                                    select_rate=controller_factory is not None,
                                                    hover_param=setup.hover_param))
        self.thrust = ThrustModel(settings.thrust_model(setup.hover_thrust), vehicle.mass_kg, vehicle.gravity_m_s2)
        est = settings["estimate"]
        self.baro = BaroHeight(BaroHeightConfig.from_settings(est)) if est["height_source"] == "baro" else None
        """The barometer height flown instead of the autopilot's z (``estimate.height_source: baro``), or None."""
        self.tilt_max_rad = math.radians(settings["control"]["tilt_max_deg"])
        self._tilt_limit_cos = tilt_limit_cos(self.tilt_max_rad)
        self.guard = SetpointGuard()
        self.torque_mode = setup.output == "torque"
        self._scales = actuator_scales(vehicle)
        self._state: VehicleState | None = None
        self._stamp_us = 0
        self._answered = True
        self._t0: float | None = None
        self._scn = None
        self._ref_at: tuple | None = None
        """(scenario time, reference) of the last :meth:`_reference`: the land detector and the controller ask for
        the same sample's reference."""
        self.origin_nwu_m: tuple[float, float, float] | None = None
        self.origin_yaw_rad: float | None = None
        self.land_config = land_detector
        """:class:`~quadfo_mav.land_detector.LandDetectorConfig`, or None (no land detection)."""
        self.land = None
        self.takeoff_config = TakeoffConfig.from_settings(settings["takeoff"])
        self.liftoff: LiftoffDetector | None = None
        """Until it says airborne, the controller is reset before each step (:mod:`.takeoff`)."""
        self.ramp: TakeoffRamp | None = None
        """The reference from liftoff to the first target while it lasts (:mod:`.takeoff`)."""
        self._ramp_pending = self.takeoff_config.ramp_s > 0.0
        self.excursion_config = ExcursionConfig.from_settings(settings["failsafe"])
        self._left_ground = False
        """The vehicle's landed state said it was off the ground after liftoff (:meth:`_check_ground_contact`)."""
        self.excursion: ExcursionMonitor | None = None
        """The excursion failsafe (:mod:`.excursion`, robustness F9), from the first controller step on."""
        self._tilt_limited = False
        self._last_thrust_n = math.inf
        self.record = TickRecorder()
        """One row per answered sample (:mod:`.record`)."""
        self.sent_setpoints = 0
        self.logs: list[tuple[float, str, str]] = []
        self.counters = self.telemetry.counters
        self._now = 0.0
        self._watch_from: float | None = None
        self._rewatch = False
        self._released = False
        self._deferred: list = []
        """Lockstep: commands produced between two frames, sent with the next answer (before its setpoint)."""
        self._hb_due_us: int | None = None
        self._hb_period_us = int(round(1e6 / ident["heartbeat_hz"]))
        """Wall time the stream (re)started: telemetry staleness counts from no earlier than this."""
        self.status_text: list[tuple[int, str]] = []

    # ------------------------------------------------------------------ outputs
    def _say(self, level: str, text: str) -> None:
        self.logs.append((self._now, level, text))
        if self._log_fn is not None:
            self._log_fn(level, text)

    def _run(self, actions: list, out: list) -> None:
        for a in actions:
            if isinstance(a, SendCommand):
                p = a.params
                out.append(mavlink2.MAVLink_command_long_message(
                    self.target[0], self.target[1], a.command, min(a.attempt, 255), *p))
                if a.attempt:
                    self._say("info", f"{a.label}: retry {a.attempt}")
                else:
                    self._say("info", f"sent: {a.label}")
            elif isinstance(a, Log):
                self._say(a.level, a.text)
            elif isinstance(a, Finish):
                # the failure itself was logged as an error when it happened: this is the summary line
                self._say("info", f"exit {a.code}: {a.reason}")
            elif isinstance(a, RequestParam):
                out.append(mavlink2.MAVLink_param_request_read_message(
                    self.target[0], self.target[1], a.name.encode(), -1))
                self._say("info", f"sent: read parameter {a.name}" + (f" (retry {a.attempt})" if a.attempt else ""))
            elif isinstance(a, UseHoverThrust):
                cfg = self.settings.thrust_model(a.value)
                if a.adapt and not cfg.adapt:
                    cfg = dataclasses.replace(cfg, adapt=True)
                self.thrust = ThrustModel(cfg, self.vehicle.mass_kg, self.vehicle.gravity_m_s2)
                self.hover_source = a.source
            elif isinstance(a, SelectRate):
                self._select_rate(a.rate_hz)

    def _select_rate(self, rate_hz: float) -> None:
        """Fly the controller at ``rate_hz`` (before its first step: the sequence selects it during PRESTREAM,
        whose setpoints are idle ones). Wall time spent here only delays the stream."""
        assert self.controller_factory is not None and self._t0 is None
        self.controller = self.controller_factory(rate_hz)
        self.rate_hz = rate_hz
        self._period_us = int(round(1e6 / rate_hz))
        self.telemetry.period_us = self._period_us
        self._rewatch = True  # building it may have taken a while: staleness counts from the next timer call

    @property
    def finished(self) -> Finish | None:
        return self.seq.finished

    @property
    def heartbeat_on_vehicle_time(self) -> bool:
        """Lockstep and streaming: the companion HEARTBEAT goes out with the answers, on vehicle time (the shell's
        wall-clock heartbeat task stands aside), so that a lockstep run depends on nothing but the messages."""
        return self.setup.lockstep and self.seq.stream != Stream.NONE and self.sent_setpoints > 0

    def _between_frames(self, out: list, mark: int) -> None:
        """Lockstep, while streaming: hold back what was produced since ``out[mark]`` for the next answer.

        docs/sitl.md, lockstep ordering: a client that sends everything in response to frames, the acknowledging
        setpoint last, gets a bit-identical run; a command sent when an ack or heartbeat arrives would land at t
        or t + P depending on scheduling."""
        if not self.setup.lockstep:
            return
        if self.seq.stream is not _NO_STREAM and self.sent_setpoints:
            if len(out) > mark:
                self._deferred.extend(out[mark:])
                del out[mark:]
        elif self._deferred:
            out[mark:mark] = self._deferred
            self._deferred = []

    def _release_lockstep(self, out: list) -> None:
        if self.seq.stream is _NO_STREAM and self.setup.lockstep and not self._released and self.sent_setpoints:
            self._released = True
            out.append(mavlink2.MAVLink_command_long_message(
                self.target[0], self.target[1], px4.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                float(mavlink2.MAVLINK_MSG_ID_ATTITUDE), -1.0, 0, 0, 0, 0, 0))
            self._say("info", "setpoints stopped: lockstep clock handed back to the vehicle (ATTITUDE off)")

    def heartbeat_message(self):
        """The companion's HEARTBEAT (MAV_TYPE_ONBOARD_CONTROLLER, no autopilot), sent at 1 Hz by the shell."""
        return mavlink2.MAVLink_heartbeat_message(px4.MAV_TYPE_ONBOARD_CONTROLLER, px4.MAV_AUTOPILOT_INVALID, 0, 0,
                                                  px4.MAV_STATE_ACTIVE, 3)

    # ------------------------------------------------------------------ events
    def start(self, now: float) -> list:
        self._now = now
        out: list = []
        self._run(self.seq.start(now), out)
        return out

    def timer(self, now: float) -> list:
        """Retries and timeouts; telemetry lost for ``stale_timeout_s`` raises the failsafe."""
        self._now = now
        out: list = []
        seq = self.seq
        if self._rewatch:
            self._rewatch, self._watch_from = False, now
        if seq.finished is None and seq.phase not in (Phase.WAIT_HEARTBEAT, Phase.FAILSAFE, Phase.DONE):
            streaming_phase = seq.stream != Stream.NONE or seq.phase in (Phase.OFFBOARD, Phase.ARM)
            # a state needs both streams: either one stale (ATTITUDE lost, positions still coming) is a lost state
            stale = self.telemetry.stale_stream(now, self.stale_timeout_s, self._watch_from) \
                if streaming_phase else None
            if stale is not None:
                self._run(seq.on_fault(f"telemetry lost: no new state for {stale[1]:.2f} s (no new {stale[0]} "
                                       f"sample; limit {self.stale_timeout_s:g} s)", now), out)
        self._run(seq.on_timer(now), out)
        self._between_frames(out, 0)
        self._answer_pending(out)
        self._release_lockstep(out)
        return out

    def fault(self, reason: str, now: float) -> list:
        """Raise the failsafe from outside (an internal error caught by the shell)."""
        self._now = now
        out: list = []
        self._run(self.seq.on_fault(reason, now), out)
        self._between_frames(out, 0)
        self._release_lockstep(out)
        return out

    def interrupt(self, now: float) -> list:
        self._now = now
        out: list = []
        self._run(self.seq.on_interrupt(now), out)
        self._between_frames(out, 0)
        self._answer_pending(out)
        self._release_lockstep(out)
        return out

    def handle(self, msg, now: float) -> list:
        """One message received on the link. Only the target vehicle's messages count."""
        self._now = now
        out: list = []
        if msg.get_srcSystem() != self.target[0] or msg.get_srcComponent() != self.target[1]:
            self.counters["ignored_other_source"] += 1
            return out
        state = self.telemetry.feed(msg, now)
        if state is not None:
            if self.baro is not None:
                state = self._baro_height(state)
            self._on_state(state, now, out)
            return out
        seq = self.seq
        name = msg.get_type()
        if name == "ALTITUDE" and self.baro is not None:
            try:
                self.baro.on_baro(int(msg.time_usec), float(msg.altitude_monotonic))
            except (TypeError, ValueError, OverflowError):
                self.counters["altitude_malformed"] += 1
            return out
        if name == "HEARTBEAT":
            try:
                st = VehicleStatus(int(msg.type), int(msg.autopilot), int(msg.base_mode), int(msg.custom_mode),
                                   int(msg.system_status))
            except (TypeError, ValueError):
                self.counters["heartbeat_malformed"] += 1
                return out
            self._run(seq.on_heartbeat(st, now), out)
        elif name == "COMMAND_ACK":
            ts = getattr(msg, "target_system", 0)
            if ts not in (0, self.source[0]):
                return out
            self._run(seq.on_ack(int(msg.command), int(msg.result), now), out)
        elif name == "EXTENDED_SYS_STATE":
            self._run(seq.on_landed_state(int(msg.landed_state), now), out)
        elif name == "SYS_STATUS":
            self._run(seq.on_sys_status(int(msg.onboard_control_sensors_present),
                                        int(msg.onboard_control_sensors_health), now), out)
        elif name == "GPS_RAW_INT":
            if msg.vel != 0xFFFF and (msg.cog != 0xFFFF or msg.vel == 0):
                self.settle.on_gnss(msg.time_usec * 1e-6, msg.vel * 0.01, 0.0 if msg.cog == 0xFFFF else msg.cog * 0.01)
            self._run(seq.on_gps(int(msg.fix_type), int(msg.satellites_visible), now), out)
        elif name == "PARAM_VALUE":
            pid = msg.param_id if isinstance(msg.param_id, str) else bytes(msg.param_id).decode("ascii", "replace")
            value = float(msg.param_value)
            if math.isfinite(value):
                self._run(seq.on_param(pid.split("\0", 1)[0], value, now), out)
        elif name == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("utf-8", "replace")
            text = text.split("\0", 1)[0]
            self.status_text.append((int(msg.severity), text))
            self._say("vehicle", text)
            self._run(seq.on_statustext(int(msg.severity), text, now), out)
        else:
            return out
        self._between_frames(out, 0)
        self._answer_pending(out)
        self._release_lockstep(out)
        return out

    def _baro_height(self, state: VehicleState) -> VehicleState:
        """``state`` with the barometer height (:mod:`.baro_height`) as z, from the scenario's start on."""
        baro, stamp = self.baro, self.telemetry.tick_stamp_us
        if not baro.anchored:
            if self._t0 is None and self.seq.phase is not _FLY:
                return state
            why = baro.anchor(stamp, state.pos_nwu_m[2])
            self._say("warning" if why else "info", f"height source: {why}; flying the autopilot's z" if why else
                      f"height source: barometer from here (reference {baro.baro_ref_m:.2f} m, autopilot z "
                      f"{baro.z_ref_m:.2f} m)")
            return state
        was = baro.fallback
        z = baro.height(stamp, state.pos_nwu_m[2], state.vel_nwu_m_s[2])
        if baro.fallback is not None and was is None:
            self._say("warning", f"height source: {baro.fallback}; flying the autopilot's z from here")
        p = state.pos_nwu_m
        return dataclasses.replace(state, pos_nwu_m=(p[0], p[1], z))

    def _on_state(self, state: VehicleState, now: float, out: list) -> None:
        """A new state sample (a tick): the land detector, the sequence, the answer if streaming."""
        seq = self.seq
        self._state = state
        self._stamp_us = self.telemetry.tick_stamp_us
        self._answered = False
        phase = seq.phase
        if phase is _FLY and self.liftoff is not None and self.liftoff.airborne:
            self._check_ground_contact(state, now, out)
        if seq.phase is _FLY and self.land is not None:
            self._check_landed(state, now, out)
        settled, detail = True, ""
        if phase is _FLY and self.land_at_s is not None and self._t0 is not None \
                and state.t_s - self._t0 >= self.land_at_s:
            hold = self._reference(state.t_s - self._t0).pos_nwu_m
            settled = self.settle.settled(state.t_s, state.vel_nwu_m_s, state.euler_rad, state.pos_nwu_m, hold)
            detail = self.settle.last
            if seq.landed_state == px4.MAV_LANDED_STATE_ON_GROUND:  # down already (the estimate was off)
                settled, detail = True, "the vehicle says it is on the ground"
        stream = seq.on_tick(state.t_s, now, self.telemetry.stream_rate_hz() if phase is _PRESTREAM else None,
                             settled, detail)
        self._run(seq.take(), out)
        if stream is not _NO_STREAM:
            self._answer(stream, out)
        self._between_frames(out, len(out))
        self._release_lockstep(out)

    def _check_ground_contact(self, state: VehicleState, now: float, out: list) -> None:
        """ON_GROUND from the vehicle after it was seen off the ground, from the end of the takeoff ramp to the
        final descent: the height estimate is off (:meth:`FlightSequence.on_ground_contact`). Not during the
        ramp: a vehicle that hops on lifting off touches the ground again (gps seed 5, PTFSMC torque, at 0.8 s)."""
        if self._ramp_pending or self.ramp is not None:
            return
        on_ground = self.seq.landed_state == px4.MAV_LANDED_STATE_ON_GROUND
        if not self._left_ground:
            self._left_ground = not on_ground and self.seq.landed_state != px4.MAV_LANDED_STATE_UNDEFINED
            return
        t = state.t_s - self._t0
        if on_ground and (self.descent_s is None or t < self.descent_s):
            self._run(self.seq.on_ground_contact(t, state.pos_nwu_m[2] - self.liftoff.ground_z_m, now), out)

    def _check_landed(self, state: VehicleState, now: float, out: list) -> None:
        t = state.t_s - self._t0
        try:
            ref = self._reference(t)
            landed = self.land.update(t, state.pos_nwu_m, state.vel_nwu_m_s, ref.pos_nwu_m[2], ref.vel_nwu_m_s[2],
                                      self._last_thrust_n)
        except Exception:  # noqa: BLE001 - the controller step reports a bad state; never land on an error
            return
        if landed:
            self._run(self.seq.on_touchdown(t, now), out)

    # ------------------------------------------------------------------ setpoints
    def _answer_pending(self, out: list) -> None:
        if not self._answered and self._state is not None and self.seq.stream is not _NO_STREAM:
            self._answer(self.seq.stream, out)

    def _answer(self, stream: Stream, out: list) -> None:
        state = self._state
        assert state is not None
        if self.sent_setpoints == 0:
            self._watch_from = self._now
        self._answered = True
        stamp = self._stamp_us
        if stream is _IDLE:
            sp, ok, row = self._idle(state, stamp), True, None
        else:
            sp, row, err = self._control(state, stamp)
            if sp is not None and self.guard.passes(sp):
                ok = True
            else:
                sp, ok = self.guard.check(sp, self._idle(state, stamp))
            if not ok:
                self._run(self.seq.on_fault(err or "non-finite setpoint "
                                            f"at vehicle time {state.t_s:.3f} s (held the last safe one)", self._now),
                          out)
        if ok:
            self.guard.last_safe = sp
            if row is not None and self.excursion is not None and self.seq.phase is _FLY:
                why = self.excursion.update(row[0], state.pos_nwu_m, row[1].pos_nwu_m, self._tilt_limited)
                if why is not None:  # F9: diverging; this setpoint is the last one
                    self._run(self.seq.on_fault(f"excursion: {why}", self._now), out)
        if self.setup.lockstep:
            if self._deferred:
                out.extend(self._deferred)
                self._deferred = []
            if self._hb_due_us is None or stamp >= self._hb_due_us:
                out.append(self.heartbeat_message())
                self._hb_due_us = stamp + self._hb_period_us
        out.append(sp.message(*self.target))
        self.sent_setpoints += 1
        self._record(state, stream, sp, row)

    def _idle(self, state: VehicleState, stamp: int):
        return idle_actuator(stamp) if self.torque_mode else idle_attitude(stamp // 1000, state.euler_rad[2])

    def _control(self, state: VehicleState, stamp: int):
        """(setpoint or None, recorded internals, error text) of one controller step."""
        if self._t0 is None:
            self._t0 = state.t_s
            self.origin_nwu_m = state.pos_nwu_m
            self.origin_yaw_rad = state.euler_rad[2]
            self._scn = self.scenario.relative_to(state.pos_nwu_m, state.euler_rad[2])
            self.controller.reset()
            self.thrust.reset()
            self.excursion = ExcursionMonitor(self.excursion_config, state.pos_nwu_m)
            self.liftoff = LiftoffDetector(self.takeoff_config, state.pos_nwu_m[2])
            if self.land_config is not None:
                from ..land_detector import LandDetector
                self.land = LandDetector(self.land_config, self.vehicle.mass_kg, self.vehicle.gravity_m_s2,
                                         state.pos_nwu_m[2])
        t = state.t_s - self._t0
        local = VehicleState(t, state.pos_nwu_m, state.vel_nwu_m_s, state.euler_rad, state.euler_rate_rad_s,
                             state.rotor_residual_rad_s)
        last, held = self._ctl_stamp_us, self._ctl_local
        missed = 0 if last is None else (stamp - last + self._period_us // 2) // self._period_us - 1
        if missed > self.max_missed_ticks:
            return None, None, (f"telemetry gap: {missed} control periods without a state sample before vehicle "
                                f"time {state.t_s:.3f} s (limit telemetry.max_missed_ticks = {self.max_missed_ticks})")
        self._ctl_stamp_us, self._ctl_local = stamp, local
        lift = self.liftoff
        grounded = not lift.airborne and not lift.update(t, state.pos_nwu_m[2], self.seq.landed_state)
        lifted = lift.liftoff_t_s == t and self.takeoff_config.hold_until_liftoff
        if lifted:
            self._say("info", f"liftoff at scenario time {t:.3f} s: the controller's integrators start")
        if self._ramp_pending and lift.airborne:
            self._ramp_pending = False
            T = self.takeoff_config.ramp_s
            self.ramp = TakeoffRamp(t, T, state.pos_nwu_m, state.vel_nwu_m_s, self._scn.reference(t + T).pos_nwu_m)
            self._ref_at = None  # the land detector may have asked for this tick's reference before the ramp
        try:
            if missed > 0 and held is not None:
                self.missed_ticks += missed
                c = self.counters
                c["ticks_held"] += missed
                if missed > c["ticks_held_longest_run"]:
                    c["ticks_held_longest_run"] = missed
            if grounded:
                self.controller.reset_integrals()  # integral and fractional states held at their start (.takeoff)
            elif missed > 0 and held is not None:
                # fixed-step controllers: one step per control period of vehicle time; the periods no sample
                # answered run on the held state (zero-order hold) with the reference of their own time
                for i in range(1, missed + 1):
                    ti = (last + i * self._period_us) * 1e-6 - self._t0
                    self.controller.update(VehicleState(ti, held.pos_nwu_m, held.vel_nwu_m_s, held.euler_rad,
                                                        held.euler_rate_rad_s, held.rotor_residual_rad_s),
                                           self._takeoff_reference(ti, self._scn.reference(ti)))
            ref = self._reference(t)
            co = self.controller.update(local, ref)
            cmd = co.command
            self._last_thrust_n = cmd.thrust_n
            self._tilt_limited = bool(cmd.saturation & SAT_TILT) or at_tilt_limit(
                cmd.euler_sp_rad, self.tilt_max_rad, self._tilt_limit_cos)
            if self.torque_mode:
                sp, _clip = actuator_setpoint(stamp, cmd.thrust_n, cmd.torque_flu_nm, self.vehicle, self._scales)
            else:
                e, _tilt = limit_tilt(cmd.euler_sp_rad, self.tilt_max_rad)
                u = self.thrust.normalise(cmd.thrust_n)
                sp = attitude_setpoint(stamp // 1000, e, u)
                self.thrust.observe(state.t_s, state.vel_nwu_m_s[2], state.euler_rad[0], state.euler_rad[1],
                                    airborne=self.seq.landed_state == px4.MAV_LANDED_STATE_IN_AIR)
        except Exception as exc:  # a controller error must not escape: hold, failsafe
            return None, None, f"controller error at vehicle time {state.t_s:.3f} s: {type(exc).__name__}: {exc}"
        return sp, (t, ref, co), None

    def _reference(self, t: float):
        at = self._ref_at
        if at is None or at[0] != t:
            land_at = self.land_at_s
            if land_at is not None and t >= land_at:
                # handed over (or about to be): until the vehicle accepts its LAND, hold the reference from
                # before the descent rather than fly the descent on our estimate
                at = self._ref_at = (t, self._scn.reference(land_at - 1e-6))
            else:
                at = self._ref_at = (t, self._takeoff_reference(t, self._scn.reference(t)))
        return at[1]

    def _takeoff_reference(self, t: float, ref):
        """The scenario's reference, or during takeoff the takeoff's (:mod:`.takeoff`): before liftoff the
        horizontal position where the vehicle armed, then the ramp until it ends or the scenario's target moves."""
        if self._ramp_pending:
            o = self.origin_nwu_m
            return Reference(t, (o[0], o[1], ref.pos_nwu_m[2]), ZERO3, ZERO3, ref.yaw_rad, ref.yaw_rate_rad_s,
                             ref.yaw_acc_rad_s2)
        ramp = self.ramp
        if ramp is None:
            return ref
        if t >= ramp.end_s or ref.pos_nwu_m != ramp.target:
            if t >= ramp.t0_s:
                self.ramp = None
            return ref
        return ramp.reference(t, ref)

    def _record(self, state: VehicleState, stream: Stream, sp, row) -> None:
        if row is None:
            t, ref, co = math.nan, None, None
        else:
            t, ref, co = row
        self.record.append(state, self._stamp_us, PHASE_CODES[self.seq.phase], stream.value, t, ref, co,
                           sp.values(), self.thrust.hover, self.telemetry.position_age_s)

    # ------------------------------------------------------------------ summary
    def plan(self) -> str:
        """What the flight will do, for --dry-run and the log."""
        st = self.seq.status
        ap = self.seq.autopilot
        s = self.setup
        lines = [
            f"vehicle: system {self.target[0]} component {self.target[1]}"
            + (f", {ap.name} {MULTIROTOR_TYPES.get(st.mav_type, st.mav_type)}, mode {ap.mode_name(st.custom_mode)}, "
               f"{'armed' if st.armed else 'disarmed'}" if st is not None and ap is not None else ""),
            f"controller: {getattr(self.controller, 'name', '?')} at {s.rate_hz:g} Hz, output {s.output} ("
            + ("SET_ACTUATOR_CONTROL_TARGET group 0" if self.torque_mode else
               f"SET_ATTITUDE_TARGET, hover thrust {s.hover_thrust:g}") + ")",
            f"scenario: {getattr(self.scenario, 'name', '?')}, {s.duration_s:g} s, positions relative to where the "
            f"vehicle stands when it arms",
            "sequence: stream setpoints "
            f"{self.seq.cfg.prestream_s:g} s → OFFBOARD → arm → fly → "
            + (f"the vehicle's LAND at the final descent ({self.land_at_s:g} s)" if self.land_at_s is not None
               else "land") + " → disarm; failsafe action "
            f"{self.seq.cfg.failsafe_action}, telemetry timeout {self.stale_timeout_s:g} s",
        ]
        if ap is not None and ap.name == "ArduPilot" and not self.torque_mode:
            lines.append("ArduPilot: GUIDED reads thrust as thrust only with GUID_OPTIONS bit 3 (8) set; check it")
        return "\n".join(lines)

