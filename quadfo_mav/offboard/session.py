"""One flight end to end: (the bundled SITL,) the client, then the run directory and the summary text.

:func:`run_flight` is what ``quadfo-mav fly`` runs and what the tests and the benchmark call. Without a URL it
starts the bundled SITL in this process's event loop, on a free loopback port, in lockstep, with the scenario's
disturbances, and connects to it; the SITL is stopped when the flight ends.
"""
from __future__ import annotations

import asyncio
import contextlib
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .client import Client, FlightResult
from .flight import FlightPlan
from ..truth import TRUTH_COLUMNS
from .state_machine import Stream
from .rundir import (flight_series, latency_stats, tick_arrays, write_config, write_log, write_summary)


@dataclass
class SessionResult:
    code: int
    reason: str
    out: Path
    flight: FlightResult
    metrics: dict[str, Any] | None = None
    summary: dict[str, Any] = field(default_factory=dict)
    text: str = ""


@contextlib.asynccontextmanager
async def embedded_sitl(plan: FlightPlan, *, signing_key: bytes | None = None,
                        extra_links: tuple[str, ...] = (), tlog_path: str | None = None, **options: Any):
    """The bundled SITL, in this event loop, listening on a free loopback port (its first link, ``udpin``; the
    client connects with ``udpout``); lockstep, the scenario's disturbances from the moment it is armed,
    free-running fast once released. Yields the :class:`sitl.server.Sitl`."""
    import tempfile

    import yaml
    from sitl.server import Sitl, SitlOptions

    with tempfile.TemporaryDirectory(prefix="quadfo-sitl-") as tmp:
        scn = Path(tmp) / "scenario.yaml"
        scn.write_text(yaml.safe_dump(plan.scenario.to_dict(), sort_keys=False), encoding="utf-8")
        e = plan.settings["embedded_sitl"]
        params = {} if e["auto_disarm_after_landing"] else {"COM_DISARM_LAND": -1.0}
        kw = dict(links=("udpin:127.0.0.1:0",) + tuple(extra_links), vehicle=plan.vehicle,
                  scenario=str(scn), dist_start="armed", lockstep=True, speed=e["free_run_speed"],
                  lockstep_timeout_s=e["lockstep_timeout_s"], params=params, tlog=tlog_path,
                  signing_key=signing_key)
        kw.update(options)
        sitl = Sitl(SitlOptions(**kw))
        await sitl.start()
        task = asyncio.create_task(sitl.run(), name="sitl")
        try:
            yield sitl
        finally:
            sitl.request_stop()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await asyncio.wait_for(task, 5.0)
            await sitl.aclose()


def _phase_times(pilot) -> dict[str, float]:
    hist = pilot.seq.history
    if not hist:
        return {}
    t0 = hist[0][0]
    return {name: t - t0 for t, name in hist}


async def run_flight(plan: FlightPlan, out: Path, *, url: str | None = None, signing_key: bytes | None = None,
                     require_signed: bool = False, log: Callable[[str, str], None] | None = None,
                     write: bool = True, plots: bool = True, sitl_options: dict[str, Any] | None = None,
                     on_client: Callable[[Client, Any], None] | None = None,
                     truth_url: str | None = None, truth: bool = True) -> SessionResult:
    """Fly ``plan`` and write the run directory. ``on_client(client, sitl)`` is called before the flight starts
    (``sitl`` is the embedded :class:`sitl.server.Sitl`, or None with a URL): tests hook their knobs there.

    Ground truth (:mod:`.truth_link`): with a URL, recorded from ``truth_url`` when given; with the embedded SITL,
    unless ``truth`` is False, from a listener on a free loopback port that the SITL sends its true state to."""
    from .truth_link import TruthRecorder

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    controller = plan.build_controller()
    pilot = plan.build_pilot(log=log, controller=controller)
    client_kw = dict(tlog_path=str(out / "flight.tlog") if write else None, signing_key=signing_key,
                     require_signed=require_signed)
    t_wall = time.time()
    sitl_info: dict[str, Any] = {}
    recorder = None
    if (url is None and truth) or truth_url is not None:
        recorder = await TruthRecorder().open(truth_url or "udpin:127.0.0.1:0")
        client_kw["observer"] = recorder.on_vehicle
    try:
        if url is None:
            # the SITL signs with the client's key unless a test gives it its own (or none)
            opts = {"signing_key": signing_key, **(sitl_options or {})}
            if recorder is not None and truth_url is None:
                opts["truth_links"] = (f"udpout:127.0.0.1:{recorder.local_port}",)
            async with embedded_sitl(plan, **opts) as sitl:
                sitl_url = f"udpout:127.0.0.1:{sitl.links[0].link.local_address[1]}"
                client = Client(pilot, sitl_url, **client_kw)
                if on_client is not None:
                    on_client(client, sitl)
                result = await client.run()
                sens = sitl.opts.sensors
                sitl_info = {"url": sitl_url, "summary": sitl.summary(), "mode": sitl.autopilot.mode_name,
                             "armed": sitl.autopilot.armed, "counters": dict(sitl.counters),
                             "sensors": sens.profile if sens is not None else "perfect", "seed": sitl.opts.seed}
                if recorder is not None and sitl.truth_links and sitl.opts.truth_rate_hz > 0:
                    await recorder.drain(sitl.vehicle.t_us - 1e6 / sitl.opts.truth_rate_hz)  # to the last step
        else:
            client = Client(pilot, url, **client_kw)
            if on_client is not None:
                on_client(client, None)
            result = await client.run()
    finally:
        if recorder is not None:
            recorder.close()
    return finish_session(plan, pilot, pilot.controller, result, out, write=write, plots=plots, t_wall=t_wall,
                          sitl_info=sitl_info, truth=recorder)


