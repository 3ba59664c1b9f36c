"""When to hand the final descent over to the vehicle's LAND: once it has settled over the last waypoint.

The vehicle's LAND holds the position its own estimate says it is at, and damps on its own velocity estimate. On
PX4 SIH, EKF2's horizontal velocity is 0.23-0.39 m/s RMS off the truth (0.6-1.0 m/s at worst), with a correlation
time of about 3 s, while the GPS receiver's own velocity (GPS_RAW_INT ``vel``/``cog``) is within 0.07 m/s of it
(the 30 flights of the 18 Dec 2026 campaign, docs/offboard.md). Handed over while EKF2 believed the vehicle was
moving 0.6 m/s east when it truly drifted 0.2 m/s west, PX4's LAND accelerated it west, then back, and it touched
down moving 0.56 m/s sideways (the PID miss of issue 11). So from the start of the final descent the controller
goes on holding the last waypoint until, on one state sample:

- the GNSS ground speed is at most ``speed_m_s`` (the vehicle is nearly at rest, by the sensor that sees it best);
- the estimate's horizontal velocity is within ``agree_m_s`` of the GNSS velocity (the autopilot's LAND will not
  start by braking against a velocity that is not there);
- the tilt is at most ``tilt_deg`` (not in the middle of a manoeuvre);

or at once when the vehicle is more than ``max_error_m`` (horizontally) from the waypoint it holds: a controller
that drifts (PTTSMM on PX4 SIH drifts at 0.3-0.5 m/s on EKF2's velocity error, and waiting let it reach the 2 m
excursion limit in 2 of 3 flights) is better off in the autopilot's position hold; or once ``timeout_s`` of
vehicle time has passed (then it hands over as before, and says so). Without GNSS velocity
(no GPS_RAW_INT, or one older than ``max_age_s``) the estimate's own horizontal speed stands in for it.
``timeout_s`` 0 hands over at the start of the final descent (the bundled SITL: no EKF whose velocity can be off).

Pure: vehicle time and message order only, so a replay settles at the same sample.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping


@dataclass(frozen=True)
class SettleConfig:
    speed_m_s: float = 0.25
    agree_m_s: float = 0.15
    tilt_deg: float = 8.0
    timeout_s: float = 10.0
    max_age_s: float = 0.5
    max_error_m: float = 0.5

    @classmethod
    def from_settings(cls, landing: Mapping[str, Any]) -> "SettleConfig":
        return cls(landing["settle_speed_m_s"], landing["settle_agree_m_s"], landing["settle_tilt_deg"],
                   landing["settle_timeout_s"], landing["settle_gnss_max_age_s"], landing["settle_max_error_m"])


class SettleGate:
    """Feed GNSS velocities (:meth:`on_gnss`), ask at each state sample of the final descent (:meth:`settled`)."""

    def __init__(self, cfg: SettleConfig) -> None:
        self.cfg = cfg
        self._gnss: tuple[float, float, float] | None = None
        """(vehicle time s, north, west m/s) of the last GNSS velocity."""
        self.last: str = ""
        """What the last :meth:`settled` saw (for the log)."""

    def on_gnss(self, t_s: float, speed_m_s: float, course_deg: float) -> None:
        """GPS_RAW_INT: ground speed and course over ground (deg from north, clockwise) at vehicle time ``t_s``."""
        if not (math.isfinite(t_s) and math.isfinite(speed_m_s) and math.isfinite(course_deg)):
            return
        c = math.radians(course_deg)
        self._gnss = (t_s, speed_m_s * math.cos(c), -speed_m_s * math.sin(c))

    def settled(self, t_s: float, vel_nwu_m_s, euler_rad, pos_nwu_m=None, hold_nwu_m=None) -> bool:
        """True when the vehicle may be handed over on the sample at vehicle time ``t_s`` (see the module):
        settled, or drifting more than ``max_error_m`` from ``hold_nwu_m`` (the waypoint it holds)."""
        c = self.cfg
        if pos_nwu_m is not None and hold_nwu_m is not None:
            off = math.hypot(pos_nwu_m[0] - hold_nwu_m[0], pos_nwu_m[1] - hold_nwu_m[1])
            if off > c.max_error_m:
                self.last = (f"{off:.2f} m from the last waypoint (more than {c.max_error_m:g} m): the vehicle's "
                             f"own position hold takes over")
                return True
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, math.cos(euler_rad[0]) * math.cos(euler_rad[1])))))
        g = self._gnss
        if g is not None and abs(t_s - g[0]) <= c.max_age_s:
            speed = math.hypot(g[1], g[2])
            agree = math.hypot(vel_nwu_m_s[0] - g[1], vel_nwu_m_s[1] - g[2])
            detail = f"GNSS ground speed {speed:.2f} m/s, estimate − GNSS velocity {agree:.2f} m/s, tilt {tilt:.1f}°"
        else:
            speed, agree = math.hypot(vel_nwu_m_s[0], vel_nwu_m_s[1]), 0.0
            detail = f"no fresh GNSS velocity; estimated ground speed {speed:.2f} m/s, tilt {tilt:.1f}°"
        ok = speed <= c.speed_m_s and agree <= c.agree_m_s and tilt <= c.tilt_deg
        self.last = ("settled: " if ok else "") + detail
        return ok
