"""Virtual accelerations → total thrust and attitude references (SPEC §3, paper eq. 10–13), with saturation.

The position loop of every controller produces ``(Ua, Ub, Uc)``: the specific force (m/s², NWU) the thrust
must deliver, ``Uc`` including gravity compensation. The thrust direction in the world frame is
``(cφ sθ cψ + sφ sψ, cφ sθ sψ − sφ cψ, cφ cθ)`` (SPEC §2), hence

    T  = m |U|,   φd = asin((Ua sinψd − Ub cosψd) / |U|),   θd = atan2(Ua cosψd + Ub sinψd, Uc).

Saturations, applied in this order (the paper has none; SPEC §3):

1. ``Uc`` is raised to ``uc_min`` (> 0) → ``SAT_VERTICAL``. Keeps the thrust pointing up, so ``atan2`` and the
   thrust direction agree (``cφ cθ > 0``).
2. Tilt: the angle between the thrust vector and world up, ``atan(|(Ua, Ub)| / Uc)``, is limited to
   ``tilt_max`` by shrinking the horizontal part and keeping ``Uc`` (altitude has priority, as in PX4)
   → ``SAT_TILT``. This bounds ``acos(cφd cθd)``, so each of ``|φd|``, ``|θd|`` is below ``tilt_max``.
3. ``T`` is clamped to ``[thrust_min, thrust_max]`` (the rotors' range) → ``SAT_THRUST``. The angles are
   computed from the direction of U, which a thrust clamp does not change.
"""
from __future__ import annotations

import math
from math import asin, atan2, cos, sin, sqrt
from dataclasses import dataclass, field

from ..model import VehicleParams
from ..state import SAT_THRUST, SAT_TILT, SAT_VERTICAL

__all__ = ["ThrustVectorLimits", "thrust_vector", "thrust_vector_limited", "torque_limits"]


@dataclass(frozen=True, slots=True)
class ThrustVectorLimits:
    """Limits of :func:`thrust_vector`; from a controller's config (``limits``) and the vehicle."""

    uc_min_m_s2: float
    tilt_max_rad: float
    thrust_min_n: float
    thrust_max_n: float
    tan_tilt_max: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "tan_tilt_max", math.tan(self.tilt_max_rad))

    @classmethod
    def of(cls, vehicle: VehicleParams, uc_min_m_s2: float, tilt_max_deg: float,
           thrust_min_n: float | None = None) -> "ThrustVectorLimits":
        """Thrust range from the vehicle's rotors (``thrust_min_n`` may raise the lower end)."""
        lo = vehicle.thrust_min_n if thrust_min_n is None else max(thrust_min_n, vehicle.thrust_min_n)
        return cls(uc_min_m_s2, math.radians(tilt_max_deg), lo, vehicle.thrust_max_n)


def thrust_vector(ua: float, ub: float, uc: float, psi_d: float, mass_kg: float,
                  limits: ThrustVectorLimits) -> tuple[float, float, float, int]:
    """``(T [N], φd [rad], θd [rad], flags)`` for the virtual accelerations (m/s²) and yaw reference ψd (rad).

    ``flags`` is the OR of the SAT_* bits that were active (module docstring). Non-finite inputs are not
    handled here; callers pass finite values (the controllers guard their outputs).
    """
    return thrust_vector_limited(ua, ub, uc, psi_d, mass_kg, limits)[:4]


