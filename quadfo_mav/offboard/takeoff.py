"""Takeoff: hold the controller's integral and fractional states until the vehicle lifts off.

A vehicle that arms on the ground does not move at once: ArduPilot holds its motors for ``ARMING_DELAY_SEC``
(2 s) after arming, then spools them up; any autopilot's thrust needs a moment to exceed the weight. Meanwhile
the scenario's first reference (the paper's first step, 0.6 m up and 0.55 m across) is already in force, so a
controller that integrates its error (the PID's integrators, PTFSMC's fractional integrals I^α and I^(1−α))
winds up against the ground and releases it all at liftoff: on ArduCopter SITL the vehicle climbed 1.6 m
against the 0.6 m step (issue 14).

PX4's position controller does the same thing for the same reason: while its land detector says the vehicle
is landed, or during the takeoff spool-up, ``PositionControl::resetIntegral()`` is called every cycle. Here the
pilot resets the controller before each step (:meth:`reset`: integrators, fractional memories and filters at
their initial state) until :class:`LiftoffDetector` sees the vehicle rise ``liftoff_height_m`` above where it
armed; the controller's output while held is its proportional/feed-forward response, which is what lifts the
vehicle, and its states start at liftoff.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping


@dataclass(frozen=True)
class TakeoffConfig:
    hold_until_liftoff: bool = True
    liftoff_height_m: float = 0.05

    @classmethod
    def from_settings(cls, section: Mapping[str, Any]) -> "TakeoffConfig":
        return cls(bool(section["hold_until_liftoff"]), float(section["liftoff_height_m"]))


class LiftoffDetector:
    """Latches airborne once the vehicle is ``liftoff_height_m`` above ``ground_z_m`` (NWU z, up positive)."""

    def __init__(self, cfg: TakeoffConfig, ground_z_m: float):
        self.cfg = cfg
        self.ground_z_m = float(ground_z_m)
        self.airborne = not cfg.hold_until_liftoff
        self.liftoff_t_s: float | None = None

    def update(self, t_s: float, z_m: float) -> bool:
        """True from the first sample at or above the liftoff height on."""
        if not self.airborne and z_m - self.ground_z_m >= self.cfg.liftoff_height_m:
            self.airborne = True
            self.liftoff_t_s = t_s
        return self.airborne
