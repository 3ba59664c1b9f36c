"""Offboard setpoints: from a controller :class:`~quadfo_mav.state.Command` to the MAVLink message.

``--output attitude`` → ``SET_ATTITUDE_TARGET``: ``q`` = (w, x, y, z), the rotation from NED to body FRD, of the
attitude setpoint (φd, θd, ψd) converted from NWU/FLU with :mod:`quadfo_mav.frames`; ``type_mask`` 7 (body rates
ignored, attitude and thrust used); ``thrust`` normalised 0..1 by the :mod:`thrust model
<quadfo_mav.offboard.thrust_model>`. The tilt of the setpoint is limited to ``tilt_max`` here as well (a
second line of defence behind the controllers' own limit), keeping the direction of the tilt.

``--output torque`` → ``SET_ACTUATOR_CONTROL_TARGET`` group 0 (PX4 ``actuator_controls_0``): controls 0..2 are
the body FRD torques divided by the vehicle's full-scale torques (:attr:`VehicleParams.torque_max_flu_nm`),
clamped to −1..1; control 3 is the thrust divided by :attr:`VehicleParams.thrust_max_n`, clamped to 0..1;
controls 4..7 are 0.

Both carry the vehicle stamp of the state they answer: ``time_boot_ms`` (ms) / ``time_usec`` (µs). ``message()``
gives a :class:`~quadfo_mav.mavlink.codec.Outgoing`: sent on every tick, it is packed without a pymavlink object.

:class:`SetpointGuard` makes sure nothing non-finite ever goes out: a setpoint with a NaN or an infinity
(or one the encoding could not build) is replaced by the last safe one, re-stamped, and reported so the
caller raises the failsafe.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..frames import euler_nwu_to_ned, euler_to_quat, flu_to_frd
from ..mavlink import px4
from ..mavlink.codec import Outgoing, mavlink2
from ..model import VehicleParams
from ..state import Vec3


_ATTITUDE_TARGET = mavlink2.MAVLink_set_attitude_target_message
_ACTUATOR_TARGET = mavlink2.MAVLink_set_actuator_control_target_message


@dataclass(frozen=True, slots=True)
class AttitudeSetpoint:
    time_boot_ms: int
    q: tuple[float, float, float, float]
    thrust: float
    type_mask: int = px4.ATT_MASK_ATTITUDE_THRUST

    def values(self) -> tuple[float, ...]:
        return (*self.q, self.thrust)

    def restamp(self, time_boot_ms: int) -> "AttitudeSetpoint":
        return AttitudeSetpoint(time_boot_ms, self.q, self.thrust, self.type_mask)

    def message(self, target_system: int, target_component: int):
        return Outgoing(_ATTITUDE_TARGET, (self.time_boot_ms, target_system, target_component, self.type_mask, self.q,
                                           0.0, 0.0, 0.0, self.thrust))


@dataclass(frozen=True, slots=True)
class ActuatorSetpoint:
    time_usec: int
    controls: tuple[float, float, float, float]
    """Normalised roll, pitch, yaw torque (FRD, −1..1) and thrust (0..1)."""

    def values(self) -> tuple[float, ...]:
        return self.controls

    def restamp(self, time_usec: int) -> "ActuatorSetpoint":
        return ActuatorSetpoint(time_usec, self.controls)

    def message(self, target_system: int, target_component: int):
        return Outgoing(_ACTUATOR_TARGET, (self.time_usec, px4.ACTUATOR_GROUP_FLIGHT_CONTROL, target_system,
                                           target_component, (*self.controls, 0.0, 0.0, 0.0, 0.0)))


Setpoint = AttitudeSetpoint | ActuatorSetpoint


def limit_tilt(euler_nwu: Vec3, tilt_max_rad: float) -> tuple[Vec3, bool]:
    """(φ, θ, ψ) with the tilt (angle between body z and world z) limited to ``tilt_max_rad``.

    The thrust axis in the yaw-aligned frame is (cφ sθ, −sφ, cφ cθ) for ZYX angles; if it leans more than the
    limit it is brought back to the limit in the same direction, and (φ, θ) are read back from it.
    """
    phi, theta, psi = euler_nwu
    cphi = math.cos(phi)
    zx, zy, zz = cphi * math.sin(theta), -math.sin(phi), cphi * math.cos(theta)
    if zz >= math.cos(tilt_max_rad):
        return euler_nwu, False
    h = math.hypot(zx, zy)
    if not h > 0.0:  # upside down along the vertical: no direction to keep; level it
        return (0.0, 0.0, psi), True
    s = math.sin(tilt_max_rad) / h
    zx, zy, zz = zx * s, zy * s, math.cos(tilt_max_rad)
    return (math.asin(max(-1.0, min(1.0, -zy))), math.atan2(zx, zz), psi), True


def attitude_setpoint(time_boot_ms: int, euler_sp_nwu: Vec3, thrust_norm: float) -> AttitudeSetpoint:
    """SET_ATTITUDE_TARGET contents for an NWU/FLU attitude setpoint and a normalised thrust.

    A non-finite angle gives a NaN quaternion (for :class:`SetpointGuard` to catch), never an exception."""
    if all(math.isfinite(a) for a in euler_sp_nwu):
        q = euler_to_quat(euler_nwu_to_ned(euler_sp_nwu))
    else:
        q = (math.nan, math.nan, math.nan, math.nan)
    return AttitudeSetpoint(int(time_boot_ms), q, float(thrust_norm))


def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


def actuator_scales(vehicle: VehicleParams) -> tuple[float, float, float, float]:
    """(roll, pitch, yaw full-scale torque N m, full-scale thrust N) of group-0 actuator controls."""
    mx, my, mz = vehicle.torque_max_flu_nm
    return (mx, my, mz, vehicle.thrust_max_n)


def actuator_setpoint(time_usec: int, thrust_n: float, torque_flu_nm: Vec3, vehicle: VehicleParams,
                      scales: tuple[float, float, float, float] | None = None) -> tuple[ActuatorSetpoint, bool]:
    """SET_ACTUATOR_CONTROL_TARGET group 0 contents, and whether a normalisation limit clipped it.

    ``scales``: :func:`actuator_scales` of ``vehicle``, precomputed by callers that run every tick."""
    mx, my, mz, tmax = actuator_scales(vehicle) if scales is None else scales
    tx, ty, tz = flu_to_frd(torque_flu_nm)
    r, p, y, f = tx / mx, ty / my, tz / mz, thrust_n / tmax
    if -1.0 <= r <= 1.0 and -1.0 <= p <= 1.0 and -1.0 <= y <= 1.0 and 0.0 <= f <= 1.0:
        return ActuatorSetpoint(int(time_usec), (r, p, y, f)), False  # in range (so finite): as it is, every tick
    isfinite = math.isfinite
    if not (isfinite(r) and isfinite(p) and isfinite(y) and isfinite(f)):
        # never clamp an infinity into a valid full-scale command
        return ActuatorSetpoint(int(time_usec), (math.nan, math.nan, math.nan, math.nan)), False
    c = (_clamp(r, -1.0, 1.0), _clamp(p, -1.0, 1.0), _clamp(y, -1.0, 1.0), _clamp(f, 0.0, 1.0))
    return ActuatorSetpoint(int(time_usec), c), c != (r, p, y, f)


def idle_attitude(time_boot_ms: int, yaw_nwu_rad: float, thrust_norm: float = 0.0) -> AttitudeSetpoint:
    """Level, at the given heading, with idle thrust: what is streamed before the flight starts."""
    return attitude_setpoint(time_boot_ms, (0.0, 0.0, yaw_nwu_rad), thrust_norm)


def idle_actuator(time_usec: int) -> ActuatorSetpoint:
    return ActuatorSetpoint(int(time_usec), (0.0, 0.0, 0.0, 0.0))


class SetpointGuard:
    """Lets only finite setpoints out; otherwise sends the last safe one again and says so."""

    def __init__(self) -> None:
        self.last_safe: Setpoint | None = None
        self.rejected = 0

    def passes(self, sp: Setpoint) -> bool:
        """True (and ``sp`` becomes the last safe one) if every value of ``sp`` is finite."""
        for v in sp.values():
            if not math.isfinite(v):
                return False
        self.last_safe = sp
        return True

    def check(self, sp: Setpoint | None, fallback: Setpoint) -> tuple[Setpoint, bool]:
        """(setpoint to send, ok). ``fallback`` is sent when nothing safe was sent before (an idle setpoint
        with the same stamp)."""
        if sp is not None:
            ok = True
            for v in sp.values():
                if not math.isfinite(v):
                    ok = False
                    break
            if ok:
                self.last_safe = sp
                return sp, True
        self.rejected += 1
        stamp = fallback.time_boot_ms if isinstance(fallback, AttitudeSetpoint) else fallback.time_usec
        last = self.last_safe
        if last is not None and type(last) is type(fallback):
            return last.restamp(stamp), False
        return fallback, False
