"""Speed of the offboard client over MAVLink (issue 4, "Performance"), for ``quadfo-mav bench`` and the note.

    from quadfo_mav.bench import offboard
    offboard.measure()                      # everything below, as one JSON-ready dict
    offboard.measure_lockstep(duration_s=80.0)
    offboard.measure_latency(duration_s=20.0)
    offboard.measure_failsafes()

- :func:`measure_lockstep`: the paper's scenario against the bundled SITL in lockstep (250 Hz setpoints, 1 kHz
  physics), client and SITL in one process and event loop, over real loopback UDP, tlog written, as
  ``quadfo-mav`` flies it. Reports the real-time factor of the scenario part (vehicle time flown / wall time
  from the first to the last controller step) and of the whole run, and where a lockstep period goes: client
  (telemetry datagram in → setpoint out), SITL (its physics + publishing, measured by the SITL), the rest
  (event loop, sockets, tlog).
- :func:`measure_latency`: free-running at real time (the SITL in its own process, like a real autopilot),
  telemetry datagram received → setpoint datagram sent, p50/p90/p99/max over the flight.
- :func:`measure_failsafes`: wall-clock reaction times: the vehicle goes silent (→ failsafe raised, → exit),
  a ground station switches the vehicle out of OFFBOARD (→ last setpoint, in vehicle and wall time).

Timings are wall-clock and depend on the machine and its load: each result carries ``os.getloadavg()``;
``repeats`` > 1 keeps the fastest run (the least disturbed one) and all the values. Each flight's ``exit_code``
and ``reason`` (the client's exit line) come with it, so that a failed flight is reported as "not measured:
<reason>" rather than as a number.
"""
from __future__ import annotations

import asyncio
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..offboard.flight import plan_from_options
from ..offboard.priority import realtime
from ..offboard.rundir import latency_stats


def _load() -> list[float]:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:  # pragma: no cover
        return []


def _fly_window(summary: dict) -> float | None:
    ph = summary.get("phases_wall_s", {})
    if "FLY" in ph and "LAND" in ph:
        return ph["LAND"] - ph["FLY"]
    return None


def _lockstep_once(duration_s: float, rate_hz: float, controller: str, output: str, out: Path) -> dict[str, Any]:
    from ..offboard.session import run_flight

    plan = plan_from_options(connect=None, controller=controller, output=output, rate_hz=rate_hz,
                             duration_s=duration_s)
    marks: dict[str, Any] = {}

    def hook(client, sitl):
        marks["sitl"] = sitl

    r = asyncio.run(run_flight(plan, out, plots=False, write=True, on_client=hook))
    sitl = marks["sitl"]
    fly_wall = _fly_window(r.summary)
    flown = r.summary["scenario_time_flown_s"]
    periods = max(1, sitl.ls_periods)
    lat = np.asarray(r.flight.latency_s)
    period_wall_us = 1e6 * fly_wall / max(1, int(round(flown * rate_hz))) if fly_wall else None
    client_us = float(lat.mean() * 1e6) if lat.size else None
    sitl_us = 1e6 * sitl.ls_busy_s / periods
    return {
        "exit_code": r.code,
        "reason": r.reason,
        "scenario_s": flown,
        "fly_wall_s": fly_wall,
        "real_time_factor": flown / fly_wall if fly_wall else None,
        "run_wall_s": r.summary["wall_s"],
        "real_time_factor_whole_run": flown / r.summary["wall_s"] if r.summary["wall_s"] else None,
        "period_wall_us": period_wall_us,
        "client_us_per_period": client_us,
        "sitl_us_per_period": sitl_us,
        "other_us_per_period": (period_wall_us - client_us - sitl_us) if period_wall_us and client_us else None,
        "latency": latency_stats(r.flight.latency_s),
        "setpoints": r.summary["setpoints_sent"],
    }


def measure_lockstep(duration_s: float = 80.0, rate_hz: float = 250.0, controller: str = "ptfsmc",
                     output: str = "torque", repeats: int = 1) -> dict[str, Any]:
    """Lockstep real-time factor of the whole MAVLink loop (target: ≥ 20× for the 80 s scenario)."""
    runs = []
    with tempfile.TemporaryDirectory(prefix="quadfo-bench-") as tmp:
        for k in range(max(1, repeats)):
            runs.append(_lockstep_once(duration_s, rate_hz, controller, output, Path(tmp) / f"run{k}"))
    best = max(runs, key=lambda r: r["real_time_factor"] or 0.0)
    return {"what": f"lockstep over UDP, {controller} {output}, {rate_hz:g} Hz setpoints, 1 kHz physics, "
                    f"{duration_s:g} s scenario", "load_avg": _load(), "best": best,
            "all_rtf": [r["real_time_factor"] for r in runs]}


async def _free_running_flight(plan, out: Path, sitl_args: list[str]):
    import yaml

    from ..offboard.client import Client, open_client_link
    from ..offboard.session import finish_session

    controller = plan.build_controller()
    pilot = plan.build_pilot(controller=controller)
    link, tlog = await open_client_link(pilot, "udpin:127.0.0.1:0", tlog_path=str(out / "flight.tlog"))
    scn = out / "sitl-scenario.yaml"
    scn.write_text(yaml.safe_dump(plan.scenario.to_dict(), sort_keys=False), encoding="utf-8")
    cmd = [sys.executable, "-m", "sitl", "--link", f"udpout:127.0.0.1:{link.local_address[1]}", "--scenario", str(scn),
           "--dist-start", "armed", "--param", "COM_DISARM_LAND=-1", "-q", *sitl_args]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        result = await Client(pilot, "free-running SITL", link=link, tlog=tlog).run()
    finally:
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:  # pragma: no cover
            proc.kill()
    return finish_session(plan, pilot, controller, result, out, plots=False)


