"""Frame conversions between the paper's NWU/FLU frame and MAVLink's NED/FRD frame (SPEC §1).

Both pairs are right-handed and related by a rotation of π about x, so every conversion here is its
own inverse. Euler angles are ZYX (yaw ψ, then pitch θ, then roll φ). Quaternions are (w, x, y, z) and
map body-frame vectors into the world frame, which MAVLink calls the "rotation from NED to body FRD".
"""
from __future__ import annotations

import math

from .state import Vec3, VehicleState

Quat = tuple[float, float, float, float]

_MIN_COS_PITCH = 1e-6
_sin, _cos = math.sin, math.cos


def ned_to_nwu(v: Vec3) -> Vec3:
    """A world vector (position, velocity, acceleration) from NED to NWU; also NWU to NED."""
    return (v[0], -v[1], -v[2])


nwu_to_ned = ned_to_nwu
frd_to_flu = ned_to_nwu
"""Body vectors (rates, torques) convert by the same rotation."""
flu_to_frd = ned_to_nwu


def euler_ned_to_nwu(e: Vec3) -> Vec3:
    """ZYX Euler angles (φ, θ, ψ) of a NED/FRD attitude as NWU/FLU angles; also the inverse."""
    return (e[0], -e[1], -e[2])


euler_nwu_to_ned = euler_ned_to_nwu


def wrap_pi(a: float) -> float:
    """An angle in [−π, π)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def euler_to_quat(e: Vec3) -> Quat:
    """Quaternion (w, x, y, z) of ZYX Euler angles, in the same frame pair."""
    hr, hp, hy = 0.5 * e[0], 0.5 * e[1], 0.5 * e[2]
    cr, sr, cp, sp, cy, sy = math.cos(hr), math.sin(hr), math.cos(hp), math.sin(hp), math.cos(hy), math.sin(hy)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def quat_to_euler(q: Quat) -> Vec3:
    """ZYX Euler angles of a quaternion (normalised here; pitch clamped to ±π/2 at the singularity)."""
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 0.0:
        raise ValueError(f"quaternion {q} has no rotation (norm {n})")
    w, x, y, z = w / n, x / n, y / n, z / n
    s = max(-1.0, min(1.0, 2.0 * (w * y - z * x)))
    return (
        math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
        math.asin(s),
        math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)),
    )


def rotate_body_to_world(q: Quat, v: Vec3) -> Vec3:
    """A body-frame vector expressed in the world frame of the attitude ``q`` (normalised here).

    A pure rotation within one frame pair: NED with FRD, or NWU with FLU."""
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    vx, vy, vz = v
    tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)  # t = 2 q⃗ × v
    return (vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx))


def rotate_world_to_body(q: Quat, v: Vec3) -> Vec3:
    """A world-frame vector expressed in the body frame of the attitude ``q``: the inverse rotation."""
    return rotate_body_to_world((q[0], -q[1], -q[2], -q[3]), v)


def quat_ned_to_nwu(q: Quat) -> Quat:
    """A NED→FRD attitude quaternion as the NWU→FLU one; also the inverse."""
    return (q[0], q[1], -q[2], -q[3])


quat_nwu_to_ned = quat_ned_to_nwu


def body_rates_to_euler_rates(e: Vec3, rates: Vec3) -> Vec3:
    """(φ̇, θ̇, ψ̇) from body rates (p, q, r), both in one frame pair (FRD with NED angles, or FLU with NWU)."""
    phi, theta = e[0], e[1]
    sphi, cphi = _sin(phi), _cos(phi)
    cth = _cos(theta)
    if not abs(cth) >= _MIN_COS_PITCH:  # pitch at ±90° (or NaN): keep the sign, bound the division
        cth = math.copysign(_MIN_COS_PITCH, cth)
    p, q, r = rates
    a = q * sphi + r * cphi
    return (p + a * _sin(theta) / cth, q * cphi - r * sphi, a / cth)


def euler_rates_to_body_rates(e: Vec3, de: Vec3) -> Vec3:
    """Body rates (p, q, r) from Euler-angle rates (φ̇, θ̇, ψ̇), in one frame pair."""
    sphi, cphi, sth, cth = math.sin(e[0]), math.cos(e[0]), math.sin(e[1]), math.cos(e[1])
    return (de[0] - de[2] * sth, de[1] * cphi + de[2] * sphi * cth, -de[1] * sphi + de[2] * cphi * cth)


def state_from_ned(t_s: float, pos_ned_m: Vec3, vel_ned_m_s: Vec3, euler_ned_rad: Vec3, rates_frd_rad_s: Vec3,
                   rotor_residual_rad_s: float = 0.0) -> VehicleState:
    """The controller's state from what MAVLink reports (LOCAL_POSITION_NED, ATTITUDE).

    Runs once per tick of the offboard client: the sign flips of :func:`ned_to_nwu`, :func:`euler_ned_to_nwu`
    and :func:`frd_to_flu` are written out here instead of three calls."""
    p, v, e, w = pos_ned_m, vel_ned_m_s, euler_ned_rad, rates_frd_rad_s
    euler = (e[0], -e[1], -e[2])
    return VehicleState(t_s, (p[0], -p[1], -p[2]), (v[0], -v[1], -v[2]), euler,
                        body_rates_to_euler_rates(euler, (w[0], -w[1], -w[2])), rotor_residual_rad_s)


def state_to_ned(s: VehicleState) -> tuple[Vec3, Vec3, Vec3, Vec3]:
    """(pos_ned_m, vel_ned_m_s, euler_ned_rad, rates_frd_rad_s) of a state, as MAVLink publishes them."""
    rates_flu = euler_rates_to_body_rates(s.euler_rad, s.euler_rate_rad_s)
    return (nwu_to_ned(s.pos_nwu_m), nwu_to_ned(s.vel_nwu_m_s), euler_nwu_to_ned(s.euler_rad), flu_to_frd(rates_flu))
