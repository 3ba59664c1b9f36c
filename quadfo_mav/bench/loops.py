"""Whole loops: the in-process 80 s paper scenario, the same over MAVLink in lockstep, and loop latency.

- ``rtf_inprocess``: simulated seconds per wall second of :func:`quadfo_mav.simulate.simulate` flying the
  paper scenario (1 ms plant step, controller every step) with PTFSMC; the other controllers in the details.
  Each repeat builds a fresh controller and plant (untimed) and times the whole ``simulate`` call, which
  includes its own set-up (reference and disturbance grids) and the recorded time series.
- ``rtf_mavlink_lockstep``: :func:`quadfo_mav.bench.offboard.measure_lockstep` flies the paper scenario with
  PTFSMC (torque output) against the bundled SITL in lockstep (250 Hz setpoints, 1 kHz physics) over loopback
  UDP, client and SITL in this process; one flight per repeat, the figure is the median real-time factor of
  the scenario part, with the breakdown of a period (client, SITL, the rest) in the details. Beside it, the
  SITL's own cost per lockstep period against a minimal client (:func:`sitl.server.measure_lockstep_cost`).
- ``latency_us_p50/p99``: :func:`quadfo_mav.bench.offboard.measure_latency` flies the scenario with the SITL
  in its own process, free-running at real time; telemetry datagram received → setpoint datagram sent, over
  every tick of the flight.

Where those pieces have not landed, or a flight fails to start or ends badly, the error is reported
instead of a number.
"""
from __future__ import annotations

import importlib
import time

from .control import CONTROLLERS, DT_S, _missing, build
from .timing import spread


LOOP_OVERHEAD_S = 20.0
"""Simulated seconds of the constant-controller runs that measure the loop's own cost per step."""


def _sig(x: float) -> float:
    return float(f"{x:.4g}")


