"""Sensor models: the measurements a vehicle's estimator gets from its true state. Pure NumPy functions on
arrays with a leading batch axis (N flights); frames are the paper's (world NWU, body FLU, ZYX Euler).

Noise comes in as standard normal draws (``w``) that the caller takes from its seeded
``numpy.random.Generator``, so that what is drawn never depends on which sensor is due (one draw per
step of the pipeline, :mod:`quadfo_mav.sensing.pipeline`).
"""
from __future__ import annotations

import math

import numpy as np

UP = np.array([0.0, 0.0, 1.0])


def rotation_body_to_world(euler_rad: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices R = Rz(ψ) Ry(θ) Rx(φ) of (N, 3) ZYX Euler angles (body → world)."""
    e = np.asarray(euler_rad, float)
    cr, sr = np.cos(e[:, 0]), np.sin(e[:, 0])
    cp, sp = np.cos(e[:, 1]), np.sin(e[:, 1])
    cy, sy = np.cos(e[:, 2]), np.sin(e[:, 2])
    r = np.empty((e.shape[0], 3, 3))
    r[:, 0, 0] = cy * cp
    r[:, 0, 1] = cy * sp * sr - sy * cr
    r[:, 0, 2] = cy * sp * cr + sy * sr
    r[:, 1, 0] = sy * cp
    r[:, 1, 1] = sy * sp * sr + cy * cr
    r[:, 1, 2] = sy * sp * cr - cy * sr
    r[:, 2, 0] = -sp
    r[:, 2, 1] = cp * sr
    r[:, 2, 2] = cp * cr
    return r


def accelerometer(acc_world_m_s2: np.ndarray, rot_b2w: np.ndarray, bias_m_s2: np.ndarray, noise_sigma_m_s2: np.ndarray,
                  w: np.ndarray, gravity_m_s2: float) -> np.ndarray:
    """(N, 3) measured specific force in the body frame: Rᵀ(a + g ẑ) + bias + σ w, σ (3,) per body axis (a
    simulator's IMU need not be isotropic: PX4 SIH's is not, docs/sensing.md)."""
    f_world = acc_world_m_s2 + gravity_m_s2 * UP
    return (f_world[:, None, :] @ rot_b2w)[:, 0, :] + bias_m_s2 + noise_sigma_m_s2 * w


def gyro(rates_flu_rad_s: np.ndarray, bias_rad_s: np.ndarray, noise_sigma_rad_s: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(N, 3) measured body rates: true + bias + σ w, σ (3,) per body axis."""
    return rates_flu_rad_s + bias_rad_s + noise_sigma_rad_s * w


def gps(pos_nwu_m: np.ndarray, vel_nwu_m_s: np.ndarray, pos_sigma_m: np.ndarray, vel_sigma_m_s: np.ndarray,
        w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) GPS position and velocity with white noise; ``w`` (N, 6); sigmas (3,) per world axis."""
    return pos_nwu_m + pos_sigma_m * w[:, :3], vel_nwu_m_s + vel_sigma_m_s * w[:, 3:6]


def baro(height_m: np.ndarray, drift_m: np.ndarray, noise_m: float, w: np.ndarray) -> np.ndarray:
    """(N,) barometric height: true + drift + white noise."""
    return height_m + drift_m + noise_m * w


def gauss_markov(x: np.ndarray, sigma: float, tau_s: float, dt_s: float, w: np.ndarray) -> np.ndarray:
    """One step of a first-order Gauss–Markov process of stationary standard deviation ``sigma`` and correlation
    time ``tau_s`` (exact discretisation)."""
    a = math.exp(-dt_s / tau_s)
    return a * x + (sigma * math.sqrt(1.0 - a * a)) * w


def mocap(pos_nwu_m, vel_nwu_m_s, euler_rad, rates_flu_rad_s, profile, w: np.ndarray):
    """Motion capture: the true state plus white noise of ``profile`` (:class:`~.profiles.MocapProfile`);
    ``w`` (N, 12). Returns (pos, vel, euler, rates), each (N, 3)."""
    p = profile
    e = euler_rad + p.att_noise_rad * w[:, 6:9]
    e[:, 2] = (e[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return (pos_nwu_m + p.pos_noise_m * w[:, :3], vel_nwu_m_s + p.vel_noise_m_s * w[:, 3:6], e,
            rates_flu_rad_s + p.rate_noise_rad_s * w[:, 9:12])
