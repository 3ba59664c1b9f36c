"""Barometric height for the controller (``estimate.height_source: baro``): pure, no I/O, its own unit test.

On PX4 SIH, EKF2's height (LOCAL_POSITION_NED z, GNSS as its height reference by default) is 21-42 cm RMS off the
truth over a 50 s flight at 0.6 m, with slow excursions up to 1 m, while the raw barometer height relative to
arming (ALTITUDE ``altitude_monotonic``) stays 6-8 cm off it (docs/offboard.md, Height source). For a short flight
near the ground the barometer is the better height reference, and the autopilot's vertical velocity (GNSS and IMU
fused) the better short-term one. :class:`BaroHeight` joins them in a first-order complementary filter:

    between barometer samples:   h += v_up dt                       (the autopilot's vertical velocity)
    at a barometer sample b:     h += (1 - exp(-dt_b / tau)) (b - b_ref - h)

and gives the controller ``z = z_ref + h``, in the autopilot's local frame, where ``z_ref`` and ``b_ref`` are the
autopilot's height and the barometer's (averaged on the ground) when :meth:`anchor` is called (the scenario's start,
armed on the ground). Before that the autopilot's z passes through unchanged.

It falls back, for the rest of the flight, to the autopilot's z (and :attr:`fallback` says why) when no barometer
sample came for ``max_age_s`` of vehicle time, or when the filtered height and the autopilot's disagree by more than
``max_disagreement_m``: a wrong barometer must not fly the vehicle where the autopilot's estimate would not. Vehicle
time only (the samples' stamps), so a replay of the recorded messages gives the same heights bit for bit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

HEIGHT_SOURCES = ("autopilot", "baro")

_MAX_ALT_M = 1.0e5
"""A barometer altitude beyond this (m, either sign) is dropped as implausible."""


@dataclass(frozen=True)
class BaroHeightConfig:
    time_constant_s: float = 1.0
    """Complementary-filter crossover: below 1/tau the barometer, above it the autopilot's vertical velocity."""
    ground_average_s: float = 1.0
    """Time constant of the barometer's average on the ground (its reference at :meth:`BaroHeight.anchor`)."""
    max_age_s: float = 0.5
    """No barometer sample for this long (vehicle time) after the anchor: fall back to the autopilot's z."""
    max_disagreement_m: float = 2.0
    """Filtered height and the autopilot's further apart than this: fall back to the autopilot's z."""

    @classmethod
    def from_settings(cls, s: Mapping[str, Any]) -> "BaroHeightConfig":
        return cls(time_constant_s=s["baro_time_constant_s"], ground_average_s=s["baro_ground_average_s"],
                   max_age_s=s["baro_max_age_s"], max_disagreement_m=s["baro_max_disagreement_m"])


class BaroHeight:
    """Feed :meth:`on_baro` with every barometer sample and :meth:`height` at every state sample (tick)."""

    def __init__(self, config: BaroHeightConfig):
        self.config = config
        self.baro_avg_m: float | None = None
        """The barometer's running average (before the anchor): its reference."""
        self._baro_stamp_us: int | None = None
        self._avg_stamp_us: int | None = None
        self.z_ref_m: float | None = None
        self.baro_ref_m: float | None = None
        self.h_m = 0.0
        """Filtered height above the anchor (m, up)."""
        self._tick_us: int | None = None
        self.fallback: str | None = None
        """Why the autopilot's z is flown again (None while the barometer height is in use)."""
        self.dropped = 0

    @property
    def anchored(self) -> bool:
        return self.z_ref_m is not None

    @property
    def active(self) -> bool:
        """The controller flies the barometer height."""
        return self.anchored and self.fallback is None

    def on_baro(self, stamp_us: int, altitude_m: float) -> None:
        """A barometer altitude (m, up; any datum: only its changes count) stamped in vehicle time."""
        if not (-_MAX_ALT_M <= altitude_m <= _MAX_ALT_M):
            self.dropped += 1
            return
        last = self._baro_stamp_us
        if last is not None and stamp_us <= last:
            self.dropped += 1  # duplicate or out of order
            return
        self._baro_stamp_us = stamp_us
        if not self.anchored:
            if self.baro_avg_m is None:
                self.baro_avg_m = altitude_m
            else:
                a = 1.0 - math.exp(-(stamp_us - self._avg_stamp_us) * 1e-6 / self.config.ground_average_s)
                self.baro_avg_m += a * (altitude_m - self.baro_avg_m)
            self._avg_stamp_us = stamp_us
            return
        if self.fallback is not None:
            return
        dt = (stamp_us - self._baro_last_used_us) * 1e-6
        self._baro_last_used_us = stamp_us
        a = 1.0 - math.exp(-dt / self.config.time_constant_s)
        self.h_m += a * (altitude_m - self.baro_ref_m - self.h_m)

    def anchor(self, stamp_us: int, z_up_m: float) -> str | None:
        """Start flying the barometer height from here (armed, on the ground): the autopilot's height ``z_up_m`` and
        the barometer's average are the references. Returns why it cannot (no barometer sample yet), else None."""
        if self.baro_avg_m is None:
            self.fallback = "no barometer sample (ALTITUDE) before the scenario started"
            self.z_ref_m = z_up_m
            return self.fallback
        self.z_ref_m, self.baro_ref_m, self.h_m = z_up_m, self.baro_avg_m, 0.0
        self._tick_us = stamp_us
        self._baro_last_used_us = max(self._baro_stamp_us, stamp_us)
        return None

    def height(self, stamp_us: int, z_up_m: float, v_up_m_s: float) -> float:
        """The height (m, up, the autopilot's local frame) to fly at this state sample. ``z_up_m`` and
        ``v_up_m_s`` are the autopilot's."""
        if not self.active:
            return z_up_m
        dt = (stamp_us - self._tick_us) * 1e-6
        if dt > 0.0:
            self.h_m += v_up_m_s * dt
            self._tick_us = stamp_us
        age = (stamp_us - self._baro_stamp_us) * 1e-6
        if age > self.config.max_age_s:
            self.fallback = (f"no barometer sample (ALTITUDE) for {age:.2f} s "
                             f"(limit estimate.baro_max_age_s = {self.config.max_age_s:g} s)")
            return z_up_m
        z = self.z_ref_m + self.h_m
        if not abs(z - z_up_m) <= self.config.max_disagreement_m:  # also a NaN
            self.fallback = (f"barometer height {z:.2f} m and the autopilot's {z_up_m:.2f} m disagree by more than "
                             f"estimate.baro_max_disagreement_m = {self.config.max_disagreement_m:g} m")
            return z_up_m
        return z
