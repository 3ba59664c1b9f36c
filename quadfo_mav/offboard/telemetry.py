"""State assembly: the controller's :class:`~quadfo_mav.state.VehicleState` from vehicle telemetry.

Sources (chosen in ``config/offboard.yaml``, ``telemetry``):

- attitude: ``ATTITUDE`` (Euler angles + body rates, NED/FRD) or ``ATTITUDE_QUATERNION`` or ``ODOMETRY``;
- position: ``LOCAL_POSITION_NED`` or ``ODOMETRY`` (velocity in the body frame when ``child_frame_id`` is
  ``MAV_FRAME_BODY_FRD``, PX4's choice, else in the local frame).

Each sample is stamped with the vehicle's own clock (``time_boot_ms``, or ``time_usec`` for ODOMETRY), kept
as integer microseconds so that the setpoint answering it can carry the same stamp exactly (the bundled SITL's
lockstep waits for a setpoint whose ``time_boot_ms`` equals the state's). Conversion to the paper's NWU/FLU
frame happens here only, through :func:`quadfo_mav.frames.state_from_ned`.

A *tick* (one controller update) is due when a new attitude sample arrives (``tick_on: attitude``, the
default: the attitude stream is the fast one on every autopilot; the latest position is used with it), or when
the attitude and position samples of one stamp are both in (``tick_on: attitude_and_position``: the SITL's
lockstep publishes both per period, whatever their order). Ticks closer than the control period (less
``_PERIOD_SLACK_US``) to the previous one are skipped, so a vehicle streaming faster than ``--rate`` is
decimated on its own clock.

Safety: per stream, a sample whose stamp is not newer than the last accepted one (duplicate or out of order)
is dropped, so the controller's time never goes backwards; so is one that jumps more than ``max_jump_s``
ahead (a corrupt stamp must not lock out every later sample), one with a non-finite or implausible field, and
one from a vehicle reboot (time going back). Should the *first* sample of a stream carry the corrupt stamp,
the steady stream behind it re-anchors the stream after ``_REANCHOR_AFTER`` samples, unless a tick already
used that stamp (then only the stale-telemetry failsafe remains, by design). A *genuine* gap longer than
``max_jump_s`` (a link cut, a paused vehicle) is told from a lone corrupt stamp the same way: once
``_REANCHOR_AFTER`` samples in a row all land beyond the jump, increasing and spaced like a stream (each within
``max_jump_s`` of the one before), the stream re-anchors forward on them (``*_gap_reanchor_accepted``); a
single far-future stamp between steady samples never gets there and never moves the controller's time. Every
drop is counted by kind in :attr:`counters`. Staleness against the *wall* clock (telemetry stopped) is the
watchdog's business, per stream (:attr:`last_attitude_mono`, :attr:`last_position_mono`: a state is stale
when either stream is); staleness of the position against the attitude, in vehicle time, is reported with
each tick (:attr:`position_age_s`).

The vehicle's stream period is judged from the stamps of the attitude samples *received* (:meth:`stream_rate_hz`:
the median spacing of the last ``_RATE_WINDOW`` distinct stamps, in order or not), not from how many of them
arrive in order: through a jittered link most arrive behind a newer one and are dropped, yet the vehicle still
samples at its rate (the pilot steps its fixed-step controller once per control period of vehicle time,
holding the last state over the periods no kept sample answered: :mod:`.pilot`).
"""
from __future__ import annotations

import math
from collections import Counter, deque

from ..frames import quat_to_euler, rotate_body_to_world, state_from_ned
from ..state import VehicleState

MAV_FRAME_BODY_FRD = 12

_REANCHOR_AFTER = 8
"""A stream whose samples all arrive behind its last accepted stamp, this many in a row and increasing among
themselves, was anchored on a corrupt stamp: it re-anchors on them (if no tick used the corrupt stamp)."""

_PERIOD_SLACK_US = 250