def thrust_vector_limited(ua: float, ub: float, uc: float, psi_d: float, mass_kg: float,
                          limits: ThrustVectorLimits) -> tuple[float, float, float, int, float, float, float]:
    """:func:`thrust_vector` plus the specific force actually commanded after the limits,
    ``(T, φd, θd, flags, Ua', Ub', Uc')`` with ``m·|U'| = T``; for anti-windup in cascaded controllers."""
    flags = 0
    if uc < limits.uc_min_m_s2:
        uc = limits.uc_min_m_s2
        flags |= SAT_VERTICAL
    h = sqrt(ua * ua + ub * ub)
    hmax = uc * limits.tan_tilt_max
    if h > hmax:
        s = hmax / h
        ua *= s
        ub *= s
        h = hmax
        flags |= SAT_TILT
    norm = sqrt(h * h + uc * uc)
    sp, cp = sin(psi_d), cos(psi_d)
    s_phi = (ua * sp - ub * cp) / norm
    phi_d = asin(1.0 if s_phi > 1.0 else -1.0 if s_phi < -1.0 else s_phi)
    theta_d = atan2(ua * cp + ub * sp, uc)
    thrust = mass_kg * norm
    if thrust > limits.thrust_max_n:
        thrust = limits.thrust_max_n
        flags |= SAT_THRUST
    elif thrust < limits.thrust_min_n:
        thrust = limits.thrust_min_n
        flags |= SAT_THRUST
    k = thrust / (mass_kg * norm)
    return thrust, phi_d, theta_d, flags, ua * k, ub * k, uc * k

def torque_limits(vehicle: VehicleParams):
    """A function ``clamp(thrust_n, tx, ty, tz) -> (tx, ty, tz, saturated)`` for this vehicle.

    It returns the torques (N m, FLU) nearest to the request that :func:`quadfo_mav.model.allocate` can
    produce at ``thrust_n`` without clamping a rotor, roll and pitch first, yaw from what is left (PX4's
    priority). With the allocation of :mod:`quadfo_mav.model` (rotor forces ``½(s13 ± tx/l)``,
    ``½(s24 ± ty/l)``, ``s13,24 = ½(T ± Y)``, ``Y = tz·b/c_d``) and per-rotor force range ``[f_lo, f_hi]``:
    ``|tx|/l, |ty|/l ≤ min(T/2 − 2 f_lo, 2 f_hi − T/2)`` at ``Y = 0``, and then ``Y`` is limited to the interval
    that keeps both pairs inside the range. ``thrust_n`` must already lie in the rotors' thrust range.
    """
    b, l, cd = vehicle.thrust_coeff_n_s2, vehicle.arm_length_m, vehicle.drag_torque_coeff_n_m_s2
    f_lo = b * vehicle.rotor_speed_min_rad_s ** 2
    f_hi = b * vehicle.rotor_speed_max_rad_s ** 2
    yaw_k = b / cd

    def clamp(thrust_n: float, tx: float, ty: float, tz: float) -> tuple[float, float, float, bool]:
        sat = False
        # conditional expressions, not min/max: the same values (min(x, y) is y if y < x else x) at half the cost
        r, r2 = 0.5 * thrust_n - 2.0 * f_lo, 2.0 * f_hi - 0.5 * thrust_n
        r = r2 if r2 < r else r
        r = l * (r if r > 0.0 else 0.0)
        if tx > r:
            tx, sat = r, True
        elif tx < -r:
            tx, sat = -r, True
        if ty > r:
            ty, sat = r, True
        elif ty < -r:
            ty, sat = -r, True
        ax, ay = abs(tx) / l, abs(ty) / l
        y_lo, y2 = 2.0 * (2.0 * f_lo + ax) - thrust_n, thrust_n - 2.0 * (2.0 * f_hi - ay)
        y_lo = y2 if y2 > y_lo else y_lo
        y_hi, y2 = 2.0 * (2.0 * f_hi - ax) - thrust_n, thrust_n - 2.0 * (2.0 * f_lo + ay)
        y_hi = y2 if y2 < y_hi else y_hi
        y = tz * yaw_k
        if y > y_hi:
            tz, sat = (0.0 if 0.0 > y_hi else y_hi) / yaw_k, True
        elif y < y_lo:
            tz, sat = (0.0 if 0.0 < y_lo else y_lo) / yaw_k, True
        return tx, ty, tz, sat

    return clamp
