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
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import yaml

from ..state import SAT_TORQUE
from ..timeseries import TimeSeries
from .pilot import Pilot
from .state_machine import Stream



def tick_arrays(pilot: Pilot) -> dict[str, np.ndarray]:
    """The pilot's per-tick record as arrays (one row per answered state sample, :mod:`.record`)."""
    a = pilot.record.arrays()
    if not pilot.torque_mode:
        return a
    a["setpoint"] = a["setpoint"][:, :4]
    return a


def flight_series(a: Mapping[str, np.ndarray], *, controller: str, scenario: Any, duration_s: float,
                  meta: Mapping[str, Any], output: str = "torque") -> TimeSeries | None:
    """The scenario part (controller steps with 0 ≤ t ≤ duration) as a TimeSeries, or None if there is none.

    With ``output`` attitude the controller's own torque law is not flown (the vehicle's attitude loop is), so
    its torque-clamp flag (``SAT_TORQUE``) is not a saturation of the vehicle and is left out of ``saturation``
    (the torques stay in the series as the controller's internals)."""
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
    cols = {k: a[k][idx] for k in keys}
    if output == "attitude":
        cols["saturation"] = cols["saturation"] & ~np.int64(SAT_TORQUE)
    return TimeSeries(t_s=a["t_scenario_s"][idx], **cols, meta=md)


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
