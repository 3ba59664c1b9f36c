"""Normalised thrust and torque on MAVLink ↔ newtons and newton-metres: one source for both ends.

Two interfaces carry normalised values, with two documented models:

1. ``SET_ACTUATOR_CONTROL_TARGET`` group 0 (PX4 ``actuator_controls_0``): ``controls[0..2]`` roll, pitch,
   yaw torque in the body **FRD** frame, each in −1..1; ``controls[3]`` thrust 0..1. Full scale comes from
   the vehicle (``config/vehicle.yaml`` via :class:`quadfo_mav.model.VehicleParams`):

   - thrust 1.0 = ``VehicleParams.thrust_max_n`` (four rotors at Ω_max: ``thrust_to_weight`` × weight,
     39.2 N for the paper's vehicle), linear;
   - torque ±1.0 = ``VehicleParams.torque_max_flu_nm`` per axis (roll/pitch: l·b·(Ω_max² − Ω_min²), 2.45 N m;
     yaw: 2·c_d·(Ω_max² − Ω_min²), 0.212 N m), linear. FRD → FLU flips the sign of pitch and yaw.

   Values outside the ranges are clamped. A full-scale torque is only reachable at mid thrust; the
   allocation (:func:`quadfo_mav.model.allocate`) saturates the rotors otherwise.

2. ``SET_ATTITUDE_TARGET.thrust`` (0..1) through the **hover-thrust model** of PX4's ``MPC_THR_HOVER``:
   ``T = u · m g / u_hover``, clamped to [0, ``thrust_max_n``]; inversely ``u = T · u_hover / (m g)``.
   With the default ``u_hover = m g / thrust_max_n`` (0.5 for thrust-to-weight 2) both models agree.
"""

from __future__ import annotations

from ..model import VehicleParams
from ..state import Vec3

__all__ = [
    "actuator_full_scale",
    "actuator_to_wrench",
    "wrench_to_actuator",
    "thrust_from_normalized",
    "normalized_from_thrust",
    "default_hover_thrust",
]


def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


def actuator_full_scale(p: VehicleParams) -> tuple[float, Vec3]:
    """(thrust at 1.0 in N, |torque| at ±1.0 per axis in N m) for group-0 actuator controls."""
    return p.thrust_max_n, p.torque_max_flu_nm


def actuator_to_wrench(p: VehicleParams, controls: tuple[float, float, float, float],
                       full_scale: tuple[float, Vec3] | None = None) -> tuple[float, Vec3]:
    """(thrust N, torque FLU N m) of normalised group-0 controls (roll, pitch, yaw FRD; thrust).

    ``full_scale``: :func:`actuator_full_scale` of ``p``, precomputed by callers that run every setpoint (the
    vehicle's two properties cost more than the mapping)."""
    t_max, (sx, sy, sz) = actuator_full_scale(p) if full_scale is None else full_scale
    r = _clamp(controls[0], -1.0, 1.0)
    pi = _clamp(controls[1], -1.0, 1.0)
    y = _clamp(controls[2], -1.0, 1.0)
    u = _clamp(controls[3], 0.0, 1.0)
    return u * t_max, (r * sx, -pi * sy, -y * sz)


def wrench_to_actuator(p: VehicleParams, thrust_n: float, torque_flu_nm: Vec3) -> tuple[float, float, float, float]:
    """Normalised group-0 controls (roll, pitch, yaw FRD in −1..1; thrust 0..1) of a physical wrench."""
    t_max, (sx, sy, sz) = p.thrust_max_n, p.torque_max_flu_nm
    return (
        _clamp(torque_flu_nm[0] / sx, -1.0, 1.0),
        _clamp(-torque_flu_nm[1] / sy, -1.0, 1.0),
        _clamp(-torque_flu_nm[2] / sz, -1.0, 1.0),
        _clamp(thrust_n / t_max, 0.0, 1.0),
    )


def default_hover_thrust(p: VehicleParams) -> float:
    """The physical hover throttle of the vehicle: weight / thrust_max (MPC_THR_HOVER's default)."""
    return p.weight_n / p.thrust_max_n


def thrust_from_normalized(p: VehicleParams, u: float, hover_thrust: float) -> float:
    """Newtons for a normalised SET_ATTITUDE_TARGET thrust under the hover-thrust model."""
    return _clamp(_clamp(u, 0.0, 1.0) * p.weight_n / hover_thrust, 0.0, p.thrust_max_n)


def normalized_from_thrust(p: VehicleParams, thrust_n: float, hover_thrust: float) -> float:
    """Normalised SET_ATTITUDE_TARGET thrust (0..1) for newtons under the hover-thrust model."""
    return _clamp(thrust_n * hover_thrust / p.weight_n, 0.0, 1.0)
