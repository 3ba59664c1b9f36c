"""One step of a sensing regime: true state in, estimate out. Pure functions on arrays with a leading batch axis
(N flights), the same for the bundled SITL (N = 1), the in-process simulation and the batch engine.

Every step draws one (N, :data:`NOISE_COLUMNS`) block of standard normals from the caller's
``numpy.random.Generator`` (whatever is due), so a seed fixes the whole sensor history.

``gps`` step, at the profile's ``estimator_rate_hz`` (dt):

1. IMU: accelerometer (bias + white noise) from the true acceleration over the last step; gyro rates (bias +
   white noise of the autopilot's low-passed gyro) for the published rates.
2. Attitude: the complementary filter's error (:func:`~.estimator.attitude_error_step`); estimate = truth + δθ.
3. Prediction: the measured specific force rotated by the *estimated* attitude, gravity removed.
4. GPS (every 1/rate_hz): position and velocity fused; the first fix initialises the filter.
5. Barometer (every 1/rate_hz): height + Gauss–Markov drift + noise, fused on z.

Height as EKF2 >= 1.14 does it (``EKF2_HGT_REF``, ``filter.height_reference``): the reference sensor (GNSS by
default) is fused as it is; the other one through a bias of its own (:func:`~.estimator.bias_fuse`, EKF2's
``controlBaroHeightFusion`` / ``controlGnssHeightFusion``): its bias is set from its first sample, observed as
(sensor − estimated height) at every sample, and the sensor is fused with the bias removed and the bias variance
added. A drifting barometer then moves its bias rather than the estimate.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .estimator import (POS, VEL, KalmanState, attitude_error_step, bias_fuse, bias_predict, kf_init, kf_predict,
                        kf_update)
from .profiles import GpsProfile, MocapProfile
from .sensors import accelerometer, baro, gauss_markov, gps, gyro, mocap, rotation_body_to_world

NOISE_COLUMNS = 20
"""Standard normals drawn per flight per step: accel 3, gyro 3, attitude reference 3, attitude gyro 3, GPS 6,
baro 1, baro drift 1."""


@dataclass
class Estimate:
    """What the vehicle publishes (N, 3) each, NWU/FLU."""

    pos_nwu_m: np.ndarray
    vel_nwu_m_s: np.ndarray
    euler_rad: np.ndarray
    rates_flu_rad_s: np.ndarray


@dataclass
class GpsState:
    """The sensors' hidden state and the estimator's, per flight (leading axis N)."""

    k: int
    """Steps taken (GPS and baro are due on multiples of their periods in steps)."""
    accel_bias_m_s2: np.ndarray
    gyro_bias_rad_s: np.ndarray
    att_bias_rad_s: np.ndarray
    baro_drift_m: np.ndarray
    att_err_rad: np.ndarray
    kf: KalmanState | None
    hgt_bias_m: np.ndarray | None = None
    """(N,) bias of the height sensor that is not the reference (``filter.height_reference``; the barometer's by
    default): None until its first sample."""
    hgt_bias_var_m2: np.ndarray | None = None
    """(N,) its variance."""


def gps_init(rng: np.random.Generator, n: int, profile: GpsProfile) -> GpsState:
    """Turn-on biases drawn from ``rng``; the filter starts at the first GPS fix (the first step)."""
    p = profile
    b = rng.standard_normal((n, 9))
    return GpsState(0, p.imu.accel_bias_sigma_m_s2 * b[:, :3], p.imu.gyro_bias_sigma_rad_s * b[:, 3:6],
                    np.array(p.attitude.residual_gyro_bias_rad_s) * b[:, 6:9], np.zeros(n), np.zeros((n, 3)), None)


def _every(rate_hz: float, est_hz: float) -> int:
    return max(1, int(round(est_hz / rate_hz)))


@functools.lru_cache(maxsize=32)
def _constants(p: GpsProfile) -> dict:
    """What a step of profile ``p`` needs besides the state, computed once per profile (small-array numpy calls
    cost more than their arithmetic at N = 1)."""
    a, f, gm, bm = p.attitude, p.filter, p.gps, p.baro
    return {
        "acc_sigma": np.array(p.imu.accel_noise_m_s2_rt_hz) * np.sqrt(p.estimator_rate_hz),
        "gyro_sigma": np.array(p.imu.gyro_noise_rad_s_rt_hz) * np.sqrt(p.estimator_rate_hz),
        "rate_sigma": np.array(p.imu.published_rate_noise_rad_s),
        "tau": np.array([a.tilt_time_constant_s, a.tilt_time_constant_s, a.heading_time_constant_s]),
        "ref": np.array([a.tilt_reference_noise_rad, a.tilt_reference_noise_rad, a.heading_reference_noise_rad]),
        "gps_every": _every(gm.rate_hz, p.estimator_rate_hz), "baro_every": _every(bm.rate_hz, p.estimator_rate_hz),
        "gps_pos_sigma": np.array(gm.pos_noise_m),
        "gps_vel_sigma": np.array(gm.vel_noise_m_s),
        "r_pos": np.array([f.gps_pos_h_m, f.gps_pos_h_m, f.gps_pos_v_m]) ** 2,
        "r_pos_h": np.array([f.gps_pos_h_m ** 2, f.gps_pos_h_m ** 2, np.inf]),
        "r_vel": np.array([f.gps_vel_m_s, f.gps_vel_m_s, f.gps_vel_v_m_s]) ** 2,
        "r_baro": f.baro_m ** 2,
        "r_gps_z": f.gps_pos_v_m ** 2,
        "gnss_ref": f.height_reference == "gnss",
    }


def _fuse_height(kf: KalmanState, z_m: np.ndarray, var_m2: float, reference: bool, bias: np.ndarray | None,
                 bias_var: np.ndarray | None) -> tuple[KalmanState, np.ndarray | None, np.ndarray | None]:
    """Fuse one height measurement (N,): directly for the reference sensor; otherwise as EKF2 fuses a
    non-reference height source, through its bias (set from the first sample: the sensor then agrees with
    the estimate), the bias observed before the filter is corrected (EKF2's order)."""
    meas = np.zeros((z_m.shape[0], 3))
    if reference:
        meas[:, 2] = z_m
        return kf_update(kf, POS, meas, np.array([np.inf, np.inf, var_m2])), bias, bias_var
    h, p_hh = kf.x[:, 2, POS], kf.P[:, 2, POS, POS]
    if bias is None:
        bias, bias_var = z_m - h, np.full(z_m.shape, 1e-8)
    meas[:, 2] = z_m - bias
    var = np.full((z_m.shape[0], 3), np.inf)
    var[:, 2] = var_m2 + bias_var
    bias, bias_var = bias_fuse(bias, bias_var, z_m - h, var_m2 + p_hh, var_m2)
    return kf_update(kf, POS, meas, var), bias, bias_var


def gps_step(state: GpsState, rng: np.random.Generator, profile: GpsProfile, pos_nwu_m: np.ndarray,
             vel_nwu_m_s: np.ndarray, acc_nwu_m_s2: np.ndarray, euler_rad: np.ndarray, rates_flu_rad_s: np.ndarray,
             gravity_m_s2: float) -> tuple[GpsState, Estimate]:
    """One estimator step (dt = 1 / ``profile.estimator_rate_hz``) on the true state (N, 3 each;
    ``acc_nwu_m_s2``: the true world acceleration over the step, e.g. Δv / dt). Returns the new state and the
    estimate.

    The measured specific force is rotated into the world by the estimated attitude R̂ = R (I + [δθ]×) (δθ small,
    taken in body axes), which costs one rotation matrix per step instead of two."""
    p, c = profile, _constants(profile)
    dt = p.dt_s
    n = pos_nwu_m.shape[0]
    w = rng.standard_normal((n, NOISE_COLUMNS))
    rot = rotation_body_to_world(euler_rad)
    f_meas = accelerometer(acc_nwu_m_s2, rot, state.accel_bias_m_s2, c["acc_sigma"], w[:, 0:3], gravity_m_s2)
    rates = gyro(rates_flu_rad_s, state.gyro_bias_rad_s, c["rate_sigma"], w[:, 3:6])
    att_err = attitude_error_step(state.att_err_rad, state.att_bias_rad_s, c["tau"], c["ref"], c["gyro_sigma"], dt,
                                  w[:, 6:9], w[:, 9:12])
    euler_est = euler_rad + att_err
    euler_est[:, 2] = (euler_est[:, 2] + np.pi) % (2 * np.pi) - np.pi
    f_est = f_meas + np.cross(att_err, f_meas)
    acc_meas = (rot @ f_est[:, :, None])[:, :, 0]
    acc_meas[:, 2] -= gravity_m_s2

    f = p.filter
    kf, bias, bias_var = state.kf, state.hgt_bias_m, state.hgt_bias_var_m2
    gnss_ref = c["gnss_ref"]
    if kf is not None:
        kf = kf_predict(kf, acc_meas, dt, f.accel_process_noise_m_s2_rt_hz, f.accel_bias_process_noise_m_s3_rt_hz)
    if bias_var is not None:
        bias_var = bias_predict(bias_var, f.height_bias_nsd_m_s_rt_hz, dt, c["r_baro" if gnss_ref else "r_gps_z"])
    if state.k % c["gps_every"] == 0:
        zp, zv = gps(pos_nwu_m, vel_nwu_m_s, c["gps_pos_sigma"], c["gps_vel_sigma"], w[:, 12:18])
        if kf is None:
            kf = kf_init(zp, zv, c["r_pos"], c["r_vel"], f.accel_bias_init_m_s2 ** 2)
        else:
            kf = kf_update(kf_update(kf, POS, zp, c["r_pos_h"]), VEL, zv, c["r_vel"])
            kf, bias, bias_var = _fuse_height(kf, zp[:, 2], c["r_gps_z"], gnss_ref, bias, bias_var)
    drift = gauss_markov(state.baro_drift_m, p.baro.drift_sigma_m, p.baro.drift_time_constant_s, dt, w[:, 19])
    if state.k % c["baro_every"] == 0:
        kf, bias, bias_var = _fuse_height(kf, baro(pos_nwu_m[:, 2], drift, p.baro.noise_m, w[:, 18]), c["r_baro"],
                                          not gnss_ref, bias, bias_var)
    new = GpsState(state.k + 1, state.accel_bias_m_s2, state.gyro_bias_rad_s, state.att_bias_rad_s, drift, att_err, kf,
                   bias, bias_var)
    return new, Estimate(kf.x[:, :, POS].copy(), kf.x[:, :, VEL].copy(), euler_est, rates)


def mocap_step(rng: np.random.Generator, profile: MocapProfile, pos_nwu_m: np.ndarray, vel_nwu_m_s: np.ndarray,
               euler_rad: np.ndarray, rates_flu_rad_s: np.ndarray) -> Estimate:
    """The ``mocap`` profile's estimate of the true state (N, 3 each): white noise, one (N, 12) draw."""
    w = rng.standard_normal((pos_nwu_m.shape[0], 12))
    return Estimate(*mocap(pos_nwu_m, vel_nwu_m_s, euler_rad, rates_flu_rad_s, profile, w))