def finish_session(plan: FlightPlan, pilot, controller, result: FlightResult, out: Path, *, write: bool = True,
                   plots: bool = True, t_wall: float | None = None, sitl_info: dict | None = None,
                   truth=None) -> SessionResult:
    """The run directory and summary of a finished flight; ``truth`` (a :class:`.truth_link.TruthRecorder`)
    adds the true state to the series, ``truth.npz`` and the truth metrics."""
    from ..metrics import compute_metrics_with_truth, definitions
    from .truth_link import attach_truth
    from ..report import dump_metrics, metrics_document, summary_table, write_report

    a = tick_arrays(pilot)
    series = flight_series(a, controller=plan.controller, scenario=plan.scenario, duration_s=plan.setup.duration_s,
                           output=plan.setup.output,
                           meta={"source": f"MAVLink offboard ({plan.setup.output})",
                                 "dt_s": 1.0 / pilot.rate_hz,
                                 "origin_nwu_m": list(pilot.origin_nwu_m or (0.0, 0.0, 0.0))})
    config = plan.resolved_config(controller)
    track = truth.track() if truth is not None else None
    if series is not None and len(series) and track is not None:
        ctl = a["stream"] == Stream.CONTROL.value
        t0 = float(a["t_vehicle_s"][ctl][0] - a["t_scenario_s"][ctl][0])
        series = attach_truth(series, a, track, t0)
    metrics = None
    if series is not None and len(series) > 1:
        run_facts = {"scenario": plan.scenario.name, "scenario_source": plan.facts.get("scenario_source"),
                     "controllers": [plan.controller], "duration_s": plan.setup.duration_s,
                     "dt_s": None, "control_dt_s": 1.0 / pilot.rate_hz, "seed": None,
                     "fractional_method": plan.fractional_method, "config_file": plan.facts.get("config_file"),
                     "source": f"MAVLink offboard flight, output {plan.setup.output}, {plan.facts.get('connect')}"}
        metrics = metrics_document(run_facts, {plan.controller: compute_metrics_with_truth(series)}, definitions())
    lat = latency_stats(result.latency_s)
    flown = float(series.t_s[-1]) if series is not None and len(series) else 0.0
    summary = {
        "exit_code": result.code, "reason": result.reason, "wall_s": result.wall_s,
        "scenario_time_flown_s": flown,
        "real_time_factor": (flown / result.wall_s) if result.wall_s > 0 else None,
        "setpoints_sent": pilot.sent_setpoints, "ticks": len(pilot.record),
        "latency": lat, "phases_wall_s": _phase_times(pilot),
        "telemetry_counters": dict(pilot.counters), "link_counters": result.link_counters,
        "events_wall_s": result.reaction, "origin_nwu_m": list(pilot.origin_nwu_m or ()),
        "hover_thrust_final": pilot.thrust.hover, "hover_thrust_source": pilot.hover_source,
        "control_rate_hz": pilot.rate_hz, "sitl": sitl_info or {},
        "truth": truth.summary() if truth is not None else None,
        "started_unix_s": t_wall,
    }
    if write:
        np.savez_compressed(out / "ticks.npz", latency_s=np.asarray(result.latency_s), **a)
        write_config(out, config)
        write_log(out, pilot)
        write_summary(out, summary)
        if series is not None:
            series.save_npz(out / f"timeseries-{plan.controller}.npz")
        if truth is not None:
            raw = truth.samples()
            tk = {} if track is None else {"t_vehicle_s": track.t_s, "pos_nwu_m": track.pos_nwu_m,
                                           "vel_nwu_m_s": track.vel_nwu_m_s, "euler_rad": track.euler_rad}
            np.savez_compressed(out / "truth.npz", raw=raw, raw_columns=np.array(TRUTH_COLUMNS), **tk)
        if metrics is not None:
            (out / "metrics.json").write_text(dump_metrics(metrics), encoding="utf-8")
            write_report(out, {plan.controller: series}, metrics, config, figures=plots)
    lines = []
    if plan.setup.dry_run:
        lines += ["plan (dry run, nothing armed):", *("  " + ln for ln in pilot.plan().splitlines())]
    if metrics is not None:
        lines.append(summary_table(metrics))
    lines.append(f"exit {result.code}: {result.reason}")
    if lat.get("count"):
        lines.append(f"telemetry→setpoint latency: p50 {lat['p50_us']:.0f} us, p99 {lat['p99_us']:.0f} us "
                     f"({lat['count']} setpoints); {flown:.1f} s flown in {result.wall_s:.2f} s wall"
                     + (f" ({flown / result.wall_s:.1f}x real time)" if result.wall_s > 0 and flown else ""))
    if write:
        lines.append(f"run directory: {out}  (flight.tlog, ticks.npz, metrics.json, report.md, config.yaml)")
    return SessionResult(result.code, result.reason, out, result, metrics, summary, "\n".join(lines))
