"""The flight sequence of the offboard client, as a small explicit and pure state machine.

    WAIT_HEARTBEAT → PRECHECK → REQUEST_RATES → POSITION → PRESTREAM → OFFBOARD → ARM → FLY → LAND → DISARM → DONE
                                                   any failure on the way → FAILSAFE (or straight to the exit)

PRECHECK checks what the heartbeat tells (autopilot, vehicle type, not armed in another mode unless a takeover
is allowed); POSITION waits for the vehicle to be ready: a complete, finite state sample (position valid), and,
where the vehicle reports them, a GPS fix (GPS_RAW_INT), a healthy attitude estimate and passing pre-arm checks
(SYS_STATUS ``MAV_SYS_STATUS_AHRS``, ``MAV_SYS_STATUS_PREARM_CHECK``), and the hover thrust read from its
parameters (PARAM_REQUEST_READ), with progress logged while it waits: a cold-started ArduPilot needs about 40 s
of simulated time for its EKF to use GPS. Telemetry that already flows (PX4) passes POSITION at once; a lockstep
simulator publishes only once the ATTITUDE rate is set, hence the order.

No sockets, no clock, no controller: the caller feeds events (``on_heartbeat``, ``on_ack``, ``on_tick``,
``on_timer``, ...) with the wall time ``now`` (monotonic seconds) and the vehicle time of state samples, and
gets back :class:`SendCommand`, :class:`Log` and :class:`Finish` actions; :attr:`FlightSequence.stream` says
what to answer a state sample with (nothing, an idle setpoint, or the controller's setpoint).

Which clock decides what:

- *Vehicle time* (the ``t_s`` of state samples) decides everything that shapes a setpoint: how long the
  setpoint stream has lasted before OFFBOARD is asked, when the scenario starts (the first sample after
  arming) and ends. Transitions are otherwise triggered by messages (COMMAND_ACK, HEARTBEAT), so a replay
  that feeds the same messages in the same order reaches the same phase at the same message.
- *Wall time* (``now``) only decides failures: each phase has a timeout, each command is retried after
  ``ack_timeout_s`` at most ``command_retries`` times (MAVSDK: 0.5 s, 3 retries), and nothing waits forever.

Heartbeats can lag an acknowledged command (they come at 1 Hz), so a phase that needs OFFBOARD or the armed bit
accepts the COMMAND_ACK as confirmation; the vehicle is then said to have *left* OFFBOARD (or disarmed) only
when a heartbeat contradicts a state a heartbeat had already shown, or when two heartbeats in a row after the
ACK contradict it.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass, field

from ..mavlink import px4
from .autopilot import MULTIROTOR_TYPES, Autopilot, autopilot_of

EXIT_OK = 0
EXIT_FAILED = 1
"""A step failed or timed out (nothing was left flying by us)."""
EXIT_FAILSAFE = 3
"""A failsafe fired in flight (telemetry lost or stale, a non-finite setpoint, a controller error)."""
EXIT_LEFT_OFFBOARD = 4
"""The vehicle left OFFBOARD or disarmed while we commanded it (pilot takeover, vehicle failsafe)."""
EXIT_INTERRUPTED = 130


class Phase(enum.Enum):
    WAIT_HEARTBEAT = "wait for heartbeat"
    PRECHECK = "pre-flight checks"
    REQUEST_RATES = "request telemetry rates"
    POSITION = "wait for the vehicle to be ready"
    PRESTREAM = "stream setpoints before OFFBOARD"
    OFFBOARD = "switch to OFFBOARD"
    ARM = "arm"
    FLY = "fly the scenario"
    LAND = "land"
    DISARM = "disarm"
    FAILSAFE = "failsafe"
    DONE = "done"


class Stream(enum.Enum):
    NONE = 0
    """Send nothing in answer to a state sample."""
    IDLE = 1
    """A safe setpoint that keeps the vehicle where it is on the ground (level, idle thrust)."""
    CONTROL = 2
    """The controller's setpoint."""


# The phases :meth:`FlightSequence.on_tick` tests on every state sample, bound once: on Python 3.11 every attribute
# read on an Enum class goes through EnumType's __getattr__ hook (about 0.1 µs each).
_POSITION, _PRESTREAM, _FLY = Phase.POSITION, Phase.PRESTREAM, Phase.FLY


@dataclass(frozen=True, slots=True)
class VehicleStatus:
    """The parts of a vehicle HEARTBEAT the sequence needs."""

    mav_type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int

    @property
    def armed(self) -> bool:
        return px4.is_armed(self.base_mode)


@dataclass(frozen=True, slots=True)
class SendCommand:
    """Send COMMAND_LONG ``command`` with ``params`` (7 floats); ``attempt`` 0 first, then retries."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    label: str
    attempt: int = 0


@dataclass(frozen=True, slots=True)
class Log:
    level: str
    """'info', 'warning' or 'error'."""
    text: str


@dataclass(frozen=True, slots=True)
class Finish:
    code: int
    reason: str


@dataclass(frozen=True, slots=True)
class RequestParam:
    """Send PARAM_REQUEST_READ for ``name`` (``attempt`` 0 first, then retries)."""

    name: str
    attempt: int = 0


@dataclass(frozen=True, slots=True)
class UseHoverThrust:
    """The vehicle published its hover thrust: fly the thrust model with it."""

    value: float
    source: str
    adapt: bool = False
    """The vehicle does not learn it under a companion's thrust: estimate it online, starting from ``value``."""


