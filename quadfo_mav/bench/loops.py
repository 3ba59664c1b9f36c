"""Whole loops: the in-process 80 s paper scenario, the same over MAVLink in lockstep, and loop latency.

- ``rtf_inprocess``: simulated seconds per wall second of :func:`quadfo_mav.simulate.simulate` flying the
  paper scenario (1 ms plant step, controller every step) with PTFSMC; the other controllers in the details.
  Each repeat builds a fresh controller and plant (untimed) and times the whole ``simulate`` call, which
  includes its own set-up (reference and disturbance grids) and the recorded time series.
- ``rtf_mavlink_lockstep`` and ``latency_us_p50/p99``: measured by the MAVLink pieces' own measurement
  functions (SITL in lockstep at 1 kHz physics with 250 Hz setpoints; SITL free-running at real time), called
  here so that they run in the same process and run as everything else. Where those pieces have not landed
  or fail to start, the error is reported instead of a number.
"""
from __future__ import annotations

import importlib
import time

from .control import CONTROLLERS, DT_S, _missing, build
from .timing import spread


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
    duration = min(2.0, scenario.duration_s) if quick else scenario.duration_s
    details: dict = {}
    not_measured: dict = {}
    headline = None
    for name in CONTROLLERS:
        reps = repeats if name == "ptfsmc" else (1 if quick else max(1, min(repeats, 3)))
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
    return {"rtf_inprocess": headline, "details": details, "not_measured": not_measured}


# --- MAVLink ----------------------------------------------------------------------------------------------

HOOKS = {
    "lockstep": ("quadfo_mav.offboard.bench", "measure_lockstep"),
    "latency": ("quadfo_mav.offboard.bench", "measure_latency"),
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
    # Each call also waits ~5 s for its client process to time out after the measurement: few repeats.
    try:
        for _ in range(1 if quick else min(repeats, 3)):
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


def mavlink_lockstep(ctx: dict, repeats: int, quick: bool) -> dict:
    details: dict = {"sitl_side": _sitl_side(repeats, quick)}
    f, why = _hook("lockstep")
    if f is None:
        return {"rtf_mavlink_lockstep": None, "details": details, "not_measured": {"rtf_mavlink_lockstep": why}}
    return {"rtf_mavlink_lockstep": None, "details": details,
            "not_measured": {"rtf_mavlink_lockstep": "bench adapter for the lockstep hook not written yet"}}


def mavlink_latency(ctx: dict, repeats: int, quick: bool) -> dict:
    f, why = _hook("latency")
    out = {"latency_us_p50": None, "latency_us_p99": None, "details": {}}
    if f is None:
        out["not_measured"] = {"latency_us_p50": why, "latency_us_p99": why}
        return out
    out["not_measured"] = {k: "bench adapter for the latency hook not written yet"
                           for k in ("latency_us_p50", "latency_us_p99")}
    return out