_RATE_WINDOW = 64
"""Received attitude stamps kept to judge the vehicle's stream period (:meth:`TelemetryAssembler.stream_rate_hz`)."""
"""A tick is due when its stamp is at least one control period minus this much after the previous tick."""

# Plausibility bounds for telemetry fields (beyond them a sample is dropped as 'implausible'): far above
# anything a multicopter does, tight enough to keep a corrupt-but-valid frame out of the controller.
_MAX_POS_M = 1.0e5
_MAX_VEL_M_S = 200.0
_MAX_RATE_RAD_S = 100.0
_MAX_ANGLE_RAD = 2.0 * math.pi + 1e-3

ATTITUDE_SOURCES = ("ATTITUDE", "ATTITUDE_QUATERNION", "ODOMETRY")
POSITION_SOURCES = ("LOCAL_POSITION_NED", "ODOMETRY")
TICK_RULES = ("attitude", "attitude_and_position")


def _finite(*vals: float) -> bool:
    for v in vals:
        if not math.isfinite(v):
            return False
    return True


def _fault(a: tuple, limit_a: float, b: tuple, limit_b: float) -> str | None:
    """None if every value of two 3-vectors is finite and within its (finite) limit; else the drop kind,
    'nonfinite' (checked first) or 'implausible'; a non-number raises TypeError. One call per sample (hot path):
    the range comparisons, false for a NaN or an infinity, pass a good sample at once; only a dropped one is
    classified."""
    if (-limit_a <= a[0] <= limit_a and -limit_a <= a[1] <= limit_a and -limit_a <= a[2] <= limit_a
            and -limit_b <= b[0] <= limit_b and -limit_b <= b[1] <= limit_b and -limit_b <= b[2] <= limit_b):
        return None
    isfinite = math.isfinite
    if not (isfinite(a[0]) and isfinite(a[1]) and isfinite(a[2])
            and isfinite(b[0]) and isfinite(b[1]) and isfinite(b[2])):
        return "nonfinite"
    return "implausible"


