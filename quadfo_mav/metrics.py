"""Metrics of one flight (SPEC §8), computed from a :class:`~quadfo_mav.timeseries.TimeSeries`.

Works on any series (simulation, SITL, real flight): it needs the state, the references, the attitude
setpoints and the commands; σ is used when present. Integrals use the trapezoid rule on the series' own
time grid (no fixed step assumed).

Errors ``e = y − y_d`` (``TimeSeries.tracking_error``): positions against the position reference, the
angles φ, θ, ψ against the attitude setpoint the controller produced (ψ wrapped).

Per channel (``x, y, z, phi, theta, psi``):

- ``rmse`` = sqrt(∫e² dt / T), ``iae`` = ∫|e| dt, ``ise`` = ∫e² dt, ``itae`` = ∫ t |e| dt over the whole
  series (t from the series' start); ``max_abs_err`` = max |e| after the first ``skip_s`` (1 s).
- Steps. Every channel has one entry per *scenario step* (``step_times_s``: the times at which any
  reference starts to change; lists are aligned across channels). The window of step k runs from t_k to
  the next step (or the end). The step's amplitude ``A_k`` is, for x, y, z and ψ, the reference at the
  end of the window minus the reference just before t_k (before the first sample: the vehicle's own
  value there, i.e. where it started); for φ and θ, whose references are not steps but move because the
  position steps, the largest excursion of the setpoint in the window from its value before t_k.
  A channel "steps" at t_k when |A_k| > ``step_eps`` (1e-9). ``step_amplitude`` lists the A_k.
- ``settling_s`` (2 % band): time from t_k after which |e| stays within 0.02 |A_k| until the window ends;
  ``null`` when the channel does not step at t_k or has not settled by the window's end (settled means: in
  the band for at least the last ``settle_dwell_s`` = 0.5 s of the window; every settling time below too).
  ``settling_abs_s``: the same with the absolute band 1 cm (x, y, z) / 0.01 rad (angles), for every step
  (also when the channel's own reference did not move: then it measures recovery from the coupling).
  0 means the error never left the band.
- ``overshoot``: for x, y, z, ψ, the largest excursion beyond the new reference in the step's direction,
  as a fraction of |A_k| (0.1 = 10 %); ``null`` for non-steps and for φ, θ.
- ``steady_abs_err``: max |e| over the last second of each window (how close it got before the next step).
- ``sigma_settling_s``: time from t_k after which |σ| stays below max(0.02 · peak |σ| in the window,
  ``sigma_abs`` = 1e-3); ``sigma_peak``: that peak; ``sigma_steady``: max |σ| over the window's last second
  (what σ is left at before the next step). ``null`` for controllers without σ (all zeros).

Per control signal (``thrust``, ``tau_phi``, ``tau_theta``, ``tau_psi``: the commanded thrust in N and the
body torques in N m): ``effort`` = ∫u² dt and ``total_variation`` = Σ|u_{k+1} − u_k| (chattering).

``saturation_s``: for each flag of :data:`~quadfo_mav.state.SAT_NAMES` (and ``any``), the
time it was active (sum of the sample intervals that start with the flag set).

``ground_contact_s`` (and ``ground_contact_by_step_s``, per step window): time with z ≤ ``ground_z_m``
(1 mm). The paper's last reference is z = 0: the vehicle then rests on the ground, which holds it level, so
its angle "errors" there compare the setpoint the controller asks for with a vehicle that cannot tilt.
``on_ground_at_step_end``: whether the vehicle was on the ground at the end of each step window. For φ, θ, ψ
also ``max_abs_err_airborne`` and ``iae_airborne``: the same as max_abs_err and IAE over airborne samples.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Sequence

import numpy as np

from .state import SAT_NAMES
from .timeseries import CHANNELS, TimeSeries

CONTROL_SIGNALS = ("thrust", "tau_phi", "tau_theta", "tau_psi")
_ANGLE = {"phi", "theta", "psi"}
_STEP_REF = {"x", "y", "z", "psi"}  # channels whose reference is a step (or a smoothed step)


@dataclass(frozen=True)
class MetricOptions:
    skip_s: float = 1.0
    """max_abs_err ignores the first ``skip_s`` seconds (the initial transient)."""
    band_rel: float = 0.02
    """Relative settling band, fraction of the step amplitude."""
    band_abs_pos_m: float = 0.01
    band_abs_ang_rad: float = 0.01
    sigma_rel: float = 0.02
    """|σ| has settled below sigma_rel × its peak in the window ..."""
    sigma_abs: float = 1e-3
    """... or below this absolute floor, whichever is larger."""
    steady_window_s: float = 1.0
    step_eps: float = 1e-9
    ground_z_m: float = 1e-3
    """Samples with z at or below this height count as ground contact (the plant clamps z to 0)."""
    settle_dwell_s: float = 0.5
    """A settling time counts only if the signal then stays in its band for at least this long before the
    window ends (a signal that oscillates through the band is not "settled" by entering it at the last
    samples); shorter windows need half their length."""


def _trapz(f: np.ndarray, t: np.ndarray) -> float:
    if f.shape[0] < 2:
        return 0.0
    return float(0.5 * np.sum((f[1:] + f[:-1]) * np.diff(t)))


def _settle(t: np.ndarray, mag: np.ndarray, band: float, t0: float, dwell: float) -> float | None:
    """Time from t0 after which ``mag`` stays ≤ band until the end of the (window) arrays, provided it
    stays there for at least ``dwell`` (or half the window, if shorter); else None."""
    out = np.flatnonzero(mag > band)
    if out.size == 0:
        return 0.0
    last = out[-1]
    if last + 1 >= mag.shape[0]:
        return None
    need = min(dwell, 0.5 * float(t[-1] - t[0]))
    if t[-1] - t[last + 1] < need:
        return None
    return float(t[last + 1] - t0)


def _num(x: Any) -> float | None:
    """A JSON-safe number: Python float, ``None`` for NaN/inf/None."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def step_windows(t: np.ndarray, step_times_s: Sequence[float]) -> list[tuple[float, int, int]]:
    """(t_k, first index, end index) of each step's window on the grid ``t``."""
    out = []
    steps = [s for s in step_times_s if t.shape[0] and s < t[-1]]  # a step at the last sample has no window
    for k, s in enumerate(steps):
        i0 = int(np.searchsorted(t, s, side="left"))
        i1 = int(np.searchsorted(t, steps[k + 1], side="left")) if k + 1 < len(steps) else t.shape[0]
        out.append((float(s), i0, max(i1, i0 + 1) if i0 < t.shape[0] else i0))
    return out


