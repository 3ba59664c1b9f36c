"""States, references and commands exchanged by the plant, the controllers and the MAVLink shell.

Everything here is in the paper's frame (SPEC §1): world NWU, body FLU, ZYX Euler angles.
Conversions to MAVLink's NED/FRD happen only in :mod:`quadfo_mav.frames`.
"""
from __future__ import annotations

from dataclasses import dataclass

Vec3 = tuple[float, float, float]

ZERO3: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class VehicleState:
    """What a controller knows about the vehicle at time ``t_s`` (vehicle time, never wall time)."""

    t_s: float
    pos_nwu_m: Vec3
    vel_nwu_m_s: Vec3
    euler_rad: Vec3
    """Roll φ, pitch θ, yaw ψ (ZYX, NWU/FLU)."""
    euler_rate_rad_s: Vec3
    """φ̇, θ̇, ψ̇: the paper's model is written in Euler-angle rates, not body rates."""
    rotor_residual_rad_s: float = 0.0
    """Ω̄ = Ω1 − Ω2 + Ω3 − Ω4 for the gyroscopic term; 0 when the vehicle does not report rotor speeds."""

    def as_y(self) -> tuple[float, ...]:
        """The paper's state vector y1..y12 = φ, φ̇, θ, θ̇, ψ, ψ̇, x, ẋ, y, ẏ, z, ż."""
        (phi, theta, psi), (dphi, dtheta, dpsi) = self.euler_rad, self.euler_rate_rad_s
        (x, y, z), (vx, vy, vz) = self.pos_nwu_m, self.vel_nwu_m_s
        return (phi, dphi, theta, dtheta, psi, dpsi, x, vx, y, vy, z, vz)


@dataclass(frozen=True, slots=True)
class Reference:
    """Desired position (with its first two derivatives) and yaw at time ``t_s``."""

    t_s: float
    pos_nwu_m: Vec3
    vel_nwu_m_s: Vec3 = ZERO3
    acc_nwu_m_s2: Vec3 = ZERO3
    yaw_rad: float = 0.0
    yaw_rate_rad_s: float = 0.0
    yaw_acc_rad_s2: float = 0.0


# Bits of Command.saturation: which limit shaped the command at this tick.
SAT_TILT = 1
"""The attitude reference was clamped to the maximum tilt."""
SAT_THRUST = 2
"""Total thrust was clamped to the rotors' range."""
SAT_VERTICAL = 4
"""The vertical specific force Uc was raised to its positive minimum."""
SAT_TORQUE = 8
"""Torques were clamped to what the rotors can produce at this thrust."""
SAT_ROTOR = 16
"""A rotor speed was clamped by the allocation, so the produced wrench differs from the command. Set by
the shell that allocates (simulation, SITL), not by controllers."""
SAT_NAMES = {SAT_TILT: "tilt", SAT_THRUST: "thrust", SAT_VERTICAL: "vertical", SAT_TORQUE: "torque", SAT_ROTOR: "rotor"}


@dataclass(frozen=True, slots=True)
class Command:
    """A controller's output: total thrust and body torques, plus the attitude setpoint it tracked.

    ``torque_flu_nm`` are physical torques: (l(T1 − T3), l(T2 − T4), τψ); the paper's roll and pitch
    inputs τφ, τθ are the thrust differences, i.e. these divided by the arm length.
    An autopilot that takes attitude setpoints uses ``thrust_n`` and ``euler_sp_rad`` only.
    """

    t_s: float
    thrust_n: float
    torque_flu_nm: Vec3
    euler_sp_rad: Vec3
    euler_rate_sp_rad_s: Vec3 = ZERO3
    saturation: int = 0
    """Bitwise OR of the SAT_* flags active at this tick."""


@dataclass(frozen=True, slots=True)
class ControlOutput:
    """One controller tick: the command and the internals a run records (order x, y, z, φ, θ, ψ)."""

    command: Command
    error: tuple[float, float, float, float, float, float]
    sigma: tuple[float, float, float, float, float, float]
    """Sliding variables; zeros for controllers without one (PID)."""
