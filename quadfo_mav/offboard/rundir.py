"""The run directory of a flight (issue 4), in the layout of ``quadfo-mav sim`` (docs/run-directory.md):

==========================  =====================================================================================
``flight.tlog``             every MAVLink frame received and sent, in order (written live by the link)
``ticks.npz``               one row per answered state sample: vehicle time, phase, state, reference, command,
                            errors, σ, the normalised setpoint sent, hover-thrust estimate, position age;
                            plus ``latency_s`` (telemetry datagram in → setpoint datagram out, wall clock)
``timeseries-<ctrl>.npz``   the scenario part of the flight as a :class:`~quadfo_mav.timeseries.TimeSeries`
``metrics.json``            :func:`quadfo_mav.metrics.compute_metrics` of it, same schema as ``quadfo-mav sim``
``config.yaml``             every value the flight used (vehicle, scenario, controller gains, offboard settings,
                            flight setup), from which ``quadfo-mav replay`` rebuilds the controller exactly
``report.md``, ``*.png``    :mod:`quadfo_mav.report` (figures 3-11 of the paper)
``flight.log``              the client's log (phases, commands, vehicle STATUSTEXT, the exit reason)
``summary.json``            exit code and reason, counters, latency percentiles, failsafe timings (wall clock:
                            not deterministic, unlike metrics.json)
==========================  =====================================================================================
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import yaml

from ..state import ZERO3
from ..timeseries import TimeSeries
from .pilot import Pilot
from .state_machine import Stream

_NAN3 = (math.nan, math.nan, math.nan)
_NAN6 = (math.nan,) * 6


def tick_arrays(pilot: Pilot) -> dict[str, np.ndarray]:
    """The pilot's per-tick record as arrays (one row per answered state sample)."""
    rows = pilot.rows
    n = len(rows)
    width = 4 if pilot.torque_mode else 5
    a = {
        "t_vehicle_s": np.empty(n), "stamp_us": np.empty(n, dtype=np.int64), "phase": np.empty(n, dtype=np.int16),
        "stream": np.empty(n, dtype=np.int8), "t_scenario_s": np.empty(n),
        "pos_nwu_m": np.empty((n, 3)), "vel_nwu_m_s": np.empty((n, 3)), "euler_rad": np.empty((n, 3)),
        "euler_rate_rad_s": np.empty((n, 3)),
        "ref_pos_nwu_m": np.empty((n, 3)), "ref_vel_nwu_m_s": np.empty((n, 3)), "ref_acc_nwu_m_s2": np.empty((n, 3)),
        "ref_yaw_rad": np.empty(n), "thrust_n": np.empty(n), "torque_flu_nm": np.empty((n, 3)),
        "euler_sp_rad": np.empty((n, 3)), "saturation": np.zeros(n, dtype=np.int64),
        "ctrl_error": np.empty((n, 6)), "sigma": np.empty((n, 6)),
        "setpoint": np.empty((n, width)), "hover_thrust": np.empty(n), "position_age_s": np.empty(n),
    }
    for i, (st, stamp, phase, stream, t, ref, co, sp, hover, age) in enumerate(rows):
        a["t_vehicle_s"][i] = st.t_s
        a["stamp_us"][i] = stamp
        a["phase"][i] = phase
        a["stream"][i] = stream
        a["t_scenario_s"][i] = t
        a["pos_nwu_m"][i] = st.pos_nwu_m
        a["vel_nwu_m_s"][i] = st.vel_nwu_m_s
        a["euler_rad"][i] = st.euler_rad
        a["euler_rate_rad_s"][i] = st.euler_rate_rad_s
        if ref is not None:
            a["ref_pos_nwu_m"][i] = ref.pos_nwu_m
            a["ref_vel_nwu_m_s"][i] = ref.vel_nwu_m_s
            a["ref_acc_nwu_m_s2"][i] = ref.acc_nwu_m_s2
            a["ref_yaw_rad"][i] = ref.yaw_rad
        else:
            a["ref_pos_nwu_m"][i] = a["ref_vel_nwu_m_s"][i] = a["ref_acc_nwu_m_s2"][i] = _NAN3
            a["ref_yaw_rad"][i] = math.nan
        if co is not None:
            c = co.command
            a["thrust_n"][i] = c.thrust_n
            a["torque_flu_nm"][i] = c.torque_flu_nm
            a["euler_sp_rad"][i] = c.euler_sp_rad
            a["saturation"][i] = c.saturation
            a["ctrl_error"][i] = co.error
            a["sigma"][i] = co.sigma
        else:
            a["thrust_n"][i] = math.nan
            a["torque_flu_nm"][i] = a["euler_sp_rad"][i] = _NAN3
            a["ctrl_error"][i] = a["sigma"][i] = _NAN6
        a["setpoint"][i] = sp[:width] if len(sp) >= width else tuple(sp) + (math.nan,) * (width - len(sp))
        a["hover_thrust"][i] = hover
        a["position_age_s"][i] = age
    return a