class TelemetryAssembler:
    """Turns vehicle messages into controller states; :meth:`feed` returns a state when a tick is due."""

    def __init__(self, *, attitude_source: str = "ATTITUDE", position_source: str = "LOCAL_POSITION_NED",
                 tick_on: str = "attitude", control_period_s: float = 0.004, max_position_age_s: float = 0.5,
                 max_jump_s: float = 1.0):
        if attitude_source not in ATTITUDE_SOURCES:
            raise ValueError(f"attitude source {attitude_source!r}: expected one of {ATTITUDE_SOURCES}")
        if position_source not in POSITION_SOURCES:
            raise ValueError(f"position source {position_source!r}: expected one of {POSITION_SOURCES}")
        if tick_on not in TICK_RULES:
            raise ValueError(f"tick rule {tick_on!r}: expected one of {TICK_RULES}")
        self.attitude_source = attitude_source
        self.position_source = position_source
        self.pair = tick_on == "attitude_and_position"
        self.period_us = int(round(control_period_s * 1e6))
        self.max_position_age_us = int(round(max_position_age_s * 1e6))
        self.max_jump_us = int(round(max_jump_s * 1e6))
        self.counters: Counter = Counter()
        self.att: tuple | None = None
        """(stamp_us, euler_ned, rates_frd) of the latest accepted attitude sample."""
        self.pos: tuple | None = None
        """(stamp_us, pos_ned, vel_ned) of the latest accepted position sample."""
        self.last_tick_us: int | None = None
        self.last_accept_mono: float | None = None
        """Wall (monotonic) time of the last accepted attitude or position sample, set by the caller's clock."""
        self.last_attitude_mono: float | None = None
        """Wall (monotonic) time of the last accepted attitude sample (the watchdog's, per stream)."""
        self.last_position_mono: float | None = None
        """Wall (monotonic) time of the last accepted position sample."""
        self._rx_stamps: deque[int] = deque(maxlen=_RATE_WINDOW)
        self.position_age_s = 0.0
        """Vehicle-time age of the position used in the last tick, relative to its attitude."""
        self.tick_stamp_us = 0
        self._behind: dict[str, tuple[int, int]] = {}
        """Per stream: (consecutive samples behind the anchor, stamp of the latest of them)."""
        self._ahead: dict[str, tuple[int, int]] = {}
        """Per stream: (consecutive samples beyond the allowed jump, stamp of the latest of them)."""

    # ------------------------------------------------------------------ per stream
    def _admit(self, last: tuple | None, stamp_us: int, kind: str) -> bool:
        c = self.counters
        if last is not None:
            prev = last[0]
            if stamp_us == prev:
                c[f"{kind}_duplicate"] += 1
                return False
            if stamp_us < prev:
                n, last_behind = self._behind.get(kind, (0, -1))
                n = n + 1 if stamp_us > last_behind else 1
                self._behind[kind] = (n, stamp_us)
                tick = self.last_tick_us
                if n >= _REANCHOR_AFTER and (tick is None or stamp_us > tick):
                    # the anchor was a lone corrupt stamp (far ahead of a steady stream): follow the stream; the
                    # controller's time still never goes back (no tick used the corrupt stamp)
                    self._behind.pop(kind, None)
                    c[f"{kind}_reanchor_accepted"] += 1
                    return True
                c[f"{kind}_out_of_order"] += 1
                return False
            if stamp_us - prev > self.max_jump_us:
                n, last_ahead = self._ahead.get(kind, (0, -1))
                n = n + 1 if last_ahead < stamp_us <= last_ahead + self.max_jump_us else 1
                self._ahead[kind] = (n, stamp_us)
                if n >= _REANCHOR_AFTER:
                    # a genuine gap (link cut, paused vehicle): a steady stream resumed beyond the jump; time
                    # moves forward only, and a lone corrupt stamp never makes a run of these
                    self._ahead.pop(kind, None)
                    self._behind.pop(kind, None)
                    c[f"{kind}_gap_reanchor_accepted"] += 1
                    return True
                c[f"{kind}_time_jump"] += 1
                return False
        self._behind.pop(kind, None)
        self._ahead.pop(kind, None)
        return True

    def _attitude(self, stamp_us: int, euler: tuple, rates: tuple) -> bool:
        c = self.counters
        why = _fault(euler, _MAX_ANGLE_RAD, rates, _MAX_RATE_RAD_S)
        if why is not None:
            c["attitude_" + why] += 1
            return False
        self._rx_stamps.append(stamp_us)
        if not self._admit(self.att, stamp_us, "attitude"):
            return False
        self.att = (stamp_us, euler, rates)
        c["attitude_accepted"] += 1
        return True

    def _position(self, stamp_us: int, pos: tuple, vel: tuple) -> bool:
        c = self.counters
        why = _fault(pos, _MAX_POS_M, vel, _MAX_VEL_M_S)
        if why is not None:
            c["position_" + why] += 1
            return False
        if not self._admit(self.pos, stamp_us, "position"):
            return False
        self.pos = (stamp_us, pos, vel)
        c["position_accepted"] += 1
        return True

    # ------------------------------------------------------------------ messages
    def feed(self, msg, mono_s: float | None = None) -> VehicleState | None:
        """Take one vehicle message; return the state to run the controller on, if a tick is due now."""
        name = msg.get_type() if hasattr(msg, "get_type") else msg.name
        att_new = pos_new = False
        try:
            if name == "ATTITUDE" and self.attitude_source == "ATTITUDE":
                att_new = self._attitude(msg.time_boot_ms * 1000, (msg.roll, msg.pitch, msg.yaw),
                                         (msg.rollspeed, msg.pitchspeed, msg.yawspeed))
            elif name == "LOCAL_POSITION_NED" and self.position_source == "LOCAL_POSITION_NED":
                pos_new = self._position(msg.time_boot_ms * 1000, (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz))
            elif name == "ATTITUDE_QUATERNION" and self.attitude_source == "ATTITUDE_QUATERNION":
                q = (msg.q1, msg.q2, msg.q3, msg.q4)
                if not self._quat_ok(q):
                    return None
                att_new = self._attitude(msg.time_boot_ms * 1000, quat_to_euler(q),
                                         (msg.rollspeed, msg.pitchspeed, msg.yawspeed))
            elif name == "ODOMETRY":
                att_new, pos_new = self._odometry(msg)
            else:
                return None
        except (AttributeError, TypeError, ValueError, OverflowError):
            self.counters[f"{name.lower()}_malformed"] += 1
            return None
        if (att_new or pos_new) and mono_s is not None:
            self.last_accept_mono = mono_s
            if att_new:
                self.last_attitude_mono = mono_s
            if pos_new:
                self.last_position_mono = mono_s
        return self._tick(att_new, pos_new)

    def _quat_ok(self, q) -> bool:
        if not _finite(*q):
            self.counters["attitude_nonfinite"] += 1
            return False
        n = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]
        if not 0.25 <= n <= 4.0:
            self.counters["attitude_implausible"] += 1
            return False
        return True

    def _odometry(self, msg) -> tuple[bool, bool]:
        stamp = int(msg.time_usec)
        q = tuple(msg.q)
        att_new = pos_new = False
        if self.attitude_source == "ODOMETRY":
            if self._quat_ok(q):
                att_new = self._attitude(stamp, quat_to_euler(q), (msg.rollspeed, msg.pitchspeed, msg.yawspeed))
        if self.position_source == "ODOMETRY":
            vel = (msg.vx, msg.vy, msg.vz)
            if msg.child_frame_id == MAV_FRAME_BODY_FRD:
                if not self._quat_ok(q):
                    return att_new, False
                vel = rotate_body_to_world(q, vel)
            pos_new = self._position(stamp, (msg.x, msg.y, msg.z), vel)
        return att_new, pos_new

    # ------------------------------------------------------------------ ticks
    def _tick(self, att_new: bool, pos_new: bool) -> VehicleState | None:
        att, pos = self.att, self.pos
        if att is None or pos is None:
            return None
        if self.pair:
            if att[0] != pos[0] or not (att_new or pos_new):
                return None
        elif not att_new:
            return None
        stamp = att[0]
        last = self.last_tick_us
        if last is not None and stamp - last < self.period_us - _PERIOD_SLACK_US:
            self.counters["ticks_decimated"] += 1
            return None
        self.last_tick_us = stamp
        self.tick_stamp_us = stamp
        self.position_age_s = (stamp - pos[0]) * 1e-6
        self.counters["ticks"] += 1
        return state_from_ned(stamp * 1e-6, pos[1], pos[2], att[1], att[2])

    def stale_stream(self, now: float, timeout_s: float, since: float | None = None) -> tuple[str, float] | None:
        """(stream name, seconds without a new sample) of the first stream (attitude, then position) with no
        accepted sample for ``timeout_s`` of wall time at ``now`` (counting from no earlier than ``since``), or
        None. A stream that never delivered a sample is not judged here (the phases before streaming wait
        for both)."""
        for name, last in (("attitude", self.last_attitude_mono), ("position", self.last_position_mono)):
            if last is None:
                continue
            if since is not None:
                last = max(last, since)
            if now - last >= timeout_s:
                return name, now - last
        return None

    def stream_rate_hz(self) -> float | None:
        """The rate ticks can come at from the vehicle's attitude stream, judged from the stamps received (the
        median spacing of the last ``_RATE_WINDOW`` distinct ones, decimated to the control period as
        :meth:`feed` does), or None before two distinct stamps came."""
        st = sorted(set(self._rx_stamps))
        d = sorted(b - a for a, b in zip(st, st[1:]))
        if not d:
            return None
        spacing = d[len(d) // 2]
        m = max(1, -(-(self.period_us - _PERIOD_SLACK_US) // spacing))
        return 1e6 / (m * spacing)

    @property
    def position_stale(self) -> bool:
        """The position used in the last tick is older than the allowed age (vehicle time)."""
        return self.position_age_s * 1e6 > self.max_position_age_us
