"""The excursion failsafe (robustness F9): the flight diverges from its reference and nothing else notices.

PX4 in spirit (its geofence, GF_MAX_HOR_DIST, and its position-error checks): a controller that oscillates
with growing amplitude over a delayed link, with the tilt setpoint pinned at its limit, still gets fresh
telemetry and finite setpoints, so the stale-telemetry and setpoint guards stay quiet. This monitor, checked
at every controller step of the flight on the state the step answered, the reference of its time and whether
the tilt limit was active, says when to stop (``config/offboard.yaml`` section ``failsafe``; 0 disables a
check):

- ``max_position_error_m``: the distance between the vehicle and the current reference exceeds it;
- ``max_tilt_saturation_s``: the controller's tilt limit was active (its ``SAT_TILT`` flag, or its attitude
  setpoint at ``control.tilt_max_deg``, the wire limit, within 0.5°) for this long without a break, in
  vehicle (scenario) time;
- ``geofence_radius_m``: the horizontal distance from where the vehicle armed exceeds it.

Pure and deterministic (scenario time only, no clock): a replay trips it at the same sample.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping


@dataclass(frozen=True)
class ExcursionConfig:
    max_position_error_m: float = 2.0
    max_tilt_saturation_s: float = 3.0
    geofence_radius_m: float = 0.0

    @classmethod
    def from_settings(cls, failsafe: Mapping[str, Any]) -> "ExcursionConfig":
        return cls(failsafe["max_position_error_m"], failsafe["max_tilt_saturation_s"],
                   failsafe["geofence_radius_m"])

    @property
    def enabled(self) -> bool:
        return self.max_position_error_m > 0 or self.max_tilt_saturation_s > 0 or self.geofence_radius_m > 0


class ExcursionMonitor:
    def __init__(self, cfg: ExcursionConfig, origin_nwu_m: tuple[float, float, float]):
        self.cfg = cfg
        self.origin = origin_nwu_m
        self._sat_since: float | None = None
        self.max_position_error_m = 0.0
        """Largest position error seen (for the log / tests)."""
        self.longest_tilt_saturation_s = 0.0

    def update(self, t_s: float, pos_nwu_m, ref_pos_nwu_m, tilt_limited: bool) -> str | None:
        """The reason to stop (with the measured value), or None. ``t_s``: scenario time of the step."""
        c = self.cfg
        err = math.dist(pos_nwu_m, ref_pos_nwu_m)
        if err > self.max_position_error_m:
            self.max_position_error_m = err
        if c.max_position_error_m > 0 and not err <= c.max_position_error_m:  # NaN counts as too far
            return (f"position error {err:.2f} m from the reference at scenario time {t_s:.3f} s "
                    f"(limit failsafe.max_position_error_m = {c.max_position_error_m:g} m)")
        if c.geofence_radius_m > 0:
            h = math.hypot(pos_nwu_m[0] - self.origin[0], pos_nwu_m[1] - self.origin[1])
            if not h <= c.geofence_radius_m:
                return (f"geofence: {h:.2f} m horizontally from the start at scenario time {t_s:.3f} s "
                        f"(limit failsafe.geofence_radius_m = {c.geofence_radius_m:g} m)")
        if tilt_limited:
            if self._sat_since is None:
                self._sat_since = t_s
            run = t_s - self._sat_since
            if run > self.longest_tilt_saturation_s:
                self.longest_tilt_saturation_s = run
            if c.max_tilt_saturation_s > 0 and run >= c.max_tilt_saturation_s:
                return (f"tilt setpoint held at the tilt limit for {run:.2f} s (since scenario time "
                        f"{self._sat_since:.3f} s; limit failsafe.max_tilt_saturation_s = "
                        f"{c.max_tilt_saturation_s:g} s)")
        else:
            self._sat_since = None
        return None


TILT_LIMIT_MARGIN_RAD = math.radians(0.5)
"""A setpoint leaning within this of the limit counts as limited: the controllers limit their thrust vector
to the same 35° themselves (config/controllers/*.yaml ``tilt_max_deg``), so their setpoint reaches the wire
limit at (not beyond) it, give or take rounding."""


def tilt_limit_cos(tilt_max_rad: float) -> float:
    """cos of the lean from which :func:`at_tilt_limit` counts a setpoint as limited (the limit less the margin)."""
    return math.cos(max(0.0, tilt_max_rad - TILT_LIMIT_MARGIN_RAD))


def at_tilt_limit(euler_sp_rad, tilt_max_rad: float, cos_limit: float | None = None) -> bool:
    """The attitude setpoint (φ, θ, ψ) leans at or beyond ``tilt_max_rad`` (less the margin).

    ``cos_limit``: :func:`tilt_limit_cos` of ``tilt_max_rad``, precomputed by callers that run every tick."""
    zz = math.cos(euler_sp_rad[0]) * math.cos(euler_sp_rad[1])
    return zz <= (tilt_limit_cos(tilt_max_rad) if cos_limit is None else cos_limit)
