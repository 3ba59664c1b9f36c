"""Campaign throughput: how many simulated seconds per wall second ``quadfo-mav sim --runs`` flies.

- ``rtf_campaign``: the campaign path as a user runs it, :func:`quadfo_mav.batch.run_batch` with the scalar
  engine on a local process pool over every core, into a temporary directory: ``flights`` flights of the
  paper scenario with PTFSMC at 1 kHz (plant and control), mass 0.8-1.2 and disturbance 0-1.5 sampled.
  The figure is the aggregate real-time factor, flights × simulated s / wall s, including the pool's
  start-up, the metrics and the tables (what a campaign waits for). One whole 80 s flight per core.
- ``rtf_campaign_batched``: the batched engine's campaign (issue 12, part 2): 1,000 flights of the paper
  scenario (its first seconds: :data:`BATCHED_CAMPAIGN`) with PTFSMC at 1 kHz, sampled mass, inertia, motor
  time constant, disturbance and start, split over one process per core
  (:func:`quadfo_mav.bench.vector.campaign`); beside it the batched engine's vehicle-steps per second and
  memory for N = 1, 64, 1024 and 8192 flights in one process (:func:`quadfo_mav.bench.vector.measure`).
  "Not measured" with the reason where that module is missing.

Both are also given in floor steps (:mod:`.floor`) by the bench: wall µs per vehicle-step / the floor.
"""
from __future__ import annotations

import importlib
import io
import json
import os
import tempfile
import time
from pathlib import Path

BATCHED = "quadfo_mav.bench.vector"
"""The batched engine's benchmark module (``campaign(flights, duration_s, workers)``, ``measure(sizes, duration_s)``)."""
BATCHED_CAMPAIGN = {False: (1000, 2.0), True: (8, 0.5)}
"""(flights, simulated s per flight) of the batched campaign on the NumPy path: (full, quick). The full bench
flies 1 000 flights of the first 2 s of the paper scenario so that the whole bench fits its 3 minutes (at
8 s this campaign alone took 45 s of the bench's 209 s, load 2-4, 18 Dec 2026 19:35 UTC); the figure is a
rate per vehicle-step (1 000 flights, 2 M vehicle-steps per worker), and
``quadfo_mav.bench.vector.campaign(flights=1000, duration_s=80.0)`` measures the whole 80 s one."""
BATCHED_CAMPAIGN_COMPILED = {False: (1000, 4.0), True: (8, 0.5)}
"""The same on the compiled path (--accel numba), 4 s per flight (23 s at 8 s in that bench)."""
BATCHED_SIZES = {False: ((1, 64, 1024, 8192), (1.0, 1.0, 0.25, 0.1)), True: ((1, 64), (0.2, 0.2))}
"""(N flights in one batch, simulated s for each N) of the vehicle-steps/s table: enough steps for a
stable rate at each N, no more (8192 flights x 0.1 s is 819,200 vehicle-steps)."""

SCALAR = {False: (1, 80.0), True: (1, 1.0)}
"""(flights per core, simulated s per flight) of the scalar campaign: (full, quick)."""


def _sig(x: float) -> float:
    return float(f"{x:.4g}")


def scalar(quick: bool) -> dict:
    from quadfo_mav.batch import run_batch
    from quadfo_mav.experiment import prepare

    per_core, duration = SCALAR[quick]
    workers = os.cpu_count() or 1
    flights = per_core * workers
    exp = prepare(controllers=["ptfsmc"], duration_s=duration)
    with tempfile.TemporaryDirectory(prefix="quadfo-bench-campaign-") as tmp:
        out = Path(tmp) / "c"
        t0, c0 = time.perf_counter(), time.process_time()
        rc = run_batch(exp, flights, ["mass=0.8:1.2", "disturbance=0:1.5"], workers, out, stderr=io.StringIO(),
                       stdout=io.StringIO())
        wall, cpu_parent = time.perf_counter() - t0, time.process_time() - c0
        if rc != 0:
            raise RuntimeError(f"run_batch exited {rc}")
        timing = json.loads((out / "timing.json").read_text())
        summary = json.loads((out / "summary.json").read_text())["summary"]["ptfsmc"]
    sim_s = flights * duration
    return {
        "what": f"quadfo_mav.batch.run_batch, scalar engine, {workers} local worker processes: {flights} flights of "
                f"the paper scenario ({duration:g} s), PTFSMC at 1 kHz, mass 0.8-1.2 and disturbance 0-1.5 sampled; "
                "wall from the call to the tables written (pool start-up, metrics, tables included)",
        "unit": "x real time (aggregate)",
        "flights": flights, "workers": workers, "simulated_s_per_flight": duration,
        "wall_s": _sig(wall), "campaign_loop_wall_s": _sig(timing["wall_s"]),
        "parent_cpu_s": _sig(cpu_parent),
        "rtf": _sig(sim_s / wall),
        "flights_per_s": _sig(flights / wall),
        "vehicle_steps_per_s": _sig(sim_s / exp.dt_s / wall),
        "diverged": summary["diverged"],
    }


