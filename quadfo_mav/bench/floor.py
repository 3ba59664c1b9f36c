"""The floor: one plain-Python RK4 step of a quadrotor's rigid body, the yardstick of every speed figure.

Machines differ about 2.5× between sessions, and the load of a shared machine changes within one run. A
figure divided by the floor measured in the same run, just before and after the figure's own section, compares
across machines and loads far better than the figure alone. ``quadfo-mav bench`` gives every speed figure
both ways: absolute, and in **floor steps** (the figure's wall time per item / the floor's µs per step).
A whole-loop figure in × real time is first turned into the wall time of one simulated 1 ms step
(``1000 / rtf`` µs), so "in-process 30× real time" with a 7 µs floor is 4.8 floor steps per step, and a
campaign's aggregate figure over several cores (or vectorised) can fall below one floor step.

The step, fixed here so that the yardstick does not move when the project's plant does: classic RK4 (four
derivative evaluations) of the 12-state rigid body (position and velocity in an inertial frame, roll,
pitch, yaw, body rates) under collective thrust and three body torques, in plain floats with ``math``, as a
from-scratch pure-Python simulator would write it. No rotor lag, drag or ground contact (our plant has
them and costs more).
"""
from __future__ import annotations

import math

from .timing import items_for, time_blocks

MASS_KG, G = 2.0, 9.81
IXX, IYY, IZZ = 0.0217, 0.0217, 0.04
DT_S = 1e-3


def _deriv(x, u):
    """d/dt of (x, y, z, vx, vy, vz, phi, theta, psi, p, q, r) under u = (thrust N, tau_x, tau_y, tau_z N m)."""
    _, _, _, vx, vy, vz, phi, th, psi, p, q, r = x
    f, tx, ty, tz = u
    cph, sph, cth, sth, cps, sps = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
    a = f / MASS_KG
    ax = a * (cph * sth * cps + sph * sps)
    ay = a * (cph * sth * sps - sph * cps)
    az = a * cph * cth - G
    tth = sth / cth
    dphi = p + (q * sph + r * cph) * tth
    dth = q * cph - r * sph
    dpsi = (q * sph + r * cph) / cth
    dp = (tx + (IYY - IZZ) * q * r) / IXX
    dq = (ty + (IZZ - IXX) * p * r) / IYY
    dr = (tz + (IXX - IYY) * p * q) / IZZ
    return (vx, vy, vz, ax, ay, az, dphi, dth, dpsi, dp, dq, dr)


def rk4_step(x, u, dt=DT_S):
    """One RK4 step of :func:`_deriv` (sequences of floats in, a list out)."""
    k1 = _deriv(x, u)
    h = 0.5 * dt
    k2 = _deriv([a + h * b for a, b in zip(x, k1)], u)
    k3 = _deriv([a + h * b for a, b in zip(x, k2)], u)
    k4 = _deriv([a + dt * b for a, b in zip(x, k3)], u)
    s = dt / 6.0
    return [a + s * (b + 2.0 * (c + e) + f) for a, b, c, e, f in zip(x, k1, k2, k3, k4)]


X0 = (0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.01, -0.02, 0.3, 0.0, 0.0, 0.0)
U_HOVER = (MASS_KG * G * 1.001, 1e-4, -1e-4, 2e-5)


def _block(n: int):
    def run():
        x, u, step = X0, U_HOVER, rk4_step
        for _ in range(n):
            x = step(x, u)
        return x
    return run


def measure(repeats: int = 7, target_s: float = 0.02) -> dict:
    """µs per floor step: median over ``repeats`` blocks of about ``target_s`` each, with its spread."""
    n = items_for(_block, target_s, start=256)
    t = time_blocks(_block(n), n, repeats, "plain-Python RK4 step of a 12-state quadrotor rigid body (floats, math)")
    rec = t.summary()
    rec["us_per_step"] = rec["wall"]["median"]
    rec["rtf_at_1khz"] = float(f"{1000.0 / rec['wall']['median']:.4g}")
    return rec


def ratio(figure_us: float | None, floor_us: float | None) -> float | None:
    """Floor steps: a wall time per item (µs) divided by the floor's µs per step."""
    if figure_us is None or not floor_us:
        return None
    return float(f"{figure_us / floor_us:.4g}")


def rtf_ratio(rtf: float | None, floor_us: float | None, step_s: float = DT_S) -> float | None:
    """Floor steps per simulated step of a loop running at ``rtf`` × real time with ``step_s`` steps."""
    if not rtf or not floor_us:
        return None
    return ratio(step_s * 1e6 / rtf, floor_us)