def compute_metrics(series: TimeSeries, step_times_s: Sequence[float] | None = None,
                    options: MetricOptions = MetricOptions()) -> dict[str, Any]:
    """The metrics of ``series`` as a JSON-ready dict (see the module docstring for every key).

    ``step_times_s`` defaults to ``series.meta["step_times_s"]`` (or no steps)."""
    o = options
    t = series.t_s
    n = len(series)
    steps = list(series.meta.get("step_times_s", []) if step_times_s is None else step_times_s)
    windows = step_windows(t, steps)
    out: dict[str, Any] = {
        "samples": n,
        "duration_s": _num(t[-1] - t[0]) if n else 0.0,
        "diverged_at_s": _num(series.meta.get("diverged_at_s")),
        "step_times_s": [w[0] for w in windows],
    }
    if n == 0:
        return out
    e_all = series.tracking_error
    refs = np.column_stack([series.ref_pos_nwu_m, series.euler_sp_rad[:, :2], series.ref_yaw_rad])
    ys = np.column_stack([series.pos_nwu_m, series.euler_rad])
    sig = series.sigma
    has_sigma = sig is not None and bool(np.any(sig != 0.0))
    span = float(t[-1] - t[0])
    after = t >= t[0] + o.skip_s
    airborne = series.pos_nwu_m[:, 2] > o.ground_z_m

    for c, name in enumerate(CHANNELS):
        e = e_all[:, c]
        ae = np.abs(e)
        ise = _trapz(e * e, t)
        m: dict[str, Any] = {
            "rmse": _num(math.sqrt(ise / span) if span > 0 else abs(e[0])),
            "iae": _num(_trapz(ae, t)),
            "ise": _num(ise),
            "itae": _num(_trapz((t - t[0]) * ae, t)),
            "max_abs_err": _num(ae[after].max()) if after.any() else None,
        }
        if name in _ANGLE:  # the same without ground contact (where the ground holds the vehicle level)
            air = after & airborne
            m["max_abs_err_airborne"] = _num(ae[air].max()) if air.any() else None
            m["iae_airborne"] = _num(_trapz(np.where(airborne, ae, 0.0), t))
        r, y = refs[:, c], ys[:, c]
        band_abs = o.band_abs_ang_rad if name in _ANGLE else o.band_abs_pos_m
        amps, settling, settling_abs, overshoot, steady, s_settle, s_peak, s_steady = [], [], [], [], [], [], [], []
        for tk, i0, i1 in windows:
            before = r[i0 - 1] if i0 > 0 else y[0]
            tw, ew, rw = t[i0:i1], ae[i0:i1], r[i0:i1]
            if name in _STEP_REF:
                amp = float(rw[-1] - before)
            else:
                dev = rw - before
                amp = float(dev[np.argmax(np.abs(dev))])
            is_step = abs(amp) > o.step_eps
            amps.append(_num(amp))
            settling.append(_settle(tw, ew, o.band_rel * abs(amp), tk, o.settle_dwell_s) if is_step else None)
            settling_abs.append(_settle(tw, ew, band_abs, tk, o.settle_dwell_s))
            if is_step and name in _STEP_REF:
                beyond = np.sign(amp) * (y[i0:i1] - rw[-1])
                overshoot.append(_num(max(0.0, float(beyond.max())) / abs(amp)))
            else:
                overshoot.append(None)
            last = tw >= tw[-1] - o.steady_window_s
            steady.append(_num(ew[last].max()))
            if has_sigma:
                sw = np.abs(sig[i0:i1, c])
                peak = float(sw.max())
                s_peak.append(_num(peak))
                s_settle.append(_settle(tw, sw, max(o.sigma_rel * peak, o.sigma_abs), tk, o.settle_dwell_s))
                s_steady.append(_num(sw[last].max()))
            else:
                s_peak.append(None)
                s_settle.append(None)
                s_steady.append(None)
        m.update(step_amplitude=amps, settling_s=settling, settling_abs_s=settling_abs, overshoot=overshoot,
                 steady_abs_err=steady, sigma_settling_s=s_settle, sigma_peak=s_peak,
                 sigma_steady=s_steady)
        out[name] = m

    controls = np.column_stack([series.thrust_n, series.torque_flu_nm])
    for c, name in enumerate(CONTROL_SIGNALS):
        u = controls[:, c]
        out[name] = {"effort": _num(_trapz(u * u, t)),
                     "total_variation": _num(np.sum(np.abs(np.diff(u))))}

    dt = np.diff(t)
    sat = series.saturation[:-1]
    sat_s = {nm: _num(np.sum(dt[(sat & bit) != 0])) for bit, nm in sorted(SAT_NAMES.items())}
    sat_s["any"] = _num(np.sum(dt[sat != 0]))
    out["saturation_s"] = sat_s

    ground = series.pos_nwu_m[:-1, 2] <= o.ground_z_m
    out["ground_contact_s"] = _num(np.sum(dt[ground]))
    out["ground_contact_by_step_s"] = [_num(np.sum(dt[i0:i1][ground[i0:i1]])) for _, i0, i1 in windows]
    out["on_ground_at_step_end"] = [bool(series.pos_nwu_m[i1 - 1, 2] <= o.ground_z_m) for _, i0, i1 in windows]
    if series.landed is not None:  # the land detector's verdict (simulation and flights that record it)
        landed = series.landed != 0
        out["landed_s"] = _num(np.sum(dt[landed[:-1]]))
        out["landed_at_s"] = _num(t[np.argmax(landed)]) if landed.any() else None
    return out