def batched(quick: bool) -> tuple[dict | None, str]:
    try:
        mod = importlib.import_module(BATCHED)
    except ModuleNotFoundError as e:
        if e.name == BATCHED:
            return None, f"the batched engine's benchmark ({BATCHED}) has not landed"
        return None, f"{BATCHED} does not import ({type(e).__name__}: {e})"
    flights, duration = BATCHED_CAMPAIGN[quick]
    workers = os.cpu_count() or 1
    c = mod.campaign(flights=flights, duration_s=duration, workers=workers)
    sizes, durations = BATCHED_SIZES[quick]
    m = mod.measure(sizes=sizes, duration_s=durations)
    sim_s = c["flights"] * c["simulated_s"]
    by_n = m["by_flights"]
    return {
        "what": f"{BATCHED}.campaign: {c['flights']} flights of the paper scenario ({c['simulated_s']:g} s), PTFSMC "
                f"at 1 kHz, sampled parameters, split over {c['workers']} processes (one batch each)",
        "flights": c["flights"], "simulated_s_per_flight": c["simulated_s"], "workers": c["workers"],
        "wall_s": _sig(c["wall_s"]), "rtf": _sig(sim_s / c["wall_s"]),
        "vehicle_steps_per_s": _sig(sim_s / 1e-3 / c["wall_s"]),
        "diverged": c["flights"] - c["completed"],
        "vehicle_steps_per_s_by_n": {n: _sig(r["vehicle_steps_per_s"]) for n, r in by_n.items()},
        "peak_mb_by_n": {n: r["peak_mb"] for n, r in by_n.items()},
        "simulated_s_by_n": {n: r["simulated_s"] for n, r in by_n.items()},
        "source": {"campaign": c, "measure": m},
        "numba": _batched_numba(mod, *BATCHED_CAMPAIGN_COMPILED[quick], workers, sizes, durations),
    }, ""


def _batched_numba(mod, flights: int, duration: float, workers: int, sizes, durations) -> dict:
    """The same campaign and table on the compiled path (--accel numba), or why not."""
    from quadfo_mav.vector.accel import numba_available

    if not numba_available():
        return {"not_measured": "numba is not installed (pip install 'quadfo-mav[fast]')"}
    c = mod.campaign(flights=flights, duration_s=duration, workers=workers, accel="numba")
    m = mod.measure(sizes=sizes, duration_s=durations, accel="numba")
    sim_s = c["flights"] * c["simulated_s"]
    return {"wall_s": _sig(c["wall_s"]), "rtf": _sig(sim_s / c["wall_s"]), "jit_s": _sig(m["jit_s"]),
            "cpu_us_per_vehicle_step": _sig(c["cpu_us_per_vehicle_step"]),
            "vehicle_steps_per_s_by_n": {n: _sig(r["vehicle_steps_per_s"]) for n, r in m["by_flights"].items()},
            "peak_mb_by_n": {n: r["peak_mb"] for n, r in m["by_flights"].items()},
            "source": {"campaign": c, "measure": m}}


def run(ctx: dict, quick: bool) -> dict:
    details: dict = {}
    figures: dict = {"rtf_campaign": None, "rtf_campaign_batched": None}
    not_measured: dict = {}
    try:
        details["scalar"] = scalar(quick)
        figures["rtf_campaign"] = details["scalar"]["rtf"]
    except Exception as e:
        not_measured["rtf_campaign"] = f"the scalar campaign failed: {type(e).__name__}: {e}"
    try:
        rec, why = batched(quick)
    except Exception as e:
        rec, why = None, f"{BATCHED} failed: {type(e).__name__}: {e}"
    if rec is None:
        not_measured["rtf_campaign_batched"] = why
    else:
        details["batched"] = rec
        figures["rtf_campaign_batched"] = rec["rtf"]
    return {**figures, "details": details, "not_measured": not_measured}
