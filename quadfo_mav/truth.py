"""Ground truth beside the estimate: HIL_STATE_QUATERNION samples in the estimate's frame, and the
estimation error (estimate − truth) per axis. Pure functions on arrays; the link that collects the samples
is :mod:`quadfo_mav.offboard.truth_link`.

Frames. HIL_STATE_QUATERNION gives the true position as latitude/longitude (degE7) and altitude AMSL (mm),
the attitude as a NED→FRD quaternion and the velocity in NED (cm/s). :func:`geodetic_to_ned` projects it
about a reference point onto the local NED plane (equirectangular, the SITL's own projection; over the
scenario's metres it differs from PX4's azimuthal-equidistant one by far less than a millimetre). The
reference is, in order of preference, the estimator's origin (GPS_GLOBAL_ORIGIN), the home position
(HOME_POSITION, whose local x, y, z are then added), or the first truth sample. degE7 quantises the true
position to 1.1 cm north and ~0.8 cm east (at 47° latitude): a 3 mm RMS floor under every truth position.

Alignment. The scenario flies relative to where the *estimate* says the vehicle stood at the start, so what
the vehicle really did is the true displacement from its true start. :func:`start_offset` takes the mean of
estimate − truth over the last ``window_s`` before the scenario starts (vehicle on the ground, disarmed) and
the truth is shifted by it; that offset (the estimator's error at the start, in the reference frame above;
for PX4 the EKF2 origin is set from a noisy first GPS fix, so it is tens of centimetres) is reported
separately and the errors after it measure the estimate's wander over the flight. Attitude is not shifted.

Time. A sample's ``time_usec`` is the vehicle's time when it is set (the bundled SITL); PX4 SIH sends 0, so
the sample is stamped by its arrival: :func:`vehicle_time_from_arrival` maps the arrival (monotonic clock)
onto vehicle time by interpolating the (arrival, ``time_boot_ms``) pairs of the estimate stream (ATTITUDE)
of the same vehicle. Both come over loopback from one process, so their transport delays cancel to within the
scheduling jitter (under 1 ms of wall time, × the simulation speed-up of vehicle time).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

EARTH_R_M = 6378137.0

TRUTH_COLUMNS = ("time_usec", "lat_e7", "lon_e7", "alt_mm", "q0", "q1", "q2", "q3", "vx_cm_s", "vy_cm_s",
                 "vz_cm_s", "arrival_mono_s")
"""Columns of the raw truth samples (what HIL_STATE_QUATERNION carries, plus its arrival time)."""


@dataclass(frozen=True)
class GeoReference:
    """The point about which geodetic positions are projected, and its position in the estimate's frame."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    source: str
    """'GPS_GLOBAL_ORIGIN', 'HOME_POSITION' or 'first truth sample'."""
    local_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass
class TruthTrack:
    """True state samples in the estimate's local frame (paper frame NWU/FLU, like TimeSeries)."""

    t_s: np.ndarray
    """(N,) vehicle time, s."""
    pos_nwu_m: np.ndarray
    vel_nwu_m_s: np.ndarray
    euler_rad: np.ndarray
    """(N, 3) ZYX Euler angles in NWU/FLU."""
    meta: dict[str, Any] = field(default_factory=dict)


def geodetic_to_ned(lat_deg: np.ndarray, lon_deg: np.ndarray, alt_m: np.ndarray, ref: GeoReference) -> np.ndarray:
    """(N, 3) NED positions (m) of geodetic points, in the frame of ``ref``."""
    lat0 = math.radians(ref.lat_deg)
    n = np.radians(np.asarray(lat_deg, float) - ref.lat_deg) * EARTH_R_M
    e = np.radians(np.asarray(lon_deg, float) - ref.lon_deg) * EARTH_R_M * math.cos(lat0)
    d = -(np.asarray(alt_m, float) - ref.alt_m)
    return np.column_stack([n, e, d]) + np.asarray(ref.local_ned_m, float)