@dataclass(frozen=True, slots=True)
class SelectRate:
    """The vehicle streams slower than the configured control rate: step the controller at ``rate_hz``."""

    rate_hz: float


Action = SendCommand | Log | Finish | RequestParam | UseHoverThrust | SelectRate

MSG_SYS_STATUS, MSG_GPS_RAW_INT = 1, 24
_STATUS_NAMES = {MSG_SYS_STATUS: "SYS_STATUS", MSG_GPS_RAW_INT: "GPS_RAW_INT"}
MAV_SYS_STATUS_AHRS = 0x200000
MAV_SYS_STATUS_PREARM_CHECK = 0x10000000
GPS_FIX_3D = 3


@dataclass(frozen=True)
class SequenceConfig:
    """Timeouts and choices of the sequence (``config/offboard.yaml``, sections ``timeouts``, ``sequence``)."""

    heartbeat_timeout_s: float = 10.0
    precheck_timeout_s: float = 5.0
    rates_timeout_s: float = 5.0
    prestream_s: float = 1.0
    prestream_min_rate_hz: float = 2.0
    control_rate_hz: float | None = None
    """The rate the controller was built for (its fixed step): the measured state-sample rate must be within
    ``control_rate_tolerance`` of it, or the controller's integrators and fractional operators would run on
    the wrong time scale."""
    control_rate_tolerance: float = 0.1
    select_rate: bool = False
    """A vehicle streaming slower than ``control_rate_hz`` (ArduPilot: 200 Hz at most) gets the controller at the
    rate it streams (:class:`SelectRate`), down to ``rate_min_hz``; False: exit 1 with the ``--rate`` to use."""
    rate_min_hz: float = 0.0
    ready_timeout_s: float | None = None
    """How long POSITION waits for the vehicle to be ready; None: ``precheck_timeout_s``."""
    ready_progress_s: float = 5.0
    """While POSITION waits, what is still missing is logged this often (wall clock)."""
    ready_gps_fix_min: int = GPS_FIX_3D
    """GPS_RAW_INT fix type the vehicle must report, once it reports one (0: not required)."""
    hover_param: str | None = None
    """Vehicle parameter to read the hover thrust from (MPC_THR_HOVER, MOT_THST_HOVER, or 'auto': the autopilot's
    :attr:`.autopilot.Autopilot.hover_thrust_param`); None: do not read."""
    hover_range: tuple[float, float] = (0.1, 0.9)
    """A published hover thrust outside this range is not used (the configured one is, with a warning)."""
    param_attempts: int = 5
    """PARAM_REQUEST_READ attempts, ``ack_timeout_s`` apart (wall clock: they only send requests)."""
    param_wait_s: float = 2.0
    """PRESTREAM goes on this much longer (vehicle time) for an unanswered hover-thrust read; then the configured
    hover thrust is flown. Vehicle time and message order only, so a replay decides the same."""
    prestream_timeout_s: float = 10.0
    offboard_timeout_s: float = 5.0
    arm_timeout_s: float = 5.0
    fly_margin_s: float = 60.0
    """FLY times out (wall clock) this long after the scenario's duration."""
    land_timeout_s: float = 60.0
    disarm_timeout_s: float = 5.0
    failsafe_command_timeout_s: float = 2.0
    ack_timeout_s: float = 0.5
    command_retries: int = 3
    allowed_types: tuple[int, ...] = (px4.MAV_TYPE_QUADROTOR,)
    allow_takeover: bool = False
    """Accept a vehicle that is already armed (flying) in another mode."""
    failsafe_action: str = "land"
    """'land' (MAV_CMD_NAV_LAND), 'hold', 'rtl' or 'none'."""
    rate_requests: tuple[tuple[int, float], ...] = ()
    """(message id, interval µs) pairs sent with MAV_CMD_SET_MESSAGE_INTERVAL, in order."""
    duration_s: float = 80.0
    """Scenario length (vehicle time from the first sample after arming)."""
    land_at_s: float | None = None
    """Scenario time of the handover to the vehicle's LAND (``landing.handover: autopilot``: the start of the
    scenario's final descent); None: fly the scenario to its end (or to the land detector's touchdown)."""
    settle_timeout_s: float = 0.0
    """From ``land_at_s``, the handover waits at most this long (vehicle time) for the vehicle to have settled
    (:meth:`FlightSequence.on_tick`'s ``settled``, :mod:`.handover`); 0: hand over at ``land_at_s``."""
    dry_run: bool = False


_NO_PARAMS = (0.0,) * 7


def _params(*p: float) -> tuple[float, float, float, float, float, float, float]:
    vals = tuple(float(x) for x in p) + (0.0,) * (7 - len(p))
    return vals  # type: ignore[return-value]


@dataclass
class _Pending:
    cmd: SendCommand
    sent_at: float
    attempts: int = 1
    acked: int | None = None


@dataclass
class _Expect:
    """A vehicle state we expect heartbeats to show (OFFBOARD, armed) once a command was accepted."""

    active: bool = False
    seen: bool = False
    misses: int = 0
    ticks: int = 0
    """State samples received since the command was accepted: a heartbeat after one of them was sent after the
    vehicle acted on the command (messages from one sender arrive in order), so it cannot be a stale one."""

    def activate(self) -> None:
        self.active, self.misses, self.ticks = True, 0, 0

    def contradicted(self) -> bool:
        self.misses += 1
        return self.seen or self.ticks > 0 or self.misses >= 2


