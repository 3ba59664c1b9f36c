"""The PX4-like state machine of the bundled vehicle: modes, arming, offboard setpoints, failsafes.

Pure (no sockets, no clocks): the server feeds it decoded commands and setpoints stamped with simulated
time (integer microseconds) and calls :meth:`Autopilot.update` every 1 ms physics step; it returns rotor
speed commands. Everything it wants to say goes to :attr:`Autopilot.events` as (severity, text)
(the server sends them as STATUSTEXT).

Modes (PX4 main/sub, :mod:`quadfo_mav.mavlink.px4`):

- ``AUTO.LOITER`` (boot mode, "Hold") and ``POSCTL`` (no RC: a position hold): hold the position where the
  mode was entered; on the ground they keep the rotors at idle.
- ``ALTCTL``: hold altitude, zero horizontal velocity.
- ``AUTO.TAKEOFF``: climb at ``MPC_TKO_SPEED`` to the takeoff altitude above the current point, then Hold.
- ``AUTO.LAND``: descend at ``MPC_LAND_SPEED``; touchdown → idle, auto-disarm after ``COM_DISARM_LAND``.
- ``AUTO.RTL``: climb to ``RTL_RETURN_ALT`` (if lower), fly home, land.
- ``OFFBOARD``: follow the latest setpoint (below). Refused (TEMPORARILY_REJECTED) without a live stream.
- ``MANUAL``/``STABILIZED``/``ACRO``/``AUTO.MISSION``: refused (no RC, no mission).

Offboard setpoints. A setpoint is *live* if it is valid and commands thrust: SET_ATTITUDE_TARGET without the
ignore-thrust bit (64), SET_POSITION_TARGET_LOCAL_NED with any of position/velocity/acceleration used,
SET_ACTUATOR_CONTROL_TARGET group 0. The stream is live while the last live setpoint is at most
``COM_OF_LOSS_T`` old (and, to enter OFFBOARD, has lasted ``QF_OFB_MIN_T``). In OFFBOARD, a stream that
stops being live triggers the ``COM_OBL_RC_ACT`` action (default Land) at the first physics step past the
timeout, with a STATUSTEXT; the vehicle never keeps flying on a stale setpoint. Setpoints with non-finite
used fields, bad quaternions, unknown frames or groups are rejected (counted by the caller), never applied.
A thrust-ignoring attitude setpoint updates the attitude but keeps the previous thrust and does not refresh
the stream. An actuator (torque) setpoint is flown for ``QF_ACT_STALE_T`` (20 ms) only: older, and until a new
one comes or the loss failsafe acts, the vehicle holds a level attitude (yaw where it was) at that
setpoint's thrust (at least ``MPC_THR_MIN``), since torques held open loop tumble it well before
``COM_OF_LOSS_T``.

Thrust models: SET_ATTITUDE_TARGET thrust u (0..1) → ``u m g / MPC_THR_HOVER`` newtons; actuator controls
use the full scales of :mod:`quadfo_mav.mavlink.actuator_scaling`.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Optional

from quadfo_mav import frames
from quadfo_mav.mavlink import px4
from quadfo_mav.mavlink.actuator_scaling import actuator_full_scale, actuator_to_wrench, thrust_from_normalized
from quadfo_mav.model import VehicleParams
from quadfo_mav.state import VehicleState

from . import params as P
from .flight_control import FlightControl, Limits

ACCEPTED = px4.MAV_RESULT_ACCEPTED
TEMP_REJECTED = px4.MAV_RESULT_TEMPORARILY_REJECTED
DENIED = px4.MAV_RESULT_DENIED
UNSUPPORTED = px4.MAV_RESULT_UNSUPPORTED
FAILED = px4.MAV_RESULT_FAILED

SEV_EMERG = px4.MAV_SEVERITY_EMERGENCY
SEV_CRIT = px4.MAV_SEVERITY_CRITICAL
SEV_WARN = px4.MAV_SEVERITY_WARNING
SEV_INFO = px4.MAV_SEVERITY_INFO
SEV_NOTICE = px4.MAV_SEVERITY_NOTICE

HOLD = (px4.MAIN_AUTO, px4.SUB_AUTO_LOITER)
TAKEOFF = (px4.MAIN_AUTO, px4.SUB_AUTO_TAKEOFF)
LAND = (px4.MAIN_AUTO, px4.SUB_AUTO_LAND)
RTL = (px4.MAIN_AUTO, px4.SUB_AUTO_RTL)
POSCTL = (px4.MAIN_POSCTL, 0)
ALTCTL = (px4.MAIN_ALTCTL, 0)
OFFBOARD = (px4.MAIN_OFFBOARD, 0)
STABILIZED = (px4.MAIN_STABILIZED, 0)  # used only as the "Manual" failsafe action (level, hover thrust)
SUPPORTED_MODES = {HOLD, TAKEOFF, LAND, RTL, POSCTL, ALTCTL, OFFBOARD}
KNOWN_MAIN = {1, 2, 3, 4, 5, 6, 7, 8}

IDLE_THRUST_FRAC = 0.05  # rotors at idle when armed on the ground
POS_DIV = 10  # position loop every 10 physics steps (100 Hz)
ATT_DIV = 2  # attitude/rate loop every 2 physics steps (500 Hz)


@dataclass
class Setpoint:
    kind: str  # 'attitude' | 'rates' | 'position' | 'actuator'
    t_us: int
    thrust_n: float = 0.0
    euler_nwu: tuple = (0.0, 0.0, 0.0)
    rates_flu: tuple = (0.0, 0.0, 0.0)
    rate_ff: tuple = (0.0, 0.0, 0.0)
    pos_nwu: Optional[tuple] = None  # entries may be None (axis not used)
    vel_nwu: Optional[tuple] = None
    acc_nwu: Optional[tuple] = None
    yaw: Optional[float] = None
    yaw_rate: Optional[float] = None
    omega: tuple = (0.0, 0.0, 0.0, 0.0)
    controls: tuple = (0.0, 0.0, 0.0, 0.0)
    type_mask: int = 0


@dataclass
class Status:
    events: list = field(default_factory=list)


class Autopilot:
    def __init__(self, params: P.ParamTable, vehicle: VehicleParams) -> None:
        self.params = params
        self.vehicle = vehicle
        self.fc = FlightControl(vehicle, pos_dt_s=POS_DIV * 1e-3, att_dt_s=ATT_DIV * 1e-3)
        self._act_scale = actuator_full_scale(vehicle)  # group-0 full scale, bound once per vehicle
        self.counters: Counter = Counter()
        self.events: list[tuple[int, str]] = []
        self.mode: tuple[int, int] = HOLD
        self.armed = False
        self.failsafe: Optional[str] = None
        self.t_us = 0
        self.state: Optional[VehicleState] = None
        self._get_state = lambda: self.state
        self.on_ground = True
        self.ever_airborne = False
        self.armed_at_us = 0
        self.ground_since_us: Optional[int] = 0
        self.terminated = False
        # offboard stream
        self.sp: Optional[Setpoint] = None
        self.last_live_us: Optional[int] = None
        self.stream_start_us: Optional[int] = None
        self.last_thrust_n: Optional[float] = None
        # mode targets (NWU)
        self.hold_pos: tuple = (0.0, 0.0, 0.0)
        self.hold_yaw = 0.0
        self.takeoff_alt = 0.0
        self.rtl_phase = 0
        # control outputs held between loop ticks
        self._thrust_n = 0.0
        self._euler_sp = (0.0, 0.0, 0.0)
        self._omega = (0.0, 0.0, 0.0, 0.0)
        self.pos_target: Optional[tuple] = None  # (pos, vel, acc, yaw, type_mask) for POSITION_TARGET_LOCAL_NED
        self._apply_limits()
        self._loss_us = params["COM_OF_LOSS_T"] * 1e6 + 1e-6
        self._act_stale_us = params["QF_ACT_STALE_T"] * 1e6 + 1e-6
        self._stale_sp: Optional[Setpoint] = None  # the actuator setpoint whose stale hold is flying
        self._stale_hold = (0.0, 0.0)  # (thrust N, yaw NWU) of that hold
        self._stale_said_us: Optional[int] = None
        params.on_change(self._on_param)

    # ================================================================== parameters
    def _apply_limits(self) -> None:
        g = self.params
        self.fc.limits = Limits(
            tilt_max_rad=math.radians(g["MPC_TILTMAX_AIR"]),
            thrust_min_frac=g["MPC_THR_MIN"],
            thrust_max_frac=g["MPC_THR_MAX"],
            vel_xy_max=g["MPC_XY_VEL_MAX"],
            vel_up_max=g["MPC_Z_VEL_MAX_UP"],
            vel_dn_max=g["MPC_Z_VEL_MAX_DN"],
            rate_max=(math.radians(g["MC_ROLLRATE_MAX"]), math.radians(g["MC_PITCHRATE_MAX"]),
                      math.radians(g["MC_YAWRATE_MAX"])),
        )

    def _on_param(self, name: str, value: float) -> None:
        if name.startswith(("MPC_", "MC_")):
            self._apply_limits()
        if name == "COM_OF_LOSS_T":
            self._loss_us = value * 1e6 + 1e-6
        if name == "QF_ACT_STALE_T":
            self._act_stale_us = value * 1e6 + 1e-6

    def set_vehicle(self, vehicle: VehicleParams) -> None:
        """The true vehicle changed (QF_* params): the vehicle-side controller follows it."""
        self.vehicle = vehicle
        self._act_scale = actuator_full_scale(vehicle)
        self.fc.set_vehicle(vehicle)
        if self.sp is not None and self.sp.kind == "actuator":
            self.sp.omega = self._actuator_omega(self.sp.controls)

    def say(self, sev: int, text: str) -> None:
        # whole (the server sends a text longer than one STATUSTEXT as MAVLink 2 chunks); capped for sanity
        self.events.append((sev, text[:500]))

    # ================================================================== status for telemetry
    @property
    def custom_mode(self) -> int:
        return px4.custom_mode(*self.mode)

    @property
    def base_mode(self) -> int:
        return px4.base_mode(self.mode[0], self.mode[1], self.armed)

    @property
    def mode_name(self) -> str:
        return px4.mode_name(*self.mode)

    @property
    def system_status(self) -> int:
        if self.terminated:
            return px4.MAV_STATE_EMERGENCY
        if self.failsafe and self.armed:
            return px4.MAV_STATE_CRITICAL
        return px4.MAV_STATE_ACTIVE if self.armed else px4.MAV_STATE_STANDBY

    @property
    def landed_state(self) -> int:
        if self.on_ground:
            if self.armed and self.mode == TAKEOFF:
                return px4.MAV_LANDED_STATE_TAKEOFF
            return px4.MAV_LANDED_STATE_ON_GROUND
        if self.mode == TAKEOFF:
            return px4.MAV_LANDED_STATE_TAKEOFF
        if self.mode == LAND:
            return px4.MAV_LANDED_STATE_LANDING
        return px4.MAV_LANDED_STATE_IN_AIR

    def stream_live(self, t_us: Optional[int] = None) -> bool:
        t = self.t_us if t_us is None else t_us
        if self.last_live_us is None:
            return False
        return t - self.last_live_us <= self._loss_us

    def attitude_target(self) -> tuple:
        """(euler NWU, body rates FLU, thrust N) currently tracked (ATTITUDE_TARGET)."""
        return self.fc.euler_sp, self.fc.rates_sp, self._thrust_n

    # ================================================================== modes
    def set_mode(self, main: int, sub: int, *, reason: str = "") -> int:
        m = (int(main), int(sub))
        if m[0] == px4.MAIN_AUTO and m[1] == 0:
            m = HOLD
        if m[0] == px4.MAIN_POSCTL:
            m = POSCTL
        if m[0] not in KNOWN_MAIN:
            return DENIED
        if m not in SUPPORTED_MODES:
            name = px4.mode_name(*m)
            if m[0] in (px4.MAIN_MANUAL, px4.MAIN_STABILIZED, px4.MAIN_ACRO, px4.MAIN_RATTITUDE):
                self.say(SEV_CRIT, f"Switching to {name} denied: no RC input")
                return TEMP_REJECTED
            if m == (px4.MAIN_AUTO, px4.SUB_AUTO_MISSION):
                self.say(SEV_CRIT, "Switching to AUTO.MISSION denied: no mission")
                return TEMP_REJECTED
            if "UNKNOWN" in name:
                return DENIED
            self.say(SEV_CRIT, f"Switching to {name} is not supported")
            return TEMP_REJECTED
        if m == OFFBOARD:
            if not self.stream_live():
                self.say(SEV_CRIT, "Switching to Offboard denied: no setpoint stream")
                return TEMP_REJECTED
            start = self.t_us if self.stream_start_us is None else self.stream_start_us
            if self.t_us - start < self.params["QF_OFB_MIN_T"] * 1e6:
                self.say(SEV_CRIT, "Switching to Offboard denied: stream too short")
                return TEMP_REJECTED
        if m == self.mode:
            return ACCEPTED
        self._enter(m)
        self.failsafe = None
        return ACCEPTED

    def _enter(self, m: tuple) -> None:
        prev = self.mode
        self.mode = m
        self.fc.reset()
        s = self._get_state()
        pos = s.pos_nwu_m if s else (0.0, 0.0, 0.0)
        yaw = s.euler_rad[2] if s else 0.0
        self.hold_pos = pos
        self.hold_yaw = yaw
        if m == TAKEOFF:
            alt = self.takeoff_alt if self.takeoff_alt > 0 else self.params["MIS_TAKEOFF_ALT"]
            self.takeoff_alt = 0.0
            self.hold_pos = (pos[0], pos[1], alt)
        if m == RTL:
            self.rtl_phase = 0
        if prev == OFFBOARD or m == OFFBOARD:
            self.counters["offboard_transitions"] += 1
        self.say(SEV_INFO, f"Mode: {px4.mode_name(*m)}")

    # ================================================================== arming
    def arm(self, force: bool = False) -> int:
        if self.armed:
            return ACCEPTED
        if not force:
            reason = self._prearm_failure()
            if reason:
                self.say(SEV_CRIT, reason)
                return TEMP_REJECTED
        self.armed = True
        self.terminated = False
        self.failsafe = None
        self.armed_at_us = self.t_us
        self.ever_airborne = not self.on_ground
        self.say(SEV_INFO, "Armed by external command" + (" (forced)" if force else ""))
        return ACCEPTED

    def _prearm_failure(self) -> str:
        g = self.params
        if g["QF_SIM_ARM_FAIL"]:
            return "Preflight Fail: simulated sensor failure"
        if self.battery_remaining() < g["BAT_CRIT_THR"]:
            return "Preflight Fail: battery critically low"
        if self.mode in (LAND, RTL):
            return f"Arming denied: not allowed in {self.mode_name}"
        if self.mode == OFFBOARD and not self.stream_live():
            return "Arming denied: no offboard setpoint stream"
        if not self.on_ground:
            return "Arming denied: vehicle not landed"
        s = self._get_state()
        if s is not None and max(abs(s.euler_rad[0]), abs(s.euler_rad[1])) > math.radians(30):
            return "Arming denied: vehicle not level"
        return ""

    def disarm(self, force: bool = False, reason: str = "Disarmed by external command") -> int:
        if not self.armed:
            return ACCEPTED
        if not force and not self.on_ground:
            self.say(SEV_CRIT, "Disarming denied: not landed")
            return TEMP_REJECTED
        self._disarm(reason)
        return ACCEPTED

    def _disarm(self, reason: str) -> None:
        self.armed = False
        self.failsafe = None
        if self.mode in (LAND, RTL, TAKEOFF, STABILIZED):
            self.mode = HOLD  # so that the next arm + takeoff works, as in PX4
            self.fc.reset()
        self._omega = (0.0, 0.0, 0.0, 0.0)
        self.say(SEV_INFO, reason)

    battery_remaining = staticmethod(lambda: 1.0)  # replaced by the server with the vehicle's

    # ================================================================== commands
    def command(self, cmd: int, p: tuple) -> int:
        """A COMMAND_LONG/COMMAND_INT for the autopilot (not the telemetry ones). Returns MAV_RESULT."""
        c = px4
        if cmd == c.MAV_CMD_COMPONENT_ARM_DISARM:
            if not (p[0] in (0.0, 1.0)):
                return DENIED
            force = p[1] == c.ARM_FORCE_MAGIC
            return self.arm(force) if p[0] == 1.0 else self.disarm(force)
        if cmd == c.MAV_CMD_DO_SET_MODE:
            if not all(math.isfinite(v) for v in p[:3]):
                return DENIED
            if not (int(p[0]) & c.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
                return DENIED
            if not (0 <= p[1] <= 255 and 0 <= p[2] <= 255) or p[1] != int(p[1]) or p[2] != int(p[2]):
                return DENIED
            return self.set_mode(int(p[1]), int(p[2]))
        if cmd == c.MAV_CMD_NAV_TAKEOFF:
            alt_amsl = p[6]
            home_alt = self.params["QF_HOME_ALT"]
            if math.isfinite(alt_amsl):
                rel = alt_amsl - home_alt
                if not (0.5 <= rel <= 1000.0):
                    return DENIED
            elif math.isnan(alt_amsl):
                rel = self.params["MIS_TAKEOFF_ALT"]
            else:
                return DENIED
            if not self.armed:
                self.say(SEV_CRIT, "Takeoff denied: disarmed")
                return TEMP_REJECTED
            self.takeoff_alt = rel
            if self.mode == TAKEOFF:
                self.hold_pos = (self.hold_pos[0], self.hold_pos[1], rel)
                return ACCEPTED
            r = self.set_mode(*TAKEOFF)
            return r
        if cmd == c.MAV_CMD_NAV_LAND:
            return self.set_mode(*LAND)
        if cmd == c.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self.set_mode(*RTL)
        if cmd == c.MAV_CMD_NAV_LOITER_UNLIM:
            return self.set_mode(*HOLD)
        if cmd == c.MAV_CMD_DO_FLIGHTTERMINATION:
            if not math.isfinite(p[0]) or not (0.0 <= p[0] <= 1.0):
                return DENIED
            if p[0] > 0.5:
                self.terminate("Flight termination by external command")
            return ACCEPTED
        return UNSUPPORTED

    def terminate(self, reason: str) -> None:
        self.terminated = True
        self.say(SEV_EMERG, reason)

    # ================================================================== setpoints
    def _live(self, t_us: int) -> None:
        if t_us > self.t_us:
            self.t_us = t_us
        if self.last_live_us is None or t_us - self.last_live_us > self._loss_us:
            self.stream_start_us = t_us
        self.last_live_us = t_us

    def attitude_setpoint(self, t_us: int, type_mask: int, q: tuple, rates_frd: tuple, thrust: float,
                          thrust_body: tuple) -> str:
        """SET_ATTITUDE_TARGET (MAVLink NED/FRD). Returns 'ok', 'not_live' or a rejection kind."""
        use_att = not (type_mask & px4.ATT_IGNORE_ATTITUDE)
        rate_bits = type_mask & px4.ATT_IGNORE_BODY_RATES
        use_thrust = not (type_mask & px4.ATT_IGNORE_THRUST)
        if use_att:
            if not all(math.isfinite(v) for v in q):
                return "nonfinite"
            n = math.sqrt(sum(v * v for v in q))
            if not 0.5 < n < 2.0:
                return "bad_quaternion"
        rates = [0.0, 0.0, 0.0]
        for i in range(3):
            if not (rate_bits & (1 << i)):
                if not math.isfinite(rates_frd[i]):
                    return "nonfinite"
                rates[i] = rates_frd[i]
        if not use_att and rate_bits == px4.ATT_IGNORE_BODY_RATES:
            return "invalid"  # neither attitude nor rates
        if use_thrust:
            u = -thrust_body[2] if type_mask & px4.ATT_THRUST_BODY_SET else thrust
            if not math.isfinite(u):
                return "nonfinite"
            if u < -1e-3 or u > 1.0 + 1e-3:
                return "out_of_range"
            thrust_n = thrust_from_normalized(self.vehicle, u, self.params["MPC_THR_HOVER"])
            self.last_thrust_n = thrust_n
        else:
            thrust_n = self.last_thrust_n if self.last_thrust_n is not None else self.vehicle.weight_n
        rates_flu = frames.frd_to_flu(tuple(rates))
        if use_att:
            euler = frames.quat_to_euler(frames.quat_ned_to_nwu(tuple(q)))
            sp = Setpoint("attitude", t_us, thrust_n=thrust_n, euler_nwu=euler, rate_ff=rates_flu, type_mask=type_mask)
        else:
            sp = Setpoint("rates", t_us, thrust_n=thrust_n, rates_flu=rates_flu, type_mask=type_mask)
        self._accept_sp(sp)
        if use_thrust:
            self._live(t_us)
            return "ok"
        return "not_live"

    def position_setpoint(self, t_us: int, frame: int, type_mask: int, pos: tuple, vel: tuple, acc: tuple,
                          yaw: float, yaw_rate: float) -> str:
        """SET_POSITION_TARGET_LOCAL_NED (NED). Returns 'ok', 'not_live' or a rejection kind."""
        if frame not in (px4.MAV_FRAME_LOCAL_NED, px4.MAV_FRAME_BODY_NED):
            return "invalid"

        def pick(vals, bits):
            out = []
            any_used = False
            for i in range(3):
                if type_mask & bits[i]:
                    out.append(None)
                else:
                    if not math.isfinite(vals[i]):
                        raise ValueError
                    out.append(vals[i])
                    any_used = True
            return out if any_used else None

        try:
            p = pick(pos, (px4.POS_IGNORE_X, px4.POS_IGNORE_Y, px4.POS_IGNORE_Z))
            v = pick(vel, (px4.POS_IGNORE_VX, px4.POS_IGNORE_VY, px4.POS_IGNORE_VZ))
            a = pick(acc, (px4.POS_IGNORE_AX, px4.POS_IGNORE_AY, px4.POS_IGNORE_AZ))
        except ValueError:
            return "nonfinite"
        if type_mask & px4.POS_FORCE_SET:
            a = None  # force setpoints are not supported: treated as not given
        y = None if type_mask & px4.POS_IGNORE_YAW else yaw
        yr = None if type_mask & px4.POS_IGNORE_YAW_RATE else yaw_rate
        if (y is not None and not math.isfinite(y)) or (yr is not None and not math.isfinite(yr)):
            return "nonfinite"
        if p is not None and any(c is not None and abs(c) > 1e5 for c in p):
            return "out_of_range"

        def nwu(vec, body=False):
            if vec is None:
                return None
            x, yv, z = vec
            if body and self.state is not None and x is not None and yv is not None:
                psi = -self.state.euler_rad[2]  # NED yaw
                x, yv = x * math.cos(psi) - yv * math.sin(psi), x * math.sin(psi) + yv * math.cos(psi)
            return (x, None if yv is None else -yv, None if z is None else -z)

        body = frame == px4.MAV_FRAME_BODY_NED
        if body and p is not None:
            return "invalid"  # body-frame positions are not supported
        sp = Setpoint("position", t_us, pos_nwu=nwu(p), vel_nwu=nwu(v, body), acc_nwu=nwu(a, body),
                      yaw=None if y is None else frames.wrap_pi(-y), yaw_rate=None if yr is None else -yr,
                      type_mask=type_mask)
        self._accept_sp(sp)
        if p is None and v is None and a is None:
            return "not_live"
        self._live(t_us)
        return "ok"

    def _actuator_omega(self, controls: tuple) -> tuple:
        """Rotor speeds of group-0 controls (the full scale bound once per vehicle)."""
        thrust_n, torque = actuator_to_wrench(self.vehicle, controls, self._act_scale)
        self._thrust_n = thrust_n
        return self.fc.rotor_speeds(thrust_n, torque)

    def actuator_setpoint(self, t_us: int, group: int, controls: tuple) -> str:
        """SET_ACTUATOR_CONTROL_TARGET. Group 0 only: roll, pitch, yaw (FRD, −1..1), thrust (0..1)."""
        if group != px4.ACTUATOR_GROUP_FLIGHT_CONTROL:
            return "invalid"
        c0, c1, c2, c3 = controls[0], controls[1], controls[2], controls[3]
        if not math.isfinite(c0 + c1 + c2 + c3):  # one test: inf/nan propagate through the sum
            return "nonfinite"
        c = (c0, c1, c2, c3)
        if not (-1.001 <= c0 <= 1.001 and -1.001 <= c1 <= 1.001 and -1.001 <= c2 <= 1.001 and -1e-3 <= c3 <= 1.001):
            self.counters["actuator_clamped"] += 1
        sp = Setpoint("actuator", t_us, controls=c, omega=self._actuator_omega(c))
        self._accept_sp(sp)
        self._live(t_us)
        return "ok"

    def _accept_sp(self, sp: Setpoint) -> None:
        old = self.sp
        if old is not None and old.kind != sp.kind and self.mode == OFFBOARD:
            self.fc.reset()
        self.sp = sp

    # ================================================================== the 1 kHz update
    def update(self, t_us: int, get_state, on_ground: bool, altitude_m: float) -> tuple:
        """Advance the state machine to ``t_us`` and return rotor speed commands (rad/s, rotors 1..4).

        ``get_state()`` returns the published :class:`VehicleState`; it is called only on control ticks
        (the torque-level offboard path never needs it). ``altitude_m`` is the true height above ground.
        """
        self.t_us = t_us
        self.on_ground = on_ground
        self._get_state = get_state
        if not on_ground:
            self.ground_since_us = None
            if altitude_m > 0.3:
                self.ever_airborne = True
        elif self.ground_since_us is None:
            self.ground_since_us = t_us

        if not self.armed:
            return (0.0, 0.0, 0.0, 0.0)
        if self.terminated:
            if on_ground:
                self._disarm("Disarmed after flight termination")
            return (0.0, 0.0, 0.0, 0.0)

        # offboard loss failsafe (stream_live(t_us), inline: this runs every physics step)
        live = self.last_live_us
        offboard = self.mode == OFFBOARD
        if offboard and (live is None or t_us - live > self._loss_us):
            self._offboard_lost(t_us)
            if not self.armed:
                return (0.0, 0.0, 0.0, 0.0)
            if self.terminated:
                return (0.0, 0.0, 0.0, 0.0)
            offboard = self.mode == OFFBOARD  # the failsafe's mode

        # auto disarm
        if on_ground and self.ground_since_us is not None:
            grounded_s = (t_us - self.ground_since_us) * 1e-6
            g = self.params
            dl, dp = g["COM_DISARM_LAND"], g["COM_DISARM_PRFLT"]
            if self.ever_airborne and dl > 0 and grounded_s >= dl and self.mode != TAKEOFF:
                self._disarm("Disarmed after landing")
                return (0.0, 0.0, 0.0, 0.0)
            if (not self.ever_airborne and dp > 0 and (t_us - self.armed_at_us) * 1e-6 >= dp
                    and self.mode != TAKEOFF and not (offboard and self._sp_lifting())):
                self._disarm("Disarmed: no takeoff")
                return (0.0, 0.0, 0.0, 0.0)

        return self._control(t_us, on_ground, offboard)

    def _sp_lifting(self) -> bool:
        sp = self.sp
        return sp is not None and (sp.kind == "position" or sp.thrust_n > 0.5 * self.vehicle.weight_n
                                   or (sp.kind == "actuator" and sp.controls[3] > 0.2))

    def _offboard_lost(self, t_us: int) -> None:
        g = self.params
        act = int(g["COM_OBL_RC_ACT"])
        age = (t_us - self.last_live_us) * 1e-6 if self.last_live_us is not None else float("inf")
        self.counters["offboard_loss_failsafe"] += 1
        self.failsafe_t_us = t_us
        name = P.OBL_NAMES[act] if 0 <= act < len(P.OBL_NAMES) else "Land"
        self.say(SEV_CRIT, f"Failsafe: offboard lost {age:.2f}s, {name}")
        target = {P.OBL_POSITION: POSCTL, P.OBL_ALTITUDE: ALTCTL, P.OBL_MANUAL: STABILIZED, P.OBL_RETURN: RTL,
                  P.OBL_LAND: LAND, P.OBL_HOLD: HOLD}.get(act)
        if act == P.OBL_TERMINATE:
            self.terminate("Failsafe: flight termination")
            self.mode = HOLD
        elif act == P.OBL_DISARM:
            self.mode = HOLD
            self._disarm("Failsafe: disarmed")
        else:
            self._enter(target or LAND)
        self.failsafe = "offboard_loss"

    def _control(self, t_us: int, on_ground: bool, offboard: bool) -> tuple:
        if offboard:
            sp = self.sp
            if sp is None:
                return self._idle()
            if sp.kind == "actuator":  # the torque-level path, every step of a flight: nothing else to do
                if self._act_stale_us <= 1 or t_us - sp.t_us <= self._act_stale_us:
                    self._omega = sp.omega
                    return sp.omega
                return self._stale_actuator_hold(t_us, t_us // 1000, sp, on_ground)
        step = t_us // 1000
        if step % ATT_DIV and (offboard or step % POS_DIV):  # offboard setpoints fly at the attitude rate
            return self._omega
        m = self.mode
        fc = self.fc
        s = self._get_state()
        self.state = s
        if offboard:
            if sp.kind == "attitude":
                self._thrust_n = sp.thrust_n
                self._omega = fc.rotor_speeds(sp.thrust_n, fc.attitude(s, sp.euler_nwu, sp.thrust_n, sp.rate_ff))
                return self._omega
            if sp.kind == "rates":
                self._thrust_n = sp.thrust_n
                self._omega = fc.rotor_speeds(sp.thrust_n, fc.rates(s, sp.rates_flu, sp.thrust_n))
                return self._omega
            # position
            if step % POS_DIV == 0:
                if sp.yaw is not None:
                    yaw = sp.yaw
                elif sp.yaw_rate is not None:
                    yaw = self._euler_sp[2]
                else:
                    yaw = self.hold_yaw
                self._position_step(s, sp.pos_nwu, sp.vel_nwu, sp.acc_nwu, yaw, sp.yaw_rate)
            return self._att_step(s)

        # ----- built-in modes
        if on_ground and m in (HOLD, POSCTL, ALTCTL, LAND):
            return self._idle()
        if m == STABILIZED:  # "Manual" failsafe: level, hover thrust
            self._thrust_n = self.vehicle.weight_n
            self._omega = fc.rotor_speeds(self._thrust_n, fc.attitude(s, (0.0, 0.0, self.hold_yaw), self._thrust_n))
            return self._omega
        if step % POS_DIV == 0:
            pos_sp, vel_sp = self._mode_target(m, s)
            self._position_step(s, pos_sp, vel_sp, None, self.hold_yaw, None)
        return self._att_step(s)

    def _stale_actuator_hold(self, t_us: int, step: int, sp: Setpoint, on_ground: bool) -> tuple:
        """A torque setpoint older than QF_ACT_STALE_T: level attitude, the yaw it had, its thrust (in the air at
        least MPC_THR_MIN, so that the attitude loop has authority; on the ground a zero thrust stays zero).

        The vehicle's own attitude/rate loop (500 Hz) flies it until a fresh setpoint comes (flown at once) or
        the offboard-loss failsafe takes over; counted ``actuator_stale_hold`` once per stale setpoint.
        """
        fc = self.fc
        if sp is not self._stale_sp:
            s = self._get_state()
            self.state = s
            self._stale_sp = sp
            thrust_n, _ = actuator_to_wrench(self.vehicle, sp.controls)
            lim = fc.limits
            tmax = self.vehicle.thrust_max_n
            if not on_ground:
                thrust_n = max(thrust_n, lim.thrust_min_frac * tmax)
            thrust_n = min(thrust_n, lim.thrust_max_frac * tmax)
            self._stale_hold = (thrust_n, s.euler_rad[2])
            fc.reset()
            self.counters["actuator_stale_hold"] += 1
            if self._stale_said_us is None or t_us - self._stale_said_us >= 10_000_000:
                self._stale_said_us = t_us
                self.say(SEV_WARN, "Offboard: actuator setpoint stale, holding level")
        elif step % ATT_DIV:
            return self._omega
        else:
            s = self._get_state()
            self.state = s
        thrust_n, yaw = self._stale_hold
        self._thrust_n = thrust_n
        self._omega = fc.rotor_speeds(thrust_n, fc.attitude(s, (0.0, 0.0, yaw), thrust_n))
        return self._omega

    def _idle(self) -> tuple:
        t = IDLE_THRUST_FRAC * self.vehicle.thrust_max_n
        self._thrust_n = t
        self._omega = self.fc.rotor_speeds(t, (0.0, 0.0, 0.0))
        self.fc.reset()
        return self._omega

    def _mode_target(self, m, s: VehicleState):
        g = self.params
        x, y, z = s.pos_nwu_m
        if m == TAKEOFF:
            tx, ty, tz = self.hold_pos
            if abs(z - tz) < 0.15 and abs(s.vel_nwu_m_s[2]) < 0.3:
                self._enter(HOLD)
                self.hold_pos = (tx, ty, tz)
                self.say(SEV_INFO, "Takeoff complete")
                return (tx, ty, tz), None
            vz = max(-g["MPC_Z_VEL_MAX_DN"], min(g["MPC_TKO_SPEED"], 1.0 * (tz - z)))
            return (tx, ty, None), (0.0, 0.0, vz)
        if m == LAND:
            hx, hy, _ = self.hold_pos
            return (hx, hy, None), (0.0, 0.0, -g["MPC_LAND_SPEED"])
        if m == RTL:
            alt = max(g["RTL_RETURN_ALT"], 0.5)
            if self.rtl_phase == 0:
                if z >= alt - 0.3:
                    self.rtl_phase = 1
                return (self.hold_pos[0], self.hold_pos[1], max(alt, z)), None
            if math.hypot(x, y) < 0.5:
                self._enter(LAND)
                self.hold_pos = (0.0, 0.0, z)
                return (0.0, 0.0, None), (0.0, 0.0, -g["MPC_LAND_SPEED"])
            return (0.0, 0.0, max(alt, self.hold_pos[2])), None
        if m == ALTCTL:
            return (None, None, self.hold_pos[2]), (0.0, 0.0, 0.0)
        return self.hold_pos, None  # HOLD, POSCTL

    def _position_step(self, s, pos_sp, vel_sp, acc_sp, yaw_sp, yaw_rate) -> None:
        if yaw_rate is not None and math.isfinite(yaw_rate):
            yaw_sp = frames.wrap_pi((yaw_sp if yaw_sp is not None else s.euler_rad[2]) + yaw_rate * POS_DIV * 1e-3)
        ps = None if pos_sp is None else tuple(pos_sp)
        vs = None if vel_sp is None else tuple(0.0 if v is None else v for v in vel_sp)
        ac = None if acc_sp is None else tuple(0.0 if v is None else v for v in acc_sp)
        if ps is not None and all(v is None for v in ps):
            ps = None
        if ps is not None:
            ps = tuple(float("nan") if v is None else v for v in ps)
        thrust, euler = self.fc.position(s, POS_DIV * 1e-3, ps, vs, ac, yaw_sp)
        self._thrust_n = thrust
        self._euler_sp = euler
        self.pos_target = (ps, vs, ac, yaw_sp)

    def _att_step(self, s) -> tuple:
        if (self.t_us // 1000) % ATT_DIV:
            return self._omega
        self._omega = self.fc.rotor_speeds(self._thrust_n, self.fc.attitude(s, self._euler_sp, self._thrust_n))
        return self._omega
