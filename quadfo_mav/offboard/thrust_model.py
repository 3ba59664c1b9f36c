"""Normalised thrust: from the controller's physical thrust (N) to the 0..1 number an autopilot takes.

A MAVLink attitude setpoint carries *normalised* thrust, not newtons (MAVLINK.md, "Offboard setpoints").
PX4's multicopter controllers treat it as linear in the vertical acceleration they want, with the hover
thrust as the scale: PX4's ``PositionControl`` computes ``thrust = a_sp · MPC_THR_HOVER / g``. This module
does the same, which is the model the vehicle itself assumes:

    u = h · T / (m g)        clamped to [u_min, u_max]

``h`` is the hover-thrust estimate (PX4 ``MPC_THR_HOVER``, about 0.5 on its simulated quad; for the bundled
SITL it is ``1 / thrust_to_weight`` of the vehicle, because the SITL maps 1.0 to the rotors' full thrust).

Optional online adaptation (off by default), in the spirit of PX4's ``mc_hover_thrust_estimator``: while the
vehicle flies (thrust not clamped, tilt small, vertical acceleration small) the hover thrust that would
explain the measured vertical acceleration is

    h_meas = u · g · cosφ cosθ / (a_z + g)          (a_z: measured vertical acceleration, up positive)

and ``h`` follows it through a first-order filter of time constant ``tau`` (vehicle time), bounded to
``[h_min, h_max]``. The measured acceleration is the difference of successive vertical velocities over
their vehicle-time interval, low-passed with the same ``tau``: only message contents and vehicle time
enter, so a replay reproduces the estimate bit for bit.

The actuator-control interface (``--output torque``) is different: there the vehicle's own limits
normalise the command, ``u = T / T_max`` (see :mod:`quadfo_mav.offboard.setpoints`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class ThrustModelConfig:
    hover_thrust: float
    """h: normalised thrust that holds the vehicle in hover."""
    thrust_min: float
    thrust_max: float
    adapt: bool = False
    adapt_time_constant_s: float = 2.0
    hover_min: float = 0.1
    hover_max: float = 0.9
    adapt_max_tilt_rad: float = math.radians(20.0)
    adapt_max_accel_m_s2: float = 2.0


class ThrustModel:
    """Physical thrust (N) → normalised thrust, with an optional online hover-thrust estimate."""

    def __init__(self, cfg: ThrustModelConfig, mass_kg: float, gravity_m_s2: float):
        if not (0.0 < cfg.hover_thrust < 1.0):
            raise ValueError(f"hover thrust {cfg.hover_thrust} must be in (0, 1)")
        self.cfg = cfg
        self.weight_n = mass_kg * gravity_m_s2
        self.g = gravity_m_s2
        self.hover = cfg.hover_thrust
        self.clamped = False
        self._last_vz: tuple[float, float] | None = None
        self._acc_f = 0.0
        self._last_u: float | None = None
        self.updates = 0

    def reset(self) -> None:
        self.hover = self.cfg.hover_thrust
        self._last_vz = None
        self._acc_f = 0.0
        self._last_u = None
        self.clamped = False
        self.updates = 0

    def normalise(self, thrust_n: float) -> float:
        """u = h T / (m g), clamped; ``clamped`` tells whether a bound was active.

        A non-finite thrust gives NaN (never a clamped full-scale value) for the setpoint guard to catch."""
        u = self.hover * thrust_n / self.weight_n
        if not math.isfinite(u):
            return math.nan
        lo, hi = self.cfg.thrust_min, self.cfg.thrust_max
        self.clamped = not (lo <= u <= hi)
        if u < lo:
            u = lo
        elif u > hi:
            u = hi
        self._last_u = u
        return u

    def thrust_n(self, u: float) -> float:
        """Inverse of :meth:`normalise` (without the clamp): the physical thrust u stands for."""
        return u * self.weight_n / self.hover

    def observe(self, t_s: float, vz_up_m_s: float, roll_rad: float, pitch_rad: float, airborne: bool) -> None:
        """Feed one state sample (vehicle time, vertical velocity up-positive); adapts ``hover`` if enabled.

        Uses the normalised thrust last produced by :meth:`normalise` as the input that caused the
        acceleration (one tick of delay, negligible against ``tau``).
        """
        cfg = self.cfg
        if not cfg.adapt:
            return
        last, self._last_vz = self._last_vz, (t_s, vz_up_m_s)
        if last is None or self._last_u is None or not airborne or self.clamped:
            return
        dt = t_s - last[0]
        if not dt > 0.0:
            return
        acc = (vz_up_m_s - last[1]) / dt
        if not math.isfinite(acc):
            return
        k = dt / (cfg.adapt_time_constant_s + dt)
        self._acc_f += k * (acc - self._acc_f)
        c = math.cos(roll_rad) * math.cos(pitch_rad)
        if c < math.cos(cfg.adapt_max_tilt_rad) or abs(self._acc_f) > cfg.adapt_max_accel_m_s2:
            return
        h_meas = self._last_u * self.g * c / (self._acc_f + self.g)
        if not math.isfinite(h_meas):
            return
        h = self.hover + k * (h_meas - self.hover)
        self.hover = min(cfg.hover_max, max(cfg.hover_min, h))
        self.updates += 1
