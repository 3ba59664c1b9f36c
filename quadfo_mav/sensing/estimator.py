"""The estimator of the ``gps`` profile: a loosely coupled Kalman filter in the manner of PX4's EKF2, written
as pure NumPy functions on arrays with a leading batch axis (N flights).

Translation: one 3-state filter per world axis, state (position, velocity, acceleration bias), predicted with
the accelerometer's specific force rotated into the world by the *estimated* attitude (the IMU prediction of
EKF2), corrected by GPS position and velocity (10 Hz) and barometric height (z only). The bias state is the
world-frame acceleration offset the accelerometer bias and the tilt error make; EKF2 keeps it in the body
frame with the attitude in one 24-state filter, and this split into axes is what makes it cheap. Batch
shapes: ``x`` (N, 3 axes, 3 states), ``P`` (N, 3, 3, 3).

Attitude: a complementary filter written in its small-angle error form (:func:`attitude_error_step`): the
error δθ (N, 3: roll, pitch, yaw) integrates the gyro's residual bias and white noise and is pulled back toward
the accelerometer-tilt / magnetometer reference (itself noisy) with time constants τ_tilt, τ_heading. That is
the error a gyro-integrating filter with reference corrections has, without running the quaternion algebra
every step; it is not a full attitude Kalman filter.

Height: one height sensor is the reference, GNSS by default, as EKF2's ``EKF2_HGT_REF`` (GNSS since PX4 1.14);
the other gets a bias state of its own, a single-state Kalman filter (EKF2's ``HeightBiasEstimator``,
``src/modules/ekf2/EKF/bias_estimator.cpp``, :func:`bias_predict`, :func:`bias_fuse`). Its measurement is fused
with that bias removed and the bias's variance added, so a barometer that drifts moves its bias, not the height.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

POS, VEL, BIAS = 0, 1, 2


@dataclass
class KalmanState:
    x: np.ndarray
    """(N, 3, 3): per flight, per world axis (x, y, z NWU), the state (position m, velocity m/s, accel bias m/s²)."""
    P: np.ndarray
    """(N, 3, 3, 3): its covariance per axis."""


def kf_init(pos_m: np.ndarray, vel_m_s: np.ndarray, pos_var: np.ndarray, vel_var: np.ndarray,
            bias_var: float) -> KalmanState:
    """Filter state at the first GPS fix: position and velocity from it, zero bias. Variances (3,) per axis."""
    n = pos_m.shape[0]
    x = np.zeros((n, 3, 3))
    x[:, :, POS], x[:, :, VEL] = pos_m, vel_m_s
    P = np.zeros((n, 3, 3, 3))
    P[:, :, POS, POS], P[:, :, VEL, VEL], P[:, :, BIAS, BIAS] = pos_var, vel_var, bias_var
    return KalmanState(x, P)


def kf_predict(s: KalmanState, acc_world_m_s2: np.ndarray, dt_s: float, q_acc: float, q_bias: float) -> KalmanState:
    """IMU prediction over ``dt_s`` with the measured world acceleration (N, 3); ``q_acc`` (m/s²/√Hz) and
    ``q_bias`` (m/s³/√Hz) are the process noise densities on velocity and bias."""
    x = s.x
    a = acc_world_m_s2 - x[:, :, BIAS]
    xn = x.copy()
    xn[:, :, POS] = x[:, :, POS] + x[:, :, VEL] * dt_s + 0.5 * a * dt_s * dt_s
    xn[:, :, VEL] = x[:, :, VEL] + a * dt_s
    F = np.array([[1.0, dt_s, -0.5 * dt_s * dt_s], [0.0, 1.0, -dt_s], [0.0, 0.0, 1.0]])
    P = F @ s.P @ F.T
    P[:, :, VEL, VEL] += q_acc * q_acc * dt_s
    P[:, :, BIAS, BIAS] += q_bias * q_bias * dt_s
    return KalmanState(xn, P)


def kf_update(s: KalmanState, index: int, z: np.ndarray, var: np.ndarray, valid: np.ndarray | None = None) -> KalmanState:
    """Fuse a direct measurement of state ``index`` (POS or VEL) on every axis: ``z`` (N, 3), ``var`` (3,) per axis
    (``inf``: that axis not measured); ``valid`` (N,) bool leaves the other flights unchanged."""
    x, P = s.x, s.P
    S = P[:, :, index, index] + var
    K = P[:, :, :, index] / S[:, :, None]
    if valid is not None:
        K = np.where(valid[:, None, None], K, 0.0)
    innov = z - x[:, :, index]
    xn = x + K * innov[:, :, None]
    Pn = P - K[:, :, :, None] * P[:, :, index, None, :]
    Pn = 0.5 * (Pn + np.swapaxes(Pn, -1, -2))
    return KalmanState(xn, Pn)


def attitude_error_step(err_rad: np.ndarray, residual_bias_rad_s: np.ndarray, tau_s: np.ndarray, ref_noise_rad: np.ndarray,
                        gyro_sigma_rad_s: np.ndarray, dt_s: float, w_ref: np.ndarray, w_gyro: np.ndarray) -> np.ndarray:
    """One step of the complementary filter's error: δθ ← δθ + dt (b + σ_g w_g − (δθ − σ_ref w_ref) / τ).
    Shapes (N, 3); ``tau_s``, ``ref_noise_rad`` and ``gyro_sigma_rad_s`` (3,) (roll, pitch, yaw)."""
    return err_rad + dt_s * (residual_bias_rad_s + gyro_sigma_rad_s * w_gyro - (err_rad - ref_noise_rad * w_ref) / tau_s)


def bias_predict(bias_var_m2: np.ndarray, nsd_m_s_rt_hz: float, dt_s: float, var_max_m2: float) -> np.ndarray:
    """A height sensor's bias variance (N,) after ``dt_s``: a random walk of density ``nsd_m_s_rt_hz`` (EKF2's
    ``baro_bias_nsd`` / ``gps_hgt_bias_nsd``, 0.13 m/s/√Hz), kept in [1e-8, ``var_max_m2``] (EKF2 caps it at the
    sensor's own measurement variance, ``setMaxStateNoise``)."""
    return np.clip(bias_var_m2 + nsd_m_s_rt_hz * nsd_m_s_rt_hz * dt_s, 1e-8, var_max_m2)


def bias_fuse(bias_m: np.ndarray, bias_var_m2: np.ndarray, offset_m: np.ndarray, offset_var_m2: np.ndarray,
              var_max_m2: float, gate_sigma: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
    """Fuse one observation of the bias (N,): ``offset_m`` = the sensor's height − the filter's height, of variance
    ``offset_var_m2`` (the sensor's + the filter's height variance). As EKF2's ``BiasEstimator::fuseBias``: an
    innovation beyond ``gate_sigma`` standard deviations is not fused (EKF2 then boosts the process noise when
    the innovations keep one sign for 10 s; not modelled). Returns (bias, variance)."""
    innov_var = bias_var_m2 + offset_var_m2
    innov = offset_m - bias_m
    k = np.where(innov * innov < gate_sigma * gate_sigma * innov_var, bias_var_m2 / innov_var, 0.0)
    return bias_m + k * innov, np.clip(bias_var_m2 - k * bias_var_m2, 1e-8, var_max_m2)