def quat_ned_to_euler_nwu(q: np.ndarray) -> np.ndarray:
    """(N, 3) NWU/FLU ZYX Euler angles of (N, 4) NED→FRD quaternions (w, x, y, z), normalised here."""
    q = np.asarray(q, float)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    phi = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    theta = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    psi = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.column_stack([phi, -theta, -psi])


def vehicle_time_from_arrival(arrival_mono_s: np.ndarray, est_mono_s: np.ndarray, est_stamp_s: np.ndarray) -> np.ndarray:
    """Vehicle time (s) of samples that arrived at ``arrival_mono_s``, by linear interpolation of the estimate
    stream's (arrival, stamp) pairs; NaN outside their span. Stamps that do not increase (duplicates,
    reordering) are left out of the map."""
    em, es = np.asarray(est_mono_s, float), np.asarray(est_stamp_s, float)
    order = np.argsort(em, kind="stable")
    em, es = em[order], es[order]
    keep = np.r_[True, es[1:] > np.maximum.accumulate(es)[:-1]] if es.size else np.zeros(0, bool)
    em, es = em[keep], es[keep]
    a = np.asarray(arrival_mono_s, float)
    if em.size < 2:
        return np.full(a.shape, np.nan)
    t = np.interp(a, em, es)
    t[(a < em[0]) | (a > em[-1])] = np.nan
    return t


def truth_track(samples: np.ndarray, ref: GeoReference, t_s: np.ndarray | None = None) -> TruthTrack:
    """The raw samples (rows of :data:`TRUTH_COLUMNS`) as a :class:`TruthTrack` in ``ref``'s frame.

    ``t_s``: vehicle time of each sample (default: ``time_usec``); rows whose time is not finite are dropped,
    the rest sorted by time (duplicates of one time keep the first)."""
    s = np.asarray(samples, float).reshape(-1, len(TRUTH_COLUMNS))
    t = s[:, 0] * 1e-6 if t_s is None else np.asarray(t_s, float)
    ok = np.isfinite(t) & np.isfinite(s[:, :11]).all(axis=1)
    s, t = s[ok], t[ok]
    order = np.argsort(t, kind="stable")
    s, t = s[order], t[order]
    if t.size:
        first = np.r_[True, np.diff(t) > 0]
        s, t = s[first], t[first]
    ned = geodetic_to_ned(s[:, 1] * 1e-7, s[:, 2] * 1e-7, s[:, 3] * 1e-3, ref)
    vel = s[:, 8:11] * 0.01
    flip = np.array([1.0, -1.0, -1.0])
    return TruthTrack(t_s=t, pos_nwu_m=ned * flip, vel_nwu_m_s=vel * flip,
                      euler_rad=quat_ned_to_euler_nwu(s[:, 4:8]) if len(s) else np.zeros((0, 3)),
                      meta={"reference": ref.source, "reference_lat_lon_alt": [ref.lat_deg, ref.lon_deg, ref.alt_m],
                            "reference_local_ned_m": list(ref.local_ned_m)})