@dataclass
class FlightSequence:
    cfg: SequenceConfig
    phase: Phase = Phase.WAIT_HEARTBEAT
    stream: Stream = Stream.NONE
    autopilot: Autopilot | None = None
    status: VehicleStatus | None = None
    fly_t0_s: float | None = None
    finished: Finish | None = None
    landed_state: int = px4.MAV_LANDED_STATE_UNDEFINED
    interrupted: bool = False
    touchdown_s: float | None = None
    """Scenario time at which the land detector ended the scenario (None: it did not)."""
    handover_s: float | None = None
    """Scenario time at which the final descent was handed over to the vehicle's LAND (None: it was not)."""
    ground_contact_s: float | None = None
    """Scenario time at which the vehicle said it was on the ground in flight, above the ground by our estimate
    (None: it did not)."""
    history: list[tuple[float, str]] = field(default_factory=list)
    """(wall time, phase name) of every phase entered."""
    _out: list = field(default_factory=list)
    _entered: float | None = None
    _pending: _Pending | None = None
    _last_text: str = ""
    _precheck_position: bool = False
    _sys_present: int = 0
    _sys_health: int = 0
    _status_expected: set = field(default_factory=set)
    """SYS_STATUS / GPS_RAW_INT whose stream the vehicle accepted to send and that did not come yet."""
    _gps: tuple[int, int] | None = None
    """(fix type, satellites) of the last GPS_RAW_INT."""
    _prearm_text: str = ""
    _param_name: str | None = None
    """The parameter asked for and not answered yet (None: none pending)."""
    _param_retrying: bool = False
    _param_sent_at: float = 0.0
    _param_attempts: int = 0
    _progress_at: float = 0.0
    hover_thrust: float | None = None
    """The hover thrust the vehicle published (None: not read, or not usable)."""
    selected_rate_hz: float | None = None
    """The control rate :class:`SelectRate` chose (None: ``cfg.control_rate_hz`` stands)."""
    _rate_index: int = 0
    _prestream_first: float | None = None
    _prestream_count: int = 0
    _offboard: _Expect = field(default_factory=_Expect)
    _armed: _Expect = field(default_factory=_Expect)
    _armed_by_us: bool = False
    _hb_since_arm: bool = False
    """A heartbeat arrived after the vehicle was known armed: only such a heartbeat can say it disarmed."""
    _fail_code: int = EXIT_FAILED
    _fail_reason: str = ""
    _last_error: str = ""

    # ------------------------------------------------------------------ helpers
    def _emit(self, a: Action) -> None:
        self._out.append(a)

    def _drain(self) -> list:
        out, self._out = self._out, []
        return out

    def _log(self, text: str, level: str = "info") -> None:
        self._emit(Log(level, text))

    def _enter(self, phase: Phase, now: float) -> None:
        self.phase = phase
        self._entered = now
        self._pending = None
        self.history.append((now, phase.name))
        self._log(f"phase: {phase.value}")

    def _send(self, now: float, command: int, params: tuple, label: str) -> None:
        c = SendCommand(command, params, label, 0)
        self._pending = _Pending(c, now)
        self._emit(c)

    def _finish(self, code: int, reason: str) -> None:
        if self.finished is None:
            if code not in (EXIT_OK, EXIT_INTERRUPTED) and reason != self._last_error:
                self._log(reason, "error")  # every failure is logged once, as an error
            self.finished = Finish(code, reason)
            self.stream = Stream.NONE
            self.phase = Phase.DONE
            self._emit(self.finished)

    def _why(self) -> str:
        return f" (vehicle said: {self._last_text})" if self._last_text else ""

    def _mode(self) -> str:
        if self.status is None or self.autopilot is None:
            return "unknown"
        return self.autopilot.mode_name(self.status.custom_mode)

    @property
    def active(self) -> bool:
        return self.finished is None

    @property
    def commanding(self) -> bool:
        """True while we may be in control of an armed vehicle (a failsafe must then act)."""
        return self.phase in (Phase.ARM, Phase.FLY) or (self.phase == Phase.LAND and self.stream != Stream.NONE) \
            or (self.phase == Phase.OFFBOARD and self._armed_by_us)

    # ------------------------------------------------------------------ failures
    def _fail(self, now: float, code: int, reason: str) -> None:
        """A step failed: land (or the configured action) if we may be flying the vehicle, then exit."""
        if self.finished is not None:
            return
        self._log(reason, "error")
        self._last_error = reason
        flying = self.phase in (Phase.FLY, Phase.LAND) or self._armed_by_us or (
            self.status is not None and self.status.armed and self.phase in (Phase.OFFBOARD, Phase.ARM))
        action = self.cfg.failsafe_action
        self.stream = Stream.NONE
        if not flying or action == "none" or code == EXIT_LEFT_OFFBOARD or self.autopilot is None:
            self._finish(code, reason)
            return
        self._fail_code, self._fail_reason = code, reason
        self._enter(Phase.FAILSAFE, now)
        self._send(now, *self._failsafe_command())

    def _failsafe_command(self) -> tuple[int, tuple, str]:
        action = self.cfg.failsafe_action
        if action == "hold":
            assert self.autopilot is not None
            return px4.MAV_CMD_DO_SET_MODE, _params(*self.autopilot.hold_mode_params), "failsafe: hold"
        if action == "rtl":
            return px4.MAV_CMD_NAV_RETURN_TO_LAUNCH, _NO_PARAMS, "failsafe: return to launch"
        return px4.MAV_CMD_NAV_LAND, _params(0, 0, 0, float("nan"), float("nan"), float("nan"), float("nan")), \
            "failsafe: land"

    def on_fault(self, reason: str, now: float) -> list:
        """Telemetry lost or stale, a non-finite setpoint, a controller error: failsafe."""
        if self.finished is None and self.phase != Phase.FAILSAFE:
            self._fail(now, EXIT_FAILSAFE, f"failsafe: {reason}")
        return self._drain()

    def on_interrupt(self, now: float) -> list:
        """Ctrl-C: land if we fly the vehicle (then exit 130), else exit at once."""
        if self.finished is not None:
            return self._drain()
        if not self.interrupted:
            self.interrupted = True
            self._log("interrupted: landing before exit" if self.commanding else "interrupted", "warning")
        if self.phase == Phase.FLY or (self.phase in (Phase.OFFBOARD, Phase.ARM) and self.status is not None
                                       and self.status.armed):
            self._start_land(now)
        elif self.phase == Phase.ARM:
            # the arm command may still be on its way: take it back, then leave
            self._emit(SendCommand(px4.MAV_CMD_COMPONENT_ARM_DISARM, _params(0), "disarm", 0))
            self._finish(EXIT_INTERRUPTED, "interrupted before the flight")
        elif self.phase not in (Phase.LAND, Phase.DISARM, Phase.FAILSAFE):
            self._finish(EXIT_INTERRUPTED, "interrupted before the flight")
        return self._drain()

    # ------------------------------------------------------------------ events
    def start(self, now: float) -> list:
        self._enter(Phase.WAIT_HEARTBEAT, now)
        return self._drain()

    def on_statustext(self, severity: int, text: str, now: float) -> list:
        if severity <= px4.MAV_SEVERITY_WARNING:
            self._last_text = text
        if text.startswith("PreArm:"):
            self._prearm_text = text  # ArduPilot names each failing pre-arm check so (every 30 s while disarmed)
        return self._drain()

    def on_sys_status(self, present: int, health: int, now: float) -> list:
        """SYS_STATUS: which sensors/subsystems the vehicle reports, and which of them are healthy."""
        self._sys_present, self._sys_health = int(present), int(health)
        self._status_expected.discard(MSG_SYS_STATUS)
        if self.phase == Phase.POSITION:
            self._check_ready(now)
        return self._drain()

    def on_gps(self, fix_type: int, satellites: int, now: float) -> list:
        self._gps = (int(fix_type), int(satellites))
        self._status_expected.discard(MSG_GPS_RAW_INT)
        if self.phase == Phase.POSITION:
            self._check_ready(now)
        return self._drain()

    def on_param(self, name: str, value: float, now: float) -> list:
        """PARAM_VALUE: the hover thrust, if it is the one asked for."""
        if name != self._param_name or self.finished is not None:
            return self._drain()
        self._param_name, self._param_retrying = None, False
        if self.fly_t0_s is not None or self.phase not in (Phase.POSITION, Phase.PRESTREAM):
            self._log(f"hover thrust: {name} = {value:g} came after the setpoint stream started; flying the "
                      f"configured thrust_model.hover_thrust", "warning")
            return self._drain()
        lo, hi = self.cfg.hover_range
        if lo <= value <= hi:
            self.hover_thrust = float(value)
            adapt = self.autopilot is not None and not self.autopilot.hover_thrust_learned
            self._log(f"hover thrust from the vehicle: {name} = {value:.4g}"
                      + ("; estimated online from there (the vehicle does not learn it while we command thrust)"
                         if adapt else ""))
            self._emit(UseHoverThrust(float(value), name, adapt))
        else:
            self._log(f"hover thrust: the vehicle's {name} = {value:g} is outside [{lo:g}, {hi:g}]; flying the "
                      f"configured thrust_model.hover_thrust", "warning")
        return self._drain()

    def on_landed_state(self, state: int, now: float) -> list:
        self.landed_state = int(state)
        if self.phase == Phase.LAND and self.stream == Stream.NONE and state == px4.MAV_LANDED_STATE_ON_GROUND:
            self._landed(now)
        return self._drain()

    def on_heartbeat(self, hb: VehicleStatus, now: float) -> list:
        self.status = hb
        self._hb_since_arm = True
        if self.finished is not None:
            return self._drain()
        if self.phase == Phase.WAIT_HEARTBEAT:
            self._enter(Phase.PRECHECK, now)
        if self.phase == Phase.PRECHECK:
            self._precheck(now)
            return self._drain()
        ap = self.autopilot
        assert ap is not None
        offboard = ap.is_offboard(hb.custom_mode)
        # OFFBOARD expectation
        e = self._offboard
        if e.active:
            if offboard:
                e.seen, e.misses = True, 0
            else:
                if e.contradicted():
                    what = "left OFFBOARD" if e.seen or e.ticks > 0 else "did not enter OFFBOARD though it accepted the command"
                    self._left(now, f"vehicle {what}: now in {self._mode()} (pilot takeover or vehicle failsafe)")
                    return self._drain()
        elif self.phase == Phase.OFFBOARD and offboard:
            self._offboard_ok(now)
        # armed expectation
        a = self._armed
        if a.active:
            if hb.armed:
                a.seen, a.misses = True, 0
            else:
                if a.contradicted() and self.landed_state == px4.MAV_LANDED_STATE_ON_GROUND:
                    # PX4 disarms by itself a few seconds after it detects a landing (COM_DISARM_LAND)
                    self._log("vehicle disarmed itself on the ground (auto-disarm after landing)", "warning")
                    self._offboard.active = a.active = False
                    self.stream = Stream.NONE
                    self._finish_flight()
                    return self._drain()
                if a.seen or a.ticks > 0 or a.misses >= 2:
                    self._left(now, f"vehicle disarmed while commanded (mode {self._mode()})")
                    return self._drain()
        elif self.phase == Phase.ARM and hb.armed:
            self._armed_ok(now)
        if self.phase == Phase.LAND and not hb.armed:
            self._landed(now)
        elif self.phase == Phase.DISARM and not hb.armed:
            self._finish_flight()
        return self._drain()

    def on_ack(self, command: int, result: int, now: float) -> list:
        p = self._pending
        if self.finished is not None or p is None or p.cmd.command != command:
            return self._drain()
        p.acked = result
        label = p.cmd.label
        if result == px4.MAV_RESULT_IN_PROGRESS:
            return self._drain()
        if result == px4.MAV_RESULT_TEMPORARILY_REJECTED:
            self._log(f"{label}: temporarily rejected{self._why()}; retrying", "warning")
            p.sent_at = now  # retried by on_timer after ack_timeout_s, within the phase timeout
            return self._drain()
        accepted = result == px4.MAV_RESULT_ACCEPTED
        self._pending = None
        ph = self.phase
        if ph == Phase.REQUEST_RATES:
            if accepted and int(p.cmd.params[0]) in _STATUS_NAMES:
                self._status_expected.add(int(p.cmd.params[0]))  # readiness waits for its first sample
            if not accepted:
                self._log(f"{label}: refused (result {result}); continuing, the rate check will tell", "warning")
            self._next_rate(now)
        elif ph == Phase.OFFBOARD:
            if accepted:
                self._offboard_ok(now)
            else:
                self._fail(now, EXIT_FAILED, f"vehicle refused OFFBOARD (result {result}){self._why()}")
        elif ph == Phase.ARM:
            if accepted:
                self._armed_ok(now)
            else:
                self._fail(now, EXIT_FAILED, f"vehicle refused to arm (result {result}){self._why()}")
        elif ph == Phase.LAND:
            if accepted:
                self._land_accepted(now)
            else:
                self._fail(now, EXIT_FAILED, f"vehicle refused to land (result {result}){self._why()}")
        elif ph == Phase.DISARM:
            if accepted:
                self._finish_flight()
            else:
                self._finish(EXIT_FAILED, f"landed but the vehicle refused to disarm (result {result}){self._why()}")
        elif ph == Phase.FAILSAFE:
            word = "accepted" if accepted else f"refused (result {result})"
            self._finish(self._fail_code, f"{self._fail_reason}; {label} {word}")
        return self._drain()

    def on_touchdown(self, scenario_t_s: float, now: float) -> list:
        """The land detector says the vehicle landed under our setpoints (the scenario asked for the ground):
        the scenario ends here; land and disarm as at its end, streaming idle setpoints (zero thrust, level)
        instead of the controller's until the vehicle takes over."""
        if self.finished is None and self.phase == Phase.FLY:
            self.touchdown_s = scenario_t_s
            self._log(f"land detector: landed at scenario time {scenario_t_s:.3f} s; ending the scenario")
            self._start_land(now)
            if self.stream != Stream.NONE:
                self.stream = Stream.IDLE
        return self._drain()

    def on_ground_contact(self, scenario_t_s: float, height_m: float, now: float) -> list:
        """The vehicle reports ON_GROUND after liftoff, before the final descent, while our estimate puts it
        ``height_m`` above where it armed: the height estimate is off by about that much, and the controller
        would push a grounded vehicle across the ground (tilt at its limit) on it. The scenario ends here: the
        vehicle's LAND (it is down already), idle setpoints until it takes over, then disarm; exit 3 (the
        scenario was cut short), not 0."""
        if self.finished is None and self.phase == Phase.FLY:
            self.ground_contact_s = scenario_t_s
            self._log(f"ground contact in flight at scenario time {scenario_t_s:.3f} s: the vehicle reports it is "
                      f"on the ground, {height_m:.2f} m up by our height estimate; ending the scenario", "warning")
            self._start_land(now)
            if self.stream != Stream.NONE:
                self.stream = Stream.IDLE
        return self._drain()

    def on_tick(self, t_s: float, now: float, vehicle_rate_hz: float | None = None, settled: bool = True,
                settle_detail: str = "") -> Stream:
        """A new state sample at vehicle time ``t_s``: what to answer it with (its actions: :meth:`take`).

        ``settled``: the vehicle has settled over the last waypoint (:mod:`.handover`; ``settle_detail`` says how
        it was judged): from ``land_at_s`` on, the handover waits for it, ``settle_timeout_s`` at most.

        ``vehicle_rate_hz``: the rate the vehicle's own stamps say its samples are taken at (received ones, in
        order or not: :meth:`.telemetry.TelemetryAssembler.stream_rate_hz`), checked against the controller's
        rate at the end of PRESTREAM; without it, the rate of the samples answered is checked."""
        if self.finished is not None:
            return Stream.NONE
        self._offboard.ticks += 1
        self._armed.ticks += 1
        self._precheck_position = True  # a complete, finite state sample: the position is valid
        if self.phase is _POSITION:
            self._check_ready(now)
        ph = self.phase
        if ph is _PRESTREAM:
            if self._prestream_first is None:
                self._prestream_first = t_s
            self._prestream_count += 1
            span = t_s - self._prestream_first
            if span >= self.cfg.prestream_s and self._param_name is not None \
                    and span < self.cfg.prestream_s + self.cfg.param_wait_s:
                pass  # the hover thrust may still come (it must be known before the controller's first step)
            elif span >= self.cfg.prestream_s:
                if self._param_name is not None:
                    self._log(f"hover thrust: no PARAM_VALUE {self._param_name} within {span:.1f} s of vehicle time; "
                              f"flying the configured thrust_model.hover_thrust", "warning")
                    self._param_name = None
                rate = (self._prestream_count - 1) / span
                want = self.selected_rate_hz or self.cfg.control_rate_hz
                vrate = rate if vehicle_rate_hz is None else vehicle_rate_hz
                tol = self.cfg.control_rate_tolerance
                if rate <= self.cfg.prestream_min_rate_hz:
                    self._fail(now, EXIT_FAILED, f"setpoint stream only {rate:.2f} Hz (telemetry too slow); "
                                                 f"OFFBOARD needs more than {self.cfg.prestream_min_rate_hz:g} Hz")
                elif want and self.cfg.select_rate and self.selected_rate_hz is None \
                        and self.cfg.rate_min_hz <= vrate < (1.0 - tol) * want:
                    # the highest rate up to the configured one that the stream supports; the controller is rebuilt
                    # at that step (not stepped yet: PRESTREAM streams idle setpoints), and PRESTREAM starts again
                    self.selected_rate_hz = vrate
                    self._log(f"the vehicle's state samples come at {vrate:.1f} Hz (vehicle time), below the "
                              f"configured {want:g} Hz: the controller steps at {vrate:.1f} Hz")
                    self._emit(SelectRate(vrate))
                    self._prestream_first, self._prestream_count = None, 0
                elif want and abs(vrate - want) > tol * want:
                    self._fail(now, EXIT_FAILED, f"the vehicle's state samples come at {vrate:.1f} Hz (vehicle time), "
                                                 f"the controller steps at {want:g} Hz: fly with --rate "
                                                 f"{max(1, round(vrate)):d} (or raise the vehicle's stream rates)")
                else:
                    self._to_offboard(span, rate, now)
        elif ph is _FLY:
            if self.fly_t0_s is None:
                self.fly_t0_s = t_s
                self._log(f"scenario starts at vehicle time {t_s:.3f} s")
            elif t_s - self.fly_t0_s >= self.cfg.duration_s:
                self._log(f"scenario complete at vehicle time {t_s:.3f} s")
                self._start_land(now)
            elif self.cfg.land_at_s is not None and t_s - self.fly_t0_s >= self.cfg.land_at_s:
                waited = t_s - self.fly_t0_s - self.cfg.land_at_s
                timed_out = waited >= self.cfg.settle_timeout_s
                if settled or timed_out:
                    self.handover_s = t_s - self.fly_t0_s
                    if self.cfg.settle_timeout_s > 0:
                        self._log(f"{waited:.3f} s after the start of the final descent, {settle_detail}" if settled
                                  else f"not settled {waited:.3f} s after the start of the final descent "
                                       f"({settle_detail}); handing over anyway", "info" if settled else "warning")
                    self._log(f"final descent at scenario time {self.handover_s:.3f} s: handing over to the "
                              f"vehicle's LAND")
                    self._start_land(now)
        return self.stream

    def _to_offboard(self, span: float, rate: float, now: float) -> None:
        self._log(f"streamed setpoints for {span:.2f} s of vehicle time at {rate:.1f} Hz")
        self._enter(Phase.OFFBOARD, now)
        assert self.autopilot is not None
        self._send(now, px4.MAV_CMD_DO_SET_MODE, _params(*self.autopilot.offboard_mode_params), "set mode OFFBOARD")

    def take(self) -> list:
        """Actions produced by :meth:`on_tick` (which returns the stream instead)."""
        return self._drain()

    def on_timer(self, now: float) -> list:
        """Wall-clock housekeeping: command retries and phase timeouts."""
        if self.finished is not None or self._entered is None:
            return self._drain()
        p = self._pending
        cfg = self.cfg
        if p is not None and now - p.sent_at >= cfg.ack_timeout_s and p.acked in (None, px4.MAV_RESULT_TEMPORARILY_REJECTED):
            if p.acked is None and p.attempts > cfg.command_retries:
                if self.phase == Phase.REQUEST_RATES:
                    # as a refusal: a lossy link can lose a request and all its retries (or their ACKs); the
                    # stream-rate check at the end of PRESTREAM tells whether the telemetry came
                    self._log(f"{p.cmd.label}: no COMMAND_ACK after {p.attempts} attempts; continuing, the rate "
                              f"check will tell", "warning")
                    self._pending = None
                    self._next_rate(now)
                    return self._drain()
                self._timeout(now, f"{p.cmd.label}: no COMMAND_ACK after {p.attempts} attempts")
                return self._drain()
            c = SendCommand(p.cmd.command, p.cmd.params, p.cmd.label, p.attempts)
            p.attempts += 1
            p.sent_at = now
            self._emit(c)
        if self.phase == Phase.POSITION:
            self._ready_housekeeping(now)
            if self.finished is not None or self.phase != Phase.POSITION:
                return self._drain()
        limit = self._phase_timeout()
        if limit is not None and now - self._entered >= limit:
            self._timeout(now, f"{self.phase.value}: timed out after {limit:g} s{self._timeout_detail()}{self._why()}")
        return self._drain()

    # ------------------------------------------------------------------ phases
    def _phase_timeout(self) -> float | None:
        c = self.cfg
        return {
            Phase.WAIT_HEARTBEAT: c.heartbeat_timeout_s,
            Phase.PRECHECK: c.precheck_timeout_s,
            Phase.POSITION: c.precheck_timeout_s if c.ready_timeout_s is None else c.ready_timeout_s,
            Phase.REQUEST_RATES: c.rates_timeout_s,
            Phase.PRESTREAM: c.prestream_timeout_s,
            Phase.OFFBOARD: c.offboard_timeout_s,
            Phase.ARM: c.arm_timeout_s,
            Phase.FLY: c.duration_s + c.fly_margin_s,
            Phase.LAND: c.land_timeout_s,
            Phase.DISARM: c.disarm_timeout_s,
            Phase.FAILSAFE: c.failsafe_command_timeout_s,
        }.get(self.phase)

    def _timeout_detail(self) -> str:
        if self.phase == Phase.WAIT_HEARTBEAT:
            return ": no HEARTBEAT from the vehicle (wrong URL or port, not running, or a signing key mismatch?)"
        if self.phase == Phase.POSITION:
            missing = self._not_ready()
            if missing == ["no attitude and position telemetry"]:
                return ": no attitude and position telemetry from the vehicle (position not valid?)"
            return ": " + "; ".join(missing)
        if self.phase == Phase.PRESTREAM:
            return f": telemetry advanced only {self._prestream_count} samples"
        if self.phase == Phase.LAND:
            return f" (landed state {self.landed_state})"
        return ""

    def _timeout(self, now: float, reason: str) -> None:
        if self.phase == Phase.FAILSAFE:
            what = self._pending.cmd.label if self._pending is not None else "the failsafe command"
            self._finish(self._fail_code, f"{self._fail_reason}; no answer to {what} "
                                          f"within {self.cfg.failsafe_command_timeout_s:g} s")
        elif self.phase == Phase.DISARM:
            self._finish(EXIT_FAILED, f"landed but not disarmed: {reason}")
        elif self.phase == Phase.LAND and self.stream == Stream.NONE:
            self._finish(EXIT_FAILED, reason)  # the vehicle is landing on its own; nothing more to do
        else:
            self._fail(now, EXIT_FAILED, reason)

    def _precheck(self, now: float) -> None:
        hb = self.status
        if hb is None:
            return
        ap = autopilot_of(hb.autopilot)
        if ap is None:
            self._fail(now, EXIT_FAILED, f"pre-check: autopilot type {hb.autopilot} is not supported (PX4 or ArduPilot)")
            return
        self.autopilot = ap
        if hb.mav_type not in self.cfg.allowed_types:
            allowed = ", ".join(MULTIROTOR_TYPES.get(t, str(t)) for t in self.cfg.allowed_types)
            self._fail(now, EXIT_FAILED, f"pre-check: vehicle type {MULTIROTOR_TYPES.get(hb.mav_type, hb.mav_type)} "
                                         f"is not one this controller flies ({allowed})")
            return
        if hb.armed and not self.cfg.allow_takeover:
            self._fail(now, EXIT_FAILED, f"pre-check: vehicle is already armed in mode {self._mode()}; refusing to "
                                         f"take over a flying vehicle (allow it with --takeover)")
            return
        self._log(f"pre-checks passed: {ap.name} {MULTIROTOR_TYPES.get(hb.mav_type)}, mode {self._mode()}, "
                  f"{'armed' if hb.armed else 'disarmed'}")
        self._enter(Phase.REQUEST_RATES, now)
        self._rate_index = 0
        self._next_rate(now)

    def _next_rate(self, now: float) -> None:
        reqs = self.cfg.rate_requests
        if self._rate_index < len(reqs):
            msgid, interval_us = reqs[self._rate_index]
            self._rate_index += 1
            self._entered = now  # timeouts.rates_s runs per request (each may need its retries on a lossy link)
            self._send(now, px4.MAV_CMD_SET_MESSAGE_INTERVAL, _params(msgid, interval_us),
                       f"set interval of message {msgid} to {interval_us:g} us")
            return
        self._enter(Phase.POSITION, now)
        self._progress_at = now
        name = self.cfg.hover_param
        if name == "auto" and self.autopilot is not None:
            name = self.autopilot.hover_thrust_param
        if name and self.hover_thrust is None:
            self._param_name, self._param_attempts, self._param_sent_at = name, 1, now
            self._param_retrying = True
            self._emit(RequestParam(name, 0))
        self._check_ready(now)

    # ------------------------------------------------------------------ readiness
    def _not_ready(self) -> list[str]:
        """What the vehicle still lacks before it may be armed (empty: ready)."""
        out = []
        if not self._precheck_position:
            out.append("no attitude and position telemetry")
        for msgid in sorted(self._status_expected):
            out.append(f"no {_STATUS_NAMES[msgid]} yet")
        gps, need = self._gps, self.cfg.ready_gps_fix_min
        if gps is not None and need and gps[0] < need:
            out.append(f"GPS fix type {gps[0]} (needs {need}: 3D), {gps[1]} satellites")
        present, health = self._sys_present, self._sys_health
        if present & MAV_SYS_STATUS_AHRS and not health & MAV_SYS_STATUS_AHRS:
            out.append("attitude/position estimate (EKF) not healthy (SYS_STATUS)")
        if present & MAV_SYS_STATUS_PREARM_CHECK and not health & MAV_SYS_STATUS_PREARM_CHECK:
            out.append("pre-arm checks failing" + (f" (vehicle said: {self._prearm_text})" if self._prearm_text else
                                                  " (SYS_STATUS)"))
        return out

    def _check_ready(self, now: float) -> None:
        if self.phase == Phase.POSITION and not self._not_ready():
            waited = now - (self._entered or now)
            if waited >= self.cfg.ready_progress_s:
                self._log(f"vehicle ready after {waited:.1f} s")
            self._position_ok(now)

    def _ready_housekeeping(self, now: float) -> None:
        """POSITION, on the wall clock: PARAM_REQUEST_READ retries, progress while waiting."""
        cfg = self.cfg
        if self._param_retrying and self._param_name is not None and now - self._param_sent_at >= cfg.ack_timeout_s:
            if self._param_attempts >= cfg.param_attempts:
                self._param_retrying = False  # no more requests; PRESTREAM decides on vehicle time
            else:
                self._emit(RequestParam(self._param_name, self._param_attempts))
                self._param_attempts += 1
                self._param_sent_at = now
        if now - self._progress_at >= cfg.ready_progress_s:
            self._progress_at = now
            limit = self._phase_timeout()
            self._log(f"waiting for the vehicle to be ready ({now - (self._entered or now):.0f} s of {limit:g} s): "
                      + "; ".join(self._not_ready()))

    def _position_ok(self, now: float) -> None:
        self._log("position valid")
        if self.cfg.dry_run:
            self._finish(EXIT_OK, "dry run: checks passed, not arming")
            return
        self._enter(Phase.PRESTREAM, now)
        self.stream = Stream.IDLE
        self._prestream_first = None
        self._prestream_count = 0

    def _offboard_ok(self, now: float) -> None:
        self._offboard.activate()
        if self.status is not None and self.autopilot is not None and self.autopilot.is_offboard(self.status.custom_mode):
            self._offboard.seen = True
        self._log("vehicle in OFFBOARD")
        if self.status is not None and self.status.armed:
            self._log("vehicle already armed (takeover)", "warning")
            self._armed.activate()
            self._armed.seen = True
            self._enter(Phase.FLY, now)
            self.stream = Stream.CONTROL
            return
        self._enter(Phase.ARM, now)
        self._send(now, px4.MAV_CMD_COMPONENT_ARM_DISARM, _params(1), "arm")

    def _armed_ok(self, now: float) -> None:
        self._armed.activate()
        self._armed_by_us = True
        self._hb_since_arm = False
        if self.status is not None and self.status.armed:
            self._armed.seen = True
        self._log("vehicle armed")
        self._enter(Phase.FLY, now)
        self.stream = Stream.CONTROL

    def _start_land(self, now: float) -> None:
        flying = self._armed.active
        self._enter(Phase.LAND, now)
        # keep streaming the controller's setpoint (holding the last reference) until the vehicle takes over;
        # from here on, leaving OFFBOARD (for AUTO.LAND) and disarming (landed) are what we asked for
        self.stream = Stream.CONTROL if flying else Stream.NONE
        self._offboard.active = self._armed.active = False
        self._send(now, px4.MAV_CMD_NAV_LAND,
                   _params(0, 0, 0, float("nan"), float("nan"), float("nan"), float("nan")), "land")

    def _land_accepted(self, now: float) -> None:
        self.stream = Stream.NONE
        self._offboard.active = False
        self._armed.active = False
        self._log("vehicle landing on its own; setpoints stopped")
        self._entered = now
        if self._disarmed():
            self._landed(now)
        # a landed state from before this point may be stale: wait for a fresh one or the disarm

    def _disarmed(self) -> bool:
        """The vehicle says it is disarmed, in a heartbeat sent after it was armed (not a stale one)."""
        return self._hb_since_arm and self.status is not None and not self.status.armed

    def _landed(self, now: float) -> None:
        if self._disarmed():
            self._log("landed and disarmed")
            self._finish_flight()
            return
        self._log("landed")
        self._enter(Phase.DISARM, now)
        self._send(now, px4.MAV_CMD_COMPONENT_ARM_DISARM, _params(0), "disarm")

    def _finish_flight(self) -> None:
        if self.interrupted:
            self._finish(EXIT_INTERRUPTED, "interrupted: landed and disarmed")
        elif self.ground_contact_s is not None:
            self._finish(EXIT_FAILSAFE, f"ground contact in flight at scenario time {self.ground_contact_s:.3f} s "
                                        "(the height estimate was off): landed and disarmed")
        else:
            self._finish(EXIT_OK, "flight complete: landed and disarmed")

    def _left(self, now: float, reason: str) -> None:
        self._offboard.active = self._armed.active = False
        self.stream = Stream.NONE
        self._fail(now, EXIT_LEFT_OFFBOARD, reason)
