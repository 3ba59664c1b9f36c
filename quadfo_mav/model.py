"""The quadrotor model of SPEC §2: vehicle constants, the λ/b coefficients and the rotor allocation.

This module is the single source of truth for the vehicle: the plant, every controller and the SITL
import their constants from here.

Rotor layout (plus configuration, FLU body frame, seen from above), chosen so that the paper's
eq. 8 holds as written (τφ = T1 − T3, τθ = T2 − T4, τψ = c_d(Ω1² − Ω2² + Ω3² − Ω4²)):

    rotor 1: left  (+y), spins clockwise        rotor 2: back  (−x), spins counter-clockwise
    rotor 3: right (−y), spins clockwise        rotor 4: front (+x), spins counter-clockwise

A clockwise rotor's reaction torque on the body is counter-clockwise (+z), hence the yaw signs; the
left/back rotors produce +x/+y torques. Ω̄ = Ω1 − Ω2 + Ω3 − Ω4 is the residual rotor speed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from .state import Vec3


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """Physical constants of the vehicle (units in the field names). Loaded from config/vehicle.yaml."""

    mass_kg: float
    gravity_m_s2: float
    inertia_kg_m2: Vec3
    rotor_inertia_kg_m2: float
    drag_translational_n_s_m: Vec3
    drag_rotational_n_m_s2: Vec3
    thrust_coeff_n_s2: float
    drag_torque_coeff_n_m_s2: float
    arm_length_m: float
    thrust_to_weight: float
    rotor_speed_min_rad_s: float
    motor_time_constant_s: float
    rotor_speed_max_rad_s: float = field(init=False)
    """Ω_max such that four rotors at full speed lift ``thrust_to_weight`` times the weight (derived;
    stored because allocation needs it at every step)."""

    def __post_init__(self) -> None:
        w_max = math.sqrt(self.thrust_to_weight * self.weight_n / (4.0 * self.thrust_coeff_n_s2))
        object.__setattr__(self, "rotor_speed_max_rad_s", w_max)

    @property
    def weight_n(self) -> float:
        return self.mass_kg * self.gravity_m_s2

    @property
    def hover_rotor_speed_rad_s(self) -> float:
        return math.sqrt(self.weight_n / (4.0 * self.thrust_coeff_n_s2))

    @property
    def thrust_max_n(self) -> float:
        return 4.0 * self.thrust_coeff_n_s2 * self.rotor_speed_max_rad_s**2

    @property
    def thrust_min_n(self) -> float:
        return 4.0 * self.thrust_coeff_n_s2 * self.rotor_speed_min_rad_s**2

    @property
    def torque_max_flu_nm(self) -> Vec3:
        """Full-scale torques: one rotor pair at Ω_max against the other at Ω_min (roll, pitch), and all
        four rotors split between the two spin directions likewise (yaw). Used to normalise torques on
        MAVLink's actuator-control interface; reachable only at mid thrust."""
        span = self.thrust_coeff_n_s2 * (self.rotor_speed_max_rad_s**2 - self.rotor_speed_min_rad_s**2)
        yaw = 2.0 * self.drag_torque_coeff_n_m_s2 * (
            self.rotor_speed_max_rad_s**2 - self.rotor_speed_min_rad_s**2)
        return (self.arm_length_m * span, self.arm_length_m * span, yaw)

    def as_config(self) -> dict[str, float | Vec3]:
        """The values config/vehicle.yaml gives (derived fields left out): what a run records."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.init}

    def replace(self, **changes: float) -> "VehicleParams":
        return VehicleParams(**{**self.as_config(), **changes})


@dataclass(frozen=True, slots=True)
class Coefficients:
    """λ1..λ11 and b1..b3 of the paper's eq. 9 (SPEC §2), derived from :class:`VehicleParams`."""

    lam: tuple[float, ...]
    """λ1..λ11, stored at indices 0..10."""
    b: Vec3
    """b1 = l/Ixx, b2 = l/Iyy, b3 = 1/Izz."""

    @classmethod
    def of(cls, p: VehicleParams) -> "Coefficients":
        ixx, iyy, izz = p.inertia_kg_m2
        kax, kay, kaz = p.drag_rotational_n_m_s2
        kdx, kdy, kdz = p.drag_translational_n_s_m
        jr, m = p.rotor_inertia_kg_m2, p.mass_kg
        lam = (
            (iyy - izz) / ixx, -jr / ixx, -kax / ixx,
            (izz - ixx) / iyy, jr / iyy, -kay / iyy,
            (ixx - iyy) / izz, -kaz / izz,
            -kdx / m, -kdy / m, -kdz / m,
        )
        return cls(lam=lam, b=(p.arm_length_m / ixx, p.arm_length_m / iyy, 1.0 / izz))


def allocate(p: VehicleParams, thrust_n: float, torque_flu_nm: Vec3) -> tuple[tuple[float, float, float, float], bool]:
    """Rotor speeds (rad/s, rotors 1..4) that produce ``thrust_n`` and ``torque_flu_nm``.

    Returns the speeds clamped to [Ω_min, Ω_max] and whether any clamp was active. When a rotor
    saturates the produced wrench differs from the one asked for; :func:`mix` tells which was produced.
    """
    b, l = p.thrust_coeff_n_s2, p.arm_length_m
    tx, ty, tz = torque_flu_nm
    yaw_split = tz * b / p.drag_torque_coeff_n_m_s2  # (T1 + T3) − (T2 + T4)
    s13 = 0.5 * (thrust_n + yaw_split)
    s24 = 0.5 * (thrust_n - yaw_split)
    forces = (0.5 * (s13 + tx / l), 0.5 * (s24 + ty / l), 0.5 * (s13 - tx / l), 0.5 * (s24 - ty / l))
    lo, hi = p.rotor_speed_min_rad_s, p.rotor_speed_max_rad_s
    f_lo, f_hi = b * lo * lo, b * hi * hi
    speeds = []
    clamped = False
    for f in forces:
        if f < f_lo:
            w, clamped = lo, True
        elif f > f_hi:
            w, clamped = hi, True
        else:
            w = math.sqrt(f / b)
        speeds.append(w)
    return (speeds[0], speeds[1], speeds[2], speeds[3]), clamped


def mix(p: VehicleParams, omega_rad_s: tuple[float, float, float, float]) -> tuple[float, Vec3, float]:
    """Thrust (N), body torques (N m) and residual rotor speed Ω̄ (rad/s) of rotor speeds 1..4."""
    w1, w2, w3, w4 = omega_rad_s
    b, l, cd = p.thrust_coeff_n_s2, p.arm_length_m, p.drag_torque_coeff_n_m_s2
    s1, s2, s3, s4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
    return (
        b * (s1 + s2 + s3 + s4),
        (l * b * (s1 - s3), l * b * (s2 - s4), cd * (s1 - s2 + s3 - s4)),
        w1 - w2 + w3 - w4,
    )