def at_times(track: TruthTrack, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pos, vel, euler) of the track linearly interpolated at ``t_s`` ((M, 3) each; NaN outside the track;
    angles interpolated unwrapped, then wrapped to [−π, π))."""
    t = np.asarray(t_s, float)
    out = []
    for k, a in enumerate((track.pos_nwu_m, track.vel_nwu_m_s, track.euler_rad)):
        if track.t_s.size < 2:
            out.append(np.full((t.size, 3), np.nan))
            continue
        src = np.unwrap(a, axis=0) if k == 2 else a
        col = np.column_stack([np.interp(t, track.t_s, src[:, j]) for j in range(3)])
        if k == 2:
            col = (col + np.pi) % (2 * np.pi) - np.pi
        col[(t < track.t_s[0]) | (t > track.t_s[-1])] = np.nan
        out.append(col)
    return out[0], out[1], out[2]


def start_offset(t_s: np.ndarray, est_pos: np.ndarray, true_pos: np.ndarray, t0_s: float,
                 window_s: float = 1.0) -> np.ndarray | None:
    """Mean of estimate − truth (3,) over the samples in [t0 − window, t0] (the vehicle at rest before the
    scenario), or None when there is none."""
    t = np.asarray(t_s, float)
    m = (t >= t0_s - window_s) & (t <= t0_s)
    d = np.asarray(est_pos, float)[m] - np.asarray(true_pos, float)[m]
    d = d[np.isfinite(d).all(axis=1)]
    return d.mean(axis=0) if len(d) else None


def correlation_time(err: np.ndarray, dt_s: float) -> float | None:
    """The dominant time constant of an error signal (s): the first lag at which its autocorrelation (mean
    removed) falls below 1/e, linearly interpolated. None for a constant signal or one that stays correlated
    past a third of its length (the estimate is then the signal's own duration scale, not a time constant)."""
    e = np.asarray(err, float)
    e = e[np.isfinite(e)]
    n = e.size
    if n < 8:
        return None
    e = e - e.mean()
    var = float(e @ e)
    if not var > 0.0:
        return None
    nfft = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(e, nfft)
    acf = np.fft.irfft(f * np.conj(f), nfft)[: n // 3] / var
    below = np.flatnonzero(acf < math.exp(-1.0))
    if below.size == 0:
        return None
    k = int(below[0])
    a0, a1 = acf[k - 1], acf[k]
    frac = (a0 - math.exp(-1.0)) / (a0 - a1) if a0 != a1 else 0.0
    return float((k - 1 + frac) * dt_s)


def _num(x: Any) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def estimation_error(t_s: np.ndarray, est_pos: np.ndarray, true_pos: np.ndarray, est_vel: np.ndarray | None = None,
                     true_vel: np.ndarray | None = None, est_euler: np.ndarray | None = None,
                     true_euler: np.ndarray | None = None) -> dict[str, Any]:
    """Estimation error (estimate − truth) statistics per axis, JSON-ready.

    For x, y, z (m), vx, vy, vz (m/s) and φ, θ, ψ (rad, wrapped): ``rms``, ``mean``, ``std``, ``max_abs``,
    ``tau_s`` (:func:`correlation_time`, on the uniform grid of ``t_s``' median step; samples with a NaN on either
    side are left out)."""
    t = np.asarray(t_s, float)
    out: dict[str, Any] = {"samples": int(t.size)}
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    groups = [(("x", "y", "z"), est_pos, true_pos, False), (("vx", "vy", "vz"), est_vel, true_vel, False),
              (("phi", "theta", "psi"), est_euler, true_euler, True)]
    for names, est, true, angle in groups:
        if est is None or true is None:
            continue
        d = np.asarray(est, float) - np.asarray(true, float)
        if angle:
            d = (d + np.pi) % (2 * np.pi) - np.pi
        for j, nm in enumerate(names):
            e = d[:, j]
            ok = np.isfinite(e)
            if not ok.any():
                out[nm] = None
                continue
            ev = e[ok]
            tau = None
            if dt > 0 and t.size > 1:
                grid = np.arange(t[ok][0], t[ok][-1], dt)
                tau = correlation_time(np.interp(grid, t[ok], ev), dt) if grid.size > 8 else None
            out[nm] = {"rms": _num(np.sqrt(np.mean(ev * ev))), "mean": _num(ev.mean()), "std": _num(ev.std()),
                       "max_abs": _num(np.abs(ev).max()), "tau_s": _num(tau)}
    return out


ESTIMATION_DEFINITIONS = {
    "estimation": "estimate - truth per axis over the scenario's samples: x, y, z (m, truth shifted by "
                  "offset_at_start_m), vx, vy, vz (m/s), phi, theta, psi (rad, wrapped); rms includes the mean; "
                  "tau_s: first lag where the autocorrelation (mean removed) falls below 1/e (null: correlated past a "
                  "third of the run)",
    "offset_at_start_m": "mean estimate - truth (x, y, z, NWU) over the last second before the scenario started, in "
                         "the truth reference frame (truth_reference); removed from the truth before the other errors",
    "on_truth": "the tracking metrics recomputed with the true state in place of the estimate (what the vehicle "
                "really did; the scenario is relative to the estimated start, the truth shifted by offset_at_start_m)",
}