def measure_latency(duration_s: float = 20.0, rate_hz: float = 250.0, controller: str = "ptfsmc",
                    output: str = "torque", realtime_priority: int = 0) -> dict[str, Any]:
    """Free-running at real time: telemetry datagram in → setpoint datagram out (target p99 ≤ 1 ms).

    ``realtime_priority`` > 0 runs the client's loop under SCHED_FIFO (:mod:`.priority`; ConfigError when it
    cannot be set); the SITL process keeps the normal scheduler.
    """
    plan = plan_from_options(connect="udpin:127.0.0.1:0", controller=controller, output=output, rate_hz=rate_hz,
                             duration_s=duration_s)
    with tempfile.TemporaryDirectory(prefix="quadfo-bench-") as tmp, realtime(realtime_priority):
        r = asyncio.run(_free_running_flight(plan, Path(tmp), []))
    sched = f", client SCHED_FIFO {realtime_priority}" if realtime_priority else ""
    return {"what": f"free-running SITL (own process) at real time, {controller} {output}, {rate_hz:g} Hz, "
                    f"{duration_s:g} s{sched}", "load_avg": _load(), "exit_code": r.code, "reason": r.reason,
            "latency": latency_stats(
                        r.flight.latency_s), "metrics_rmse_m": _rmse(r)}


def _rmse(r) -> list[float] | None:
    if r.metrics is None:
        return None
    m = next(iter(r.metrics["controllers"].values()))
    return [m[c]["rmse"] for c in ("x", "y", "z")]


def measure_failsafes(at_s: float = 1.0) -> dict[str, Any]:
    """Wall-clock reaction times of the two in-flight failsafes, against the embedded lockstep SITL."""
    from ..mavlink import px4
    from ..mavlink.codec import Codec, mavlink2
    from ..mavlink.link import open_link
    from ..mavlink.tlog import read_tlog
    from ..offboard.session import run_flight

    async def flight(knob, extra_links=()):
        plan = plan_from_options(connect=None, duration_s=4.0)
        marks: dict[str, Any] = {}

        def hook(client, sitl):
            async def watch():
                seq = client.pilot.seq
                while seq.fly_t0_s is None or sitl.vehicle.t_us / 1e6 < seq.fly_t0_s + at_s:
                    await asyncio.sleep(0)
                marks["mono"], marks["unix"], marks["t_us"] = time.monotonic(), time.time(), sitl.vehicle.t_us
                await knob(sitl)
            marks["task"] = asyncio.create_task(watch())
            marks["client"] = client

        with tempfile.TemporaryDirectory(prefix="quadfo-bench-") as tmp:
            r = await run_flight(plan, Path(tmp) / "run", plots=False, on_client=hook,
                                 sitl_options={"extra_links": tuple(extra_links)})
            marks["task"].cancel()
            end = time.monotonic()
            recs = [rec for rec in read_tlog(r.out / "flight.tlog") if rec.msg is not None]
            logs = list(marks["client"].pilot.logs)
        return r, marks, end, recs, logs

    async def silence(sitl):
        sitl.request_stop()
        for ls in sitl.links:
            ls.link.close()

    r, m, end, recs, logs = asyncio.run(flight(silence))
    raised = next((t for t, lvl, text in logs if "failsafe: telemetry lost" in text), None)
    loss = {"exit_code": r.code, "reason": r.reason,
            "failsafe_raised_after_s": (raised - m["mono"]) if raised is not None else None,
            "exit_after_s": end - m["mono"]}

    async def takeover(sitl):
        gcs = await open_link(f"udpout:127.0.0.1:{sitl.links[1].link.local_address[1]}", codec=Codec(255, 190))
        gcs.send(mavlink2.MAVLink_command_long_message(1, 1, px4.MAV_CMD_DO_SET_MODE, 0, 1, px4.MAIN_POSCTL, 0,
                                                       0, 0, 0, 0))
        gcs.close()

    r, m, end, recs, logs = asyncio.run(flight(takeover, ("udpin:127.0.0.1:0",)))
    sps = [rec for rec in recs if rec.msg.get_type() in ("SET_ATTITUDE_TARGET", "SET_ACTUATOR_CONTROL_TARGET")]
    last = sps[-1].msg if sps else None
    last_us = (last.time_usec if hasattr(last, "time_usec") else last.time_boot_ms * 1000) if last else None
    left = next((t for t, lvl, text in logs if "left OFFBOARD" in text), None)
    out = {"exit_code": r.code, "reason": r.reason,
           "last_setpoint_after_vehicle_s": (last_us - m["t_us"]) / 1e6 if last_us is not None else None,
           "stopped_after_wall_s": (left - m["mono"]) if left is not None else None,
           "note": "detection waits for the vehicle's next 1 Hz HEARTBEAT (vehicle time)"}
    return {"what": "embedded lockstep SITL, ptfsmc torque; knob at 1 s of the scenario", "load_avg": _load(),
            "telemetry_loss": loss, "left_offboard": out}


def measure(duration_s: float = 80.0, latency_s: float = 20.0, repeats: int = 1) -> dict[str, Any]:
    """All three measurements (the default ``quadfo-mav bench`` offboard section)."""
    return {"lockstep": measure_lockstep(duration_s=duration_s, repeats=repeats),
            "latency": measure_latency(duration_s=latency_s),
            "failsafes": measure_failsafes()}


if __name__ == "__main__":  # python -m quadfo_mav.bench.offboard [80 20 repeats]
    import json

    args = [float(a) for a in sys.argv[1:]]
    res = measure(*(args[:2] or []), repeats=int(args[2]) if len(args) > 2 else 1)
    print(json.dumps(res, indent=1, default=str))