def definitions(options: MetricOptions = MetricOptions()) -> dict[str, Any]:
    """What the metric keys mean, for the ``definitions`` block of metrics.json."""
    return {
        "options": asdict(options),
        "error": "e = y - y_d; x, y, z against the position reference; phi, theta, psi against the attitude "
                 "setpoint the controller produced (psi wrapped to (-pi, pi])",
        "rmse_iae_ise_itae": "over the whole run, trapezoid rule; itae uses t since the run's start",
        "max_abs_err": "max |e| after the first skip_s seconds",
        "steps": "lists have one entry per step_times_s; a step's window ends at the next step or the run's end",
        "amplitude": "x, y, z, psi: reference at the window's end minus reference just before the step (the "
                     "vehicle's value for a step at the first sample); phi, theta: largest setpoint excursion in "
                     "the window from its value before the step",
        "step_amplitude": "the amplitude above, per step (|amplitude| <= step_eps: the channel did not step)",
        "settling_s": "time after the step from which |e| stays within band_rel * |amplitude| until the window "
                      "ends, and for at least settle_dwell_s (or half the window); null if the channel did not "
                      "step or never settled in the window",
        "settling_abs_s": "same with the absolute band band_abs_pos_m / band_abs_ang_rad, for every step",
        "overshoot": "x, y, z, psi: largest excursion past the new reference in the step's direction, fraction of "
                     "|amplitude|; null for non-steps and for phi, theta",
        "steady_abs_err": "max |e| over the last steady_window_s of each window",
        "sigma_settling_s": "time after the step from which |sigma| stays below max(sigma_rel * window peak, "
                            "sigma_abs); null for controllers without sigma",
        "sigma_peak": "max |sigma| in the step's window",
        "sigma_steady": "max |sigma| over the last steady_window_s of the step's window",
        "effort": "integral of u^2 dt (thrust in N, torques in N m)",
        "total_variation": "sum of |u[k+1] - u[k]| (chattering)",
        "saturation_s": "time each saturation flag was active; 'rotor' is the allocation clamping a rotor speed",
        "ground_contact_s": "time with z <= ground_z_m (on the ground: held level, angle errors meaningless); "
                            "ground_contact_by_step_s per step window; on_ground_at_step_end per step",
        "landed": "landed_s: time the land detector had declared the vehicle landed (rotors idle, controller "
                  "frozen: no command, no saturation, angle setpoint = the vehicle's attitude); landed_at_s: first "
                  "such sample (null: never); absent when the source has no land detector",
        "airborne": "max_abs_err_airborne, iae_airborne (angles): over samples with z > ground_z_m only",
        **_truth_definitions(),
    }