def inprocess(ctx: dict, repeats: int, quick: bool) -> dict:
    missing = _missing(("quadfo_mav.controllers", "quadfo_mav.simulate", "quadfo_mav.scenario"))
    if missing:
        return {"rtf_inprocess": None, "details": {}, "not_measured": {"rtf_inprocess": missing}}
    from quadfo_mav.config import load_vehicle
    from quadfo_mav.plant import Plant
    from quadfo_mav.scenario import load_scenario
    from quadfo_mav.simulate import simulate

    vehicle = load_vehicle()
    scenario = load_scenario("paper")
    duration = min(1.0, scenario.duration_s) if quick else scenario.duration_s
    details: dict = {}
    not_measured: dict = {}
    headline = None
    for name in CONTROLLERS:
        reps = repeats if name == "ptfsmc" else 1  # the others are details: one flight each
        walls, cpus, rtfs = [], [], []
        res = None
        try:
            for _ in range(reps):
                ctl = build(name, vehicle, scenario)
                plant = Plant(vehicle)
                c0, w0 = time.thread_time(), time.perf_counter()
                res = simulate(ctl, plant, scenario, dt_s=DT_S, duration_s=duration)
                w1, c1 = time.perf_counter(), time.thread_time()
                simulated = float(res.series.t_s[-1]) if len(res.series) else 0.0
                walls.append(w1 - w0)
                cpus.append(c1 - c0)
                rtfs.append(simulated / (w1 - w0))
        except Exception as e:
            not_measured[f"rtf_inprocess.{name}"] = f"simulate with {name} failed: {type(e).__name__}: {e}"
            continue
        rec = {
            "what": f"simulate(): paper scenario, {name}, plant step 1 ms, controller every step, "
                    f"{duration:g} s simulated per repeat; real-time factor = simulated s / wall s",
            "unit": "x real time",
            "repeats": reps,
            "simulated_s_per_repeat": duration,
            "plant_steps_per_repeat": res.steps,
            "diverged_at_s": res.diverged_at_s,
            "rtf": spread(rtfs),
            "rtf_cpu": spread([duration / c for c in cpus if c > 0]) if all(c > 0 for c in cpus) else None,
            "wall_s": spread(walls),
            "us_per_plant_step_wall": _sig(1e6 * sorted(walls)[len(walls) // 2] / max(res.steps, 1)),
        }
        if res.diverged_at_s is not None:
            not_measured[f"rtf_inprocess.{name}"] = (f"the {name} flight diverged at {res.diverged_at_s} s "
                                                     f"({res.reason}); its real-time factor would not be of a full run")
            rec["rtf"] = None
        details[name] = rec
        if name == "ptfsmc" and rec["rtf"] is not None:
            headline = rec["rtf"]["median"]
    if headline is None and "rtf_inprocess" not in not_measured:
        not_measured["rtf_inprocess"] = not_measured.get("rtf_inprocess.ptfsmc", "ptfsmc was not measured")
    try:
        details["loop_overhead"] = _loop_overhead(vehicle, scenario, min(duration, LOOP_OVERHEAD_S),
                                                  repeats if not quick else 1)
    except Exception as e:
        details["loop_overhead"] = {"not_measured": f"the constant-controller run failed: {type(e).__name__}: {e}"}
    return {"rtf_inprocess": headline, "details": details, "not_measured": not_measured}


class _Hover:
    """Always hover thrust and no torque: ``simulate()``'s loop with no control law in it."""

    def __init__(self, vehicle):
        from quadfo_mav.state import ZERO3, Command, ControlOutput

        self._out = ControlOutput(Command(0.0, vehicle.mass_kg * vehicle.gravity_m_s2, ZERO3, ZERO3),
                                  (0.0,) * 6, (0.0,) * 6)

    def reset(self) -> None:
        pass

    def update(self, state, ref):
        return self._out


def _loop_overhead(vehicle, scenario, duration: float, repeats: int) -> dict:
    """What ``simulate()`` costs per step beyond controller and plant: a run with :class:`_Hover`, minus a
    replay of that run's own plant calls (recorded in an untimed run first; the runs are deterministic)."""
    from quadfo_mav.plant import Plant
    from quadfo_mav.simulate import simulate

    calls = []
    recorder = Plant(vehicle)
    step = recorder.step
    recorder.step = lambda x, w, d, dt: calls.append((x, w, d, dt)) or step(x, w, d, dt)
    simulate(_Hover(vehicle), recorder, scenario, dt_s=DT_S, duration_s=duration)
    runs, replays = [], []
    for _ in range(max(1, min(repeats, 5))):
        plant = Plant(vehicle)
        c0 = time.thread_time()
        res = simulate(_Hover(vehicle), plant, scenario, dt_s=DT_S, duration_s=duration)
        runs.append(time.thread_time() - c0)
        replay = Plant(vehicle).step
        c0 = time.thread_time()
        for x, w, d, dt in calls:
            replay(x, w, d, dt)
        replays.append(time.thread_time() - c0)
    n = res.steps
    per_step = [1e6 * (r - p) / n for r, p in zip(runs, replays)]
    return {
        "what": f"simulate() with a constant hover command ({duration:g} s of the paper scenario, no land detector) "
                "minus a replay of its own plant calls, CPU time per 1 ms step",
        "unit": "us", "steps": n, "repeats": len(runs),
        "loop_us_per_step": spread(per_step),
        "plant_replay_us_per_step": spread([1e6 * p / n for p in replays]),
        "note": "with a real controller the loop costs more (controller and plant interleaved evict each other's "
                "caches): compare rtf_cpu",
    }


# --- MAVLink ----------------------------------------------------------------------------------------------

HOOKS = {
    "lockstep": ("quadfo_mav.bench.offboard", "measure_lockstep"),
    "latency": ("quadfo_mav.bench.offboard", "measure_latency"),
}


def _hook(kind: str):
    modname, fn = HOOKS[kind]
    try:
        mod = importlib.import_module(modname)
    except Exception as e:
        return None, f"{modname} has not landed or does not import ({type(e).__name__}: {e})"
    f = getattr(mod, fn, None)
    if f is None:
        return None, f"{modname} has no {fn}()"
    return f, None


def _sitl_side(repeats: int, quick: bool) -> dict:
    """The SITL's own cost per lockstep period against a minimal client (sitl.server.measure_lockstep_cost)."""
    try:
        from sitl.server import measure_lockstep_cost
    except Exception as e:
        return {"not_measured": f"sitl.server.measure_lockstep_cost is not available ({type(e).__name__}: {e})"}
    periods = 600 if quick else 2500
    runs = []
    # Each call also starts and stops a SITL and a client process (~1 s): few repeats.
    try:
        for _ in range(1):
            runs.append(measure_lockstep_cost(periods=periods, period_us=4000, mode="actuator"))
    except Exception as e:
        return {"not_measured": f"the SITL lockstep measurement failed to run: {type(e).__name__}: {e}"}
    bad = [r for r in runs if r.get("mode_at_end") != "OFFBOARD" or r.get("periods", 0) < 50]
    out = {
        "what": "SITL side of a lockstep loop on loopback UDP: a minimal client process answers every ATTITUDE "
                "(250 Hz) with an actuator setpoint; per control period, median over repeats",
        "repeats": len(runs),
        "periods_measured": [r.get("periods") for r in runs],
        "sitl_cpu_us_per_period": spread([r["sitl_cpu_us"] for r in runs]),
        "advance_us_per_period": spread([r["advance_us"] for r in runs]),
        "wall_us_per_period": spread([r["wall_us"] for r in runs]),
        "realtime_factor_minimal_client": spread([r["realtime_factor"] for r in runs]),
        "mode_at_end": sorted({str(r.get("mode_at_end")) for r in runs}),
    }
    if bad:
        out["warning"] = f"{len(bad)} repeat(s) did not reach OFFBOARD or measured < 50 periods"
    return out


LOCKSTEP_S = {False: 80.0, True: 2.0}
"""Scenario seconds flown over MAVLink in lockstep (full, quick)."""
LATENCY_S = {False: 10.0, True: 1.0}
"""Scenario seconds flown at real time for the latency figures (full, quick): each flight takes that long
in wall time, twice (normal scheduler, then SCHED_FIFO); 10 s is 2,700 control ticks with take-off and
landing, so the p99 is the 27th-worst tick."""


def _spread_or_none(values):
    return spread(values) if values else None


def mavlink_lockstep(ctx: dict, repeats: int, quick: bool) -> dict:
    details: dict = {"sitl_side": _sitl_side(repeats, quick)}
    f, why = _hook("lockstep")
    if f is None:
        return {"rtf_mavlink_lockstep": None, "details": details, "not_measured": {"rtf_mavlink_lockstep": why}}
    duration = LOCKSTEP_S[quick]
    runs, errors = [], []
    for _ in range(1 if quick else repeats):
        try:
            r = f(duration_s=duration, rate_hz=250.0, controller="ptfsmc", repeats=1)
        except Exception as e:
            errors.append(f"{type(e).__name__}: {e}")
            break
        best = r.get("best", {})
        if best.get("exit_code") != 0 or not best.get("real_time_factor"):
            errors.append(f"the lockstep flight ended with exit code {best.get('exit_code')!r} "
                          f"({best.get('reason') or 'no reason returned'}; real-time factor "
                          f"{best.get('real_time_factor')!r})")
            break
        runs.append({**best, "load_avg": r.get("load_avg"), "what": r.get("what")})
    if errors:
        details["error"] = errors[0]
        details["runs"] = runs
        return {"rtf_mavlink_lockstep": None, "details": details,
                "not_measured": {"rtf_mavlink_lockstep": f"quadfo_mav.bench.offboard.measure_lockstep failed: {errors[0]}"}}

    def sp(key):
        return _spread_or_none([r[key] for r in runs if isinstance(r.get(key), (int, float))])

    rtf = sp("real_time_factor")
    details.update({
        "what": f"{runs[0]['what']}: the real-time factor of the scenario part (vehicle time flown / wall time "
                "from the first to the last controller step), client and SITL in one process, tlog written; "
                "one flight per repeat (quadfo_mav.bench.offboard.measure_lockstep)",
        "unit": "x real time",
        "repeats": len(runs),
        "scenario_s_requested": duration,
        "scenario_s_flown": [r.get("scenario_s") for r in runs],
        "setpoints_per_repeat": [r.get("setpoints") for r in runs],
        "rtf": rtf,
        "rtf_whole_run": sp("real_time_factor_whole_run"),
        "period_wall_us": sp("period_wall_us"),
        "client_us_per_period": sp("client_us_per_period"),
        "sitl_us_per_period": sp("sitl_us_per_period"),
        "other_us_per_period": sp("other_us_per_period"),
        "client_latency_p99_us": _spread_or_none([r["latency"]["p99_us"] for r in runs
                                                  if (r.get("latency") or {}).get("count")]),
        "load_avg": [r.get("load_avg") for r in runs],
    })
    details["spread_text"] = f"{_sig(rtf['q1'])}-{_sig(rtf['q3'])} [{_sig(rtf['min'])}-{_sig(rtf['max'])}]"
    details["samples"] = len(runs)
    flown = [r.get("scenario_s") for r in runs if isinstance(r.get("scenario_s"), (int, float))]
    flown_text = f"{min(flown):g} s" if flown and min(flown) == max(flown) else (
        f"{min(flown):g}-{max(flown):g} s" if flown else "? s")
    details["note"] = f"{flown_text} of the {duration:g} s scenario flown, ptfsmc torque"
    if flown and min(flown) < duration - 1.0:
        details["warning"] = (f"the client flew {flown_text} of the requested {duration:g} s scenario "
                              "(exit code 0); the real-time factor is of what was flown")
    return {"rtf_mavlink_lockstep": rtf["median"], "details": details, "not_measured": {}}


REALTIME_PRIORITY = 10
"""SCHED_FIFO priority of the client in the second latency flight (the value docs/offboard.md suggests)."""


def _latency_flight(f, duration: float, priority: int) -> tuple[dict | None, str]:
    """(result, "") of one free-running flight, or (None, why it gave no figure)."""
    try:
        r = f(duration_s=duration, rate_hz=250.0, controller="ptfsmc", realtime_priority=priority)
    except Exception as e:
        return None, f"quadfo_mav.bench.offboard.measure_latency failed: {type(e).__name__}: {e}"
    lat = r.get("latency") or {}
    if r.get("exit_code") != 0 or not lat.get("count"):
        return None, (f"the free-running flight ended with exit code {r.get('exit_code')!r} after "
                      f"{lat.get('count', 0)} setpoints ({r.get('reason') or 'no reason returned'}; load average "
                      f"{r.get('load_avg')})")
    return r, ""


def _latency_details(r: dict, duration: float) -> dict:
    lat = r["latency"]
    return {
        "what": f"{r.get('what')}: telemetry datagram received -> setpoint datagram sent, wall clock, percentiles "
                "over every control tick of one flight (quadfo_mav.bench.offboard.measure_latency)",
        "unit": "us",
        "samples": lat["count"],
        "p50_us": _sig(lat["p50_us"]), "p90_us": _sig(lat["p90_us"]), "p99_us": _sig(lat["p99_us"]),
        "max_us": _sig(lat["max_us"]), "mean_us": _sig(lat["mean_us"]),
        "scenario_s_requested": duration,
        "flight_ticks_s_at_250hz": round(lat["count"] / 250.0, 2),
        "load_avg": r.get("load_avg"),
        "tracking_rmse_m_xyz": r.get("metrics_rmse_m"),
        "spread_text": f"p90 {_sig(lat['p90_us'])}, max {_sig(lat['max_us'])}",
        "note": f"one flight at real time ({duration:g} s scenario requested; {lat['count']} ticks = "
                f"{lat['count'] / 250.0:.1f} s at 250 Hz incl. take-off and landing); n = control ticks",
    }


def mavlink_latency(ctx: dict, repeats: int, quick: bool) -> dict:
    """The headline flight under the normal scheduler; then the same with the client at SCHED_FIFO (details)."""
    keys = ("latency_us_p50", "latency_us_p99")
    f, why = _hook("latency")
    if f is None:
        return {**{k: None for k in keys}, "details": {}, "not_measured": {k: why for k in keys}}
    duration = LATENCY_S[quick]
    r, why = _latency_flight(f, duration, 0)
    if r is None:
        return {**{k: None for k in keys}, "details": {"error": why}, "not_measured": {k: why for k in keys}}
    details = _latency_details(r, duration)
    rt, why = _latency_flight(f, duration, REALTIME_PRIORITY)
    details["realtime"] = {"priority": REALTIME_PRIORITY, **(_latency_details(rt, duration) if rt else
                                                             {"not_measured": why})}
    lat = r["latency"]
    return {"latency_us_p50": _sig(lat["p50_us"]), "latency_us_p99": _sig(lat["p99_us"]), "details": details,
            "not_measured": {}}
