"""The objective of ``quadfo-mav tune``: per-flight metrics (SPEC §8, :mod:`quadfo_mav.metrics`) → one cost per
flight → one robust score per gain set.

Per flight (weights in ``config/tuning.yaml`` ``objective``), every term per second of flight so that scores
of different flight lengths compare::

    J = w_pos IAE_pos / T + w_att IAE_att / T + w_tv TV_torque / T + w_sat t_sat / T
        + P (1 + (T − t_flown) / T)   if the flight diverged or its position error left excursion_m

IAE_pos sums x, y, z; IAE_att sums φ, θ, ψ over airborne samples (against the controller's own setpoint);
TV_torque sums each axis's total variation over the vehicle's full-scale torque on that axis (chattering,
comparable across vehicles); t_sat is the time with any saturation flag. Over the sample the score is the
CVaR (the mean of the worst ``1 − cvar_level`` share of flights, at least one), the worst flight, or the mean.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

METRICS = ("iae_pos", "iae_att", "tv_torque_fs", "saturation_s", "max_pos_err_m", "flown_s", "duration_s",
           "diverged")
"""Columns of the per-(gain set, sample) metrics array an evaluator returns (units: m s, rad s, full scales,
s, m, s, s, 0/1)."""
COL = {k: i for i, k in enumerate(METRICS)}


def flight_metrics(m: Mapping[str, Any], torque_full_scale: tuple[float, float, float], duration_s: float,
                   diverged: bool) -> np.ndarray:
    """The METRICS row of one flight from its :func:`~quadfo_mav.metrics.compute_metrics` document (of
    :func:`scored`'s series)."""
    if not m.get("samples"):
        return np.array([0.0, 0.0, 0.0, 0.0, math.inf, 0.0, duration_s, 1.0])

    def num(x):
        return 0.0 if x is None else float(x)
    iae_pos = sum(num(m[c]["iae"]) for c in ("x", "y", "z"))
    iae_att = sum(num(m[c].get("iae_airborne", m[c]["iae"])) for c in ("phi", "theta", "psi"))
    tv = sum(num(m[s]["total_variation"]) / f for s, f in zip(("tau_phi", "tau_theta", "tau_psi"), torque_full_scale))
    sat = num(m["saturation_s"]["any"])
    err = max(num(m[c]["max_abs_err"]) for c in ("x", "y", "z"))
    flown = float(m["duration_s"]) if "duration_s" in m else duration_s
    return np.array([iae_pos, iae_att, tv, sat, err, flown, duration_s, 1.0 if diverged else 0.0])


def scored(series):
    """The series a flight is scored on: a sensed flight's (mocap, gps) true state, what the vehicle did, not the
    estimate it flew (on which a controller that follows its estimator's wander would look perfect)."""
    return series.on_truth() if series.has_truth and len(series) else series


def flight_costs(metrics: np.ndarray, objective: Mapping[str, Any]) -> np.ndarray:
    """Cost of every flight: ``metrics[..., METRICS]`` → ``[...]`` (see the module docstring)."""
    w = objective["weights"]
    T = metrics[..., COL["duration_s"]]
    cost = (w["iae_pos"] * metrics[..., COL["iae_pos"]] + w["iae_att"] * metrics[..., COL["iae_att"]]
            + w["tv_torque"] * metrics[..., COL["tv_torque_fs"]]
            + w["saturation"] * metrics[..., COL["saturation_s"]]) / T
    failed = (metrics[..., COL["diverged"]] > 0) | ~(metrics[..., COL["max_pos_err_m"]] <= objective["excursion_m"])
    lost = np.clip((T - metrics[..., COL["flown_s"]]) / T, 0.0, 1.0)
    cost = np.where(failed, objective["divergence_penalty"] * (1.0 + lost) + np.nan_to_num(cost, nan=0.0,
                                                                                          posinf=0.0), cost)
    return np.where(np.isfinite(cost), cost, objective["divergence_penalty"] * 2.0)


def robust_score(costs: np.ndarray, objective: Mapping[str, Any]) -> np.ndarray:
    """One score per gain set from its flights' costs (``[gain sets, samples]`` → ``[gain sets]``)."""
    c = np.sort(np.atleast_2d(costs), axis=-1)[..., ::-1]  # worst first
    n = c.shape[-1]
    how = objective["robust"]
    if how == "worst":
        return c[..., 0]
    if how == "mean":
        return c.mean(axis=-1)
    k = max(1, int(math.ceil((1.0 - objective["cvar_level"]) * n - 1e-9)))
    return c[..., :k].mean(axis=-1)


def summary(metrics: np.ndarray, objective: Mapping[str, Any]) -> dict[str, float]:
    """Means over flights of each term (per second) and the robust score, for one gain set's ``[samples, M]``."""
    T = metrics[:, COL["duration_s"]]
    costs = flight_costs(metrics, objective)
    return {
        "score": float(robust_score(costs[None, :], objective)[0]),
        "mean_cost": float(costs.mean()),
        "worst_cost": float(costs.max()),
        "iae_pos_per_s_m": float(np.mean(metrics[:, COL["iae_pos"]] / T)),
        "iae_att_per_s_rad": float(np.mean(metrics[:, COL["iae_att"]] / T)),
        "tv_torque_fs_per_s": float(np.mean(metrics[:, COL["tv_torque_fs"]] / T)),
        "saturation_fraction": float(np.mean(metrics[:, COL["saturation_s"]] / T)),
        "max_pos_err_m": float(np.max(metrics[:, COL["max_pos_err_m"]])),
        "failed": int(np.sum((metrics[:, COL["diverged"]] > 0)
                             | ~(metrics[:, COL["max_pos_err_m"]] <= objective["excursion_m"]))),
    }