def _truth_definitions() -> dict[str, str]:
    from .truth import ESTIMATION_DEFINITIONS

    return dict(ESTIMATION_DEFINITIONS)


def compute_metrics_with_truth(series: TimeSeries, step_times_s: Sequence[float] | None = None,
                               options: MetricOptions = MetricOptions()) -> dict[str, Any]:
    """:func:`compute_metrics` of the series (the state the controller saw), plus, when the series carries the
    true state (``TimeSeries.true_*``), ``on_truth`` (the same metrics on the true state), ``estimation``
    (estimate − truth per axis, :func:`quadfo_mav.truth.estimation_error`) and ``offset_at_start_m``,
    ``truth_reference`` from the series' meta (see :mod:`quadfo_mav.truth`)."""
    out = compute_metrics(series, step_times_s, options)
    if not series.has_truth or len(series) == 0:
        return out
    from .truth import estimation_error

    out["on_truth"] = compute_metrics(series.on_truth(), step_times_s, options)
    out["estimation"] = estimation_error(series.t_s, series.pos_nwu_m, series.true_pos_nwu_m, series.vel_nwu_m_s,
                                         series.true_vel_nwu_m_s, series.euler_rad, series.true_euler_rad)
    off = series.meta.get("truth_offset_at_start_m")
    out["offset_at_start_m"] = None if off is None else [_num(v) for v in off]
    out["truth_reference"] = series.meta.get("truth_reference")
    return out
