"""Resident memory over a long simulated flight, to show that the control loop's memory is flat.

Measured in a fresh child process (``python -m quadfo_mav.bench.memory``), so that what the rest of the
bench allocated (full-memory GL buffers, recordings) does not count. The child flies PTFSMC on the plant
through the paper scenario and then holds the last waypoint, for ``duration`` simulated seconds (10 min by
default; the 1 h soak belongs to the robustness issue), in a streaming closed loop that keeps nothing per
sample: ``plant.to_vehicle_state`` → ``controller.update(state, scenario.reference(t))`` → ``allocate`` →
``plant.step(..., scenario.disturbance(t), dt)``. It samples VmRSS every ``every`` simulated seconds.

Reported: the peak RSS of the child (VmHWM) at the end of the flight, RSS at each sample, and the growth
from the end of the first tenth of the flight (after start-up allocations) to the end. Then, in the same
child and separately, the RSS that :func:`quadfo_mav.simulate.simulate` adds for the 80 s scenario, since it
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

from .timing import peak_rss_mb, rss_mb


def _sig(x: float) -> float:
    return float(f"{x:.4g}")


def child(duration_s: float, every_s: float, simulate_s: float) -> dict:
    """The measurement itself (runs in the child process)."""
    from quadfo_mav.config import load_vehicle
    from quadfo_mav.model import allocate
    from quadfo_mav.plant import Plant
    from quadfo_mav.scenario import load_scenario

    from .control import DT_S, build

    vehicle = load_vehicle()
    scenario = load_scenario("paper")
    plant = Plant(vehicle)
    ctl = build("ptfsmc", vehicle, scenario)
    ctl.reset()
    dt = DT_S
    n = int(round(duration_s / dt))
    per = max(1, int(round(every_s / dt)))
    rss0 = rss_mb()
    samples = []
    x = plant.initial_state(scenario.start_pos_nwu_m, scenario.start_yaw_rad)
    ref, dist, vstate, update, step = (scenario.reference, scenario.disturbance, plant.to_vehicle_state,
                                       ctl.update, plant.step)
    w0 = time.perf_counter()
    for i in range(n):
        t = i * dt
        if i % per == 0:
            samples.append((round(t, 3), round(rss_mb(), 3)))
        cmd = update(vstate(t, x), ref(t)).command
        omega, _ = allocate(vehicle, cmd.thrust_n, cmd.torque_flu_nm)
        x = step(x, omega, dist(t), dt)
    wall = time.perf_counter() - w0
    samples.append((round(n * dt, 3), round(rss_mb(), 3)))
    peak = peak_rss_mb()
    warm = next(s for s in samples if s[0] >= 0.1 * duration_s)
    out = {
        "loop": {
            "what": "streaming closed loop ptfsmc + plant, paper scenario then hold, nothing kept per sample",
            "simulated_s": n * dt,
            "wall_s": round(wall, 2),
            "rss_start_mb": round(rss0, 2),
            "rss_samples_mb": samples,
            "rss_after_warmup_mb": warm[1],
            "warmup_end_s": warm[0],
            "rss_end_mb": samples[-1][1],
            "growth_after_warmup_mb": round(samples[-1][1] - warm[1], 3),
            "growth_mb_per_sim_hour": _sig((samples[-1][1] - warm[1]) / max(n * dt - warm[0], 1e-9) * 3600.0),
            "peak_rss_mb": round(peak, 2),
            "final_state_finite": all(v == v and abs(v) < 1e12 for v in x),
        }
    }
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


def run(ctx: dict, quick: bool, duration_s: float | None = None) -> dict:
    from .control import _missing

    missing = _missing(("quadfo_mav.controllers", "quadfo_mav.scenario"))
    if missing:
        return {"peak_rss_mb": None, "details": {}, "not_measured": {"peak_rss_mb": missing}}
    duration = duration_s if duration_s is not None else (5.0 if quick else 600.0)
    every = max(duration / 60.0, 0.25)
    simulate_s = 1.0 if quick else 80.0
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
