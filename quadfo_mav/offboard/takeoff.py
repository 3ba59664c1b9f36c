"""Takeoff: hold the controller's integral and fractional states until the vehicle lifts off, then ramp the
reference from where it lifted off to the scenario's first target.

A vehicle that arms on the ground does not move at once: ArduPilot holds its motors for ``ARMING_DELAY_SEC``
(2 s) after arming, then spools them up; any autopilot's thrust needs a moment to exceed the weight. Meanwhile
the scenario's first reference (the paper's first step, 0.6 m up and 0.55 m across) is already in force, so a
controller that integrates its error (the PID's integrators, PTFSMC's fractional integrals I^α and I^(1−α))
winds up against the ground and releases it all at liftoff: on ArduCopter SITL the vehicle climbed 1.6 m
against the 0.6 m step (issue 14).

PX4's position controller does the same thing for the same reason: while its land detector says the vehicle
is landed, or during the takeoff spool-up, ``PositionControl::resetIntegral()`` is called every cycle. Here the
pilot resets the controller's integral states before each step (``reset_integrals``: integrators and fractional
memories at their initial state; not the attitude command filter, whose output is the attitude the torque-level
loop holds: restarted at the measured attitude every step, it held none, and on the gps sensor profile, whose
height estimate can take 1-4 s to show the liftoff, the vehicle tumbled off the ground with torque output) until :class:`LiftoffDetector` sees the vehicle rise ``liftoff_height_m`` above where it
armed and, if the vehicle reports its landed state (EXTENDED_SYS_STATE), no longer on the ground. The second
condition is PX4's (its land detector is conservative). On ArduCopter SITL neither is enough with a few
centimetres: its height estimate reads 5-13 cm for about 1.2 s while the vehicle is still held level on the
ground (the attitude asked for is not followed), then the vehicle leaves at once (1.1 m/s upwards within 0.2
s); hence ``liftoff_height_m`` 0.15 m by default. The controller's output while held is its proportional/feed-forward response, which is what lifts the
vehicle, and its states start at liftoff. With torque output the controller *is* the attitude loop, which must
run on the ground and just above it: there it runs on and is reset once, at liftoff.

Until liftoff the horizontal reference is where the vehicle armed (a vehicle on the ground cannot move across,
and a tilt asked for there would be released at liftoff as a lurch), the vertical one the scenario's. From
liftoff the reference follows :class:`TakeoffRamp`, a quintic from the liftoff position and velocity to the
scenario's reference at the end of the ramp (zero velocity and acceleration there) over ``ramp_s``, like PX4's
takeoff (``MPC_TKO_RAMP_T``, 3 s): spool-up and ground effect end while the reference still moves slowly, so
the first step is not overshot by what the takeoff left in the controller. A scenario reference that changes
during the ramp (its next step) ends the ramp.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from ..state import Reference, Vec3


@dataclass(frozen=True)
class TakeoffConfig:
    hold_until_liftoff: bool = True
    liftoff_height_m: float = 0.05
    ramp_s: float = 0.0
    """Length of the reference ramp from liftoff to the first target (0: none, the scenario's step as it is)."""

    @classmethod
    def from_settings(cls, section: Mapping[str, Any]) -> "TakeoffConfig":
        return cls(bool(section["hold_until_liftoff"]), float(section["liftoff_height_m"]),
                   float(section.get("ramp_s", 0.0)))


MAV_LANDED_STATE_UNDEFINED, MAV_LANDED_STATE_ON_GROUND = 0, 1
V0_LIMIT = 2.5
"""Largest start speed of :class:`TakeoffRamp`, in units of its mean speed, for which the quintic reaches its
target monotonically (2.5: monotone; 3: 1.3 % past the target; computed)."""


class LiftoffDetector:
    """Latches airborne once the vehicle is ``liftoff_height_m`` above ``ground_z_m`` (NWU z, up positive) and
    its landed state (MAV_LANDED_STATE, if it reports one) is no longer ON_GROUND."""

    def __init__(self, cfg: TakeoffConfig, ground_z_m: float):
        self.cfg = cfg
        self.ground_z_m = float(ground_z_m)
        self.airborne = not cfg.hold_until_liftoff
        self.liftoff_t_s: float | None = None

    def update(self, t_s: float, z_m: float, landed_state: int = MAV_LANDED_STATE_UNDEFINED) -> bool:
        """True from the first sample at or above the liftoff height, off the ground by the vehicle's word, on."""
        if not self.airborne and z_m - self.ground_z_m >= self.cfg.liftoff_height_m \
                and landed_state != MAV_LANDED_STATE_ON_GROUND:
            self.airborne = True
            self.liftoff_t_s = t_s
        return self.airborne


class TakeoffRamp:
    """Per axis the quintic p(τ) from (p0, v0, a = 0) at ``t0_s`` to (p1, 0, 0) at ``t0_s + duration_s``."""

    def __init__(self, t0_s: float, duration_s: float, p0: Vec3, v0: Vec3, p1: Vec3):
        self.t0_s, self.T = float(t0_s), float(duration_s)
        self.target = tuple(float(v) for v in p1)
        T = self.T
        self._c = []
        for a, va, b in zip(p0, v0, p1):
            # faster than 2.5 times the mean speed towards the target, the quintic would overshoot it: the
            # reference starts slower then (the controller brakes the vehicle onto it)
            lim = V0_LIMIT * abs(b - a) / T
            va = min(lim, max(-lim, va))
            # p = a + va t + c3 t³ + c4 t⁴ + c5 t⁵ with p(T) = b, p'(T) = 0, p''(T) = 0
            d, w = b - a - va * T, -va
            c3 = (10.0 * d - 4.0 * w * T) / T ** 3
            c4 = (-15.0 * d + 7.0 * w * T) / T ** 4
            c5 = (6.0 * d - 3.0 * w * T) / T ** 5
            self._c.append((a, va, c3, c4, c5))

    @property
    def end_s(self) -> float:
        return self.t0_s + self.T

    def reference(self, t_s: float, scenario_ref: Reference) -> Reference:
        """The ramp's position, velocity and acceleration at ``t_s``, the scenario's yaw."""
        t = min(max(t_s - self.t0_s, 0.0), self.T)
        pos, vel, acc = [], [], []
        for a, va, c3, c4, c5 in self._c:
            pos.append(a + va * t + c3 * t ** 3 + c4 * t ** 4 + c5 * t ** 5)
            vel.append(va + 3.0 * c3 * t ** 2 + 4.0 * c4 * t ** 3 + 5.0 * c5 * t ** 4)
            acc.append(6.0 * c3 * t + 12.0 * c4 * t ** 2 + 20.0 * c5 * t ** 3)
        r = scenario_ref
        return Reference(t_s, tuple(pos), tuple(vel), tuple(acc), r.yaw_rad, r.yaw_rate_rad_s, r.yaw_acc_rad_s2)
