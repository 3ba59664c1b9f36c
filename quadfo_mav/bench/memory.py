"""Resident memory over a long simulated flight, to show that the control loop's memory is flat.

Measured in a fresh child process (``python -m quadfo_mav.bench.memory``), so that what the rest of the
bench allocated (full-memory GL buffers, recordings) does not count. The child runs the product's in-process
loop, :func:`quadfo_mav.simulate.simulate`, with PTFSMC through the paper scenario and then its last waypoint
held, for ``duration`` simulated seconds (:data:`LONG_RUN_S` in a full bench; the 1 h soak belongs to the
robustness issue),
recording one sample per simulated second (``record_every``), and samples VmRSS from its progress callback
every ``every`` simulated seconds.

Reported: the peak RSS of the child (VmHWM) at the end of the flight, RSS at each sample, and the growth
from the end of the first tenth of the flight (after start-up allocations) to the end, and over the second
half of the flight. Then, in the same
child and separately, the memory that :func:`quadfo_mav.simulate.simulate` adds for :data:`SIMULATE_S` of the scenario, since it
keeps the whole time series in memory by design: the bytes it holds and its allocation peak, per simulated
second (tracemalloc), so a reader can size long runs.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

from .timing import peak_rss_mb, rss_mb

RECORD_EVERY = 1000
"""The long run keeps one sample per simulated second, so what it holds is the loop, not a recording."""


def _sig(x: float) -> float:
    return float(f"{x:.4g}")


def child(duration_s: float, every_s: float, simulate_s: float, record_every: int = RECORD_EVERY) -> dict:
    """The measurement itself (runs in the child process)."""
    from quadfo_mav.config import load_vehicle
    from quadfo_mav.plant import Plant
    from quadfo_mav.scenario import load_scenario
    from quadfo_mav.simulate import simulate

    from .control import DT_S, build

    vehicle = load_vehicle()
    scenario = load_scenario("paper")
    dt = DT_S
    per = max(1, int(round(every_s / dt)))
    ctl, plant = build("ptfsmc", vehicle, scenario), Plant(vehicle)
    rss0 = rss_mb()
    samples: list[tuple[float, float]] = []

    def progress(k: int, n: int) -> None:
        samples.append((round(min(k, n - 1) * dt, 3), round(rss_mb(), 3)))

    w0 = time.perf_counter()
    res = simulate(ctl, plant, scenario, dt_s=dt, duration_s=duration_s, record_every=record_every,
                   progress=progress, progress_every=per)
    wall = time.perf_counter() - w0
    samples.append((round(float(res.series.t_s[-1]), 3), round(rss_mb(), 3)))  # after simulate returned
    peak = peak_rss_mb()
    warm = next(s for s in samples if s[0] >= 0.1 * duration_s)
    half = next(s for s in samples if s[0] >= 0.5 * duration_s)
    flown = float(res.series.t_s[-1])
    out = {
        "loop": {
            "what": f"simulate(): ptfsmc on the plant, paper scenario then its last waypoint held, "
                    f"{duration_s:g} s simulated at 1 ms, every {record_every}th sample recorded",
            "simulated_s": flown,
            "diverged_at_s": res.diverged_at_s,
            "wall_s": round(wall, 2),
            "record_every": record_every,
            "rss_start_mb": round(rss0, 2),
            "rss_samples_mb": samples,
            "rss_after_warmup_mb": warm[1],
            "warmup_end_s": warm[0],
            "rss_end_mb": samples[-1][1],
            "growth_after_warmup_mb": round(samples[-1][1] - warm[1], 3),
            "growth_mb_per_sim_hour": _sig((samples[-1][1] - warm[1]) / max(flown - warm[0], 1e-9) * 3600.0),
            "growth_second_half_mb": round(samples[-1][1] - half[1], 3),
            "peak_rss_mb": round(peak, 2),
            "final_state_finite": bool(np.all(np.isfinite(res.series.pos_nwu_m[-1]))),
        }
    }
    del res
    if simulate_s > 0:
        import tracemalloc

        from quadfo_mav.simulate import simulate

        ctl2, plant2 = build("ptfsmc", vehicle, scenario), Plant(vehicle)
        tracemalloc.start()
        res = simulate(ctl2, plant2, scenario, dt_s=dt, duration_s=min(simulate_s, scenario.duration_s))
        held, peak_traced = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        sim_s = float(res.series.t_s[-1]) if len(res.series) else 0.0
        out["simulate"] = {
            "what": "quadfo_mav.simulate.simulate keeps the whole time series: bytes it allocated that are still "
                    "held with its result, and its allocation peak (tracemalloc, Python and numpy allocations)",
            "simulated_s": sim_s,
            "held_mb": round(held / 2**20, 3),
            "traced_peak_mb": round(peak_traced / 2**20, 3),
            "held_mb_per_sim_s": _sig(held / 2**20 / sim_s) if sim_s > 0 else None,
            "traced_peak_mb_per_sim_s": _sig(peak_traced / 2**20 / sim_s) if sim_s > 0 else None,
        }
        del res
    return out


LONG_RUN_S = 120.0
"""Simulated seconds of the long run (full mode): 2 minutes; flat memory shows after the first tenth."""
SIMULATE_S = 2.0
"""Simulated seconds of the tracemalloc'ed simulate() run (full mode; what it holds grows linearly)."""


def run(ctx: dict, quick: bool, duration_s: float | None = None) -> dict:
    from .control import _missing

    missing = _missing(("quadfo_mav.controllers", "quadfo_mav.scenario"))
    if missing:
        return {"peak_rss_mb": None, "details": {}, "not_measured": {"peak_rss_mb": missing}}
    duration = duration_s if duration_s is not None else (3.0 if quick else LONG_RUN_S)
    every = max(duration / 60.0, 0.2)
    simulate_s = 0.5 if quick else SIMULATE_S
    cmd = [sys.executable, "-m", "quadfo_mav.bench.memory", "--duration", str(duration), "--every", str(every),
           "--simulate", str(simulate_s)]
    env = dict(os.environ)
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=max(600.0, 20 * duration))
    except subprocess.TimeoutExpired:
        return {"peak_rss_mb": None, "details": {},
                "not_measured": {"peak_rss_mb": f"the memory child did not finish within {max(600.0, 20 * duration):g} s"}}
    if p.returncode != 0:
        tail = (p.stderr or p.stdout).strip().splitlines()[-3:]
        return {"peak_rss_mb": None, "details": {"stderr_tail": tail},
                "not_measured": {"peak_rss_mb": f"the memory child failed (exit {p.returncode}): {' | '.join(tail)}"}}
    data = json.loads(p.stdout.strip().splitlines()[-1])
    data["child_wall_s"] = round(time.perf_counter() - t0, 2)
    data["note"] = "the 1 h soak belongs to the robustness issue; this run is the bench's long run"
    return {"peak_rss_mb": data["loop"]["peak_rss_mb"], "details": data, "not_measured": {}}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m quadfo_mav.bench.memory")
    ap.add_argument("--duration", type=float, default=600.0, help="simulated seconds of the streaming loop")
    ap.add_argument("--every", type=float, default=10.0, help="simulated seconds between RSS samples")
    ap.add_argument("--simulate", type=float, default=80.0, help="seconds of simulate() to size (0: skip)")
    a = ap.parse_args(argv)
    print(json.dumps(child(a.duration, a.every, a.simulate)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