def flight_series(a: Mapping[str, np.ndarray], *, controller: str, scenario: Any, duration_s: float,
                  meta: Mapping[str, Any]) -> TimeSeries | None:
    """The scenario part (controller steps with 0 ≤ t ≤ duration) as a TimeSeries, or None if there is none."""
    m = (a["stream"] == Stream.CONTROL.value) & np.isfinite(a["t_scenario_s"]) & (a["t_scenario_s"] >= 0.0) \
        & (a["t_scenario_s"] <= duration_s + 1e-9)
    if not m.any():
        return None
    first = int(np.argmax(m))
    # only the contiguous run from the scenario's start (after a failsafe nothing more is commanded anyway)
    keys = ("pos_nwu_m", "vel_nwu_m_s", "euler_rad", "euler_rate_rad_s", "ref_pos_nwu_m", "ref_vel_nwu_m_s",
            "ref_acc_nwu_m_s2", "ref_yaw_rad", "euler_sp_rad", "thrust_n", "torque_flu_nm", "saturation",
            "ctrl_error", "sigma")
    idx = np.nonzero(m)[0]
    idx = idx[idx >= first]
    steps = [float(t) for t in getattr(scenario, "step_times_s", ()) if t <= duration_s]
    md = {"controller": controller, "scenario": getattr(scenario, "name", "?"), "step_times_s": steps, **meta}
    return TimeSeries(t_s=a["t_scenario_s"][idx], **{k: a[k][idx] for k in keys}, meta=md)


def latency_stats(lat: Sequence[float]) -> dict[str, Any]:
    if not lat:
        return {"count": 0}
    v = np.asarray(lat) * 1e6
    return {"count": int(v.size), "p50_us": float(np.percentile(v, 50)), "p90_us": float(np.percentile(v, 90)),
            "p99_us": float(np.percentile(v, 99)), "max_us": float(v.max()), "mean_us": float(v.mean())}


def _plain(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if hasattr(x, "item") and callable(x.item):
        return x.item()
    return x


def write_config(out: Path, config: Mapping[str, Any]) -> None:
    (out / "config.yaml").write_text(
        "# Every value this flight used (quadfo-mav fly); `quadfo-mav replay` rebuilds the controller from it.\n"
        + yaml.safe_dump(_plain(config), sort_keys=False, allow_unicode=True), encoding="utf-8")


def write_log(out: Path, pilot: Pilot) -> None:
    t0 = pilot.logs[0][0] if pilot.logs else 0.0
    with open(out / "flight.log", "w", encoding="utf-8") as f:
        for t, level, text in pilot.logs:
            f.write(f"{t - t0:9.3f} {level:<8} {text}\n")


def write_summary(out: Path, summary: Mapping[str, Any]) -> None:
    (out / "summary.json").write_text(json.dumps(_plain(summary), indent=1, allow_nan=False, default=str) + "\n",
                                      encoding="utf-8")
