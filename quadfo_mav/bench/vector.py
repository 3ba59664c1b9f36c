"""The batched simulator's speed (issue 12, part 2): vehicle-steps per second, memory, and the campaign figure.

What is timed: :func:`quadfo_mav.vector.simulate_flights` flying PTFSMC (the paper's controller, 1 kHz
physics and control, sumexp operators, land detector on) through the paper scenario, each flight with its own
sampled mass (0.8–1.2), inertia (0.8–1.2), motor time constant (15–30 ms), disturbance scale (0–1.5) and
initial offset (0–0.3 m), without a record (the campaign path). A vehicle-step is one flight advanced by one
plant step and its control tick.

The floor, measured in the same run: one plain-Python RK4 step of the same quadrotor
(:meth:`quadfo_mav.plant.Plant.step`, the scalar reference's, 1 ms, hovering), µs per step. The ratio is
``floor µs / batched µs per vehicle-step``: how many plain-Python RK4 steps the batched engine replaces, which
compares across machines (the batched step also runs the controller, which the floor does not).

``measure(sizes, duration_s)`` gives the table for N = 1, 64, 1024, 8192; ``campaign(flights, duration_s,
workers)`` times a whole campaign split over worker processes (the issue's figure: 1 000 flights of the 80 s
scenario on 2 cores). Both take ``accel='numpy'|'numba'`` (the NumPy engine or its compiled form):

    python -m quadfo_mav.bench.vector [--accel numba]
    python -m quadfo_mav.bench.vector campaign 1000 80.0 2 [--accel numba]
"""
from __future__ import annotations

import math
import os
import time
import tracemalloc
from typing import Sequence

import numpy as np


def _setup(n: int, seed: int = 12):
    """PTFSMC for the nominal vehicle and n sampled plants/starts/disturbance scales (the campaign's draw)."""
    from ..experiment import prepare

    exp = prepare(controllers=["ptfsmc"])
    ctrl = exp.build("ptfsmc")
    v = exp.vehicle
    rng = np.random.default_rng(seed)
    plants = [v.replace(mass_kg=v.mass_kg * rng.uniform(0.8, 1.2),
                        inertia_kg_m2=tuple(i * rng.uniform(0.8, 1.2) for i in v.inertia_kg_m2),
                        motor_time_constant_s=rng.uniform(0.015, 0.03)) for _ in range(n)]
    r, a = rng.uniform(0.0, 0.3, n), rng.uniform(0.0, 2.0 * math.pi, n)
    starts = np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros(n)])
    kw = dict(models=[v] * n, starts_nwu_m=starts, disturbance_scale=rng.uniform(0.0, 1.5, n),
              land_detector=exp.land_detector)
    return exp, [ctrl] * n, plants, kw


def rk4_floor_us(steps: int = 20000, repeats: int = 5, clock=time.perf_counter) -> float:
    """µs per plain-Python RK4 step (Plant.step at hover, 1 ms), median of ``repeats`` blocks (``clock``:
    wall by default; time.process_time for CPU)."""
    from ..config import load_vehicle
    from ..plant import NO_DISTURBANCE, Plant

    p = Plant(load_vehicle())
    w = p.params.hover_rotor_speed_rad_s
    cmd = (w, w, w, w)
    out = []
    for _ in range(repeats):
        x = p.initial_state((0.0, 0.0, 1.0), 0.0, w)
        t0 = clock()
        for _ in range(steps):
            x = p.step(x, cmd, NO_DISTURBANCE, 1e-3)
        out.append((clock() - t0) / steps * 1e6)
    return float(np.median(out))


def _fly(n: int, duration_s: float, accel: str = "numpy") -> tuple[float, float]:
    """(wall, CPU) seconds of one batch of n flights over duration_s of the paper scenario, on the batched
    simulator's ``accel`` implementation ('numpy' or 'numba', compiled beforehand: see :func:`measure`)."""
    from ..vector.accel import flights_function

    simulate_flights = flights_function(accel)
    exp, ctrls, plants, kw = _setup(n)
    t0, c0 = time.perf_counter(), time.process_time()
    simulate_flights(ctrls, plants, exp.scenario, duration_s=duration_s, **kw)
    return time.perf_counter() - t0, time.process_time() - c0


def _peak_mb(n: int, duration_s: float, accel: str = "numpy") -> float:
    """Peak traced memory (MB: Python objects and numpy arrays, which hold all of the compiled path's state too)
    of a batch of n flights, without a record."""
    from ..vector.accel import flights_function

    simulate_flights = flights_function(accel)
    exp, ctrls, plants, kw = _setup(n)
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        simulate_flights(ctrls, plants, exp.scenario, duration_s=duration_s, **kw)
        return tracemalloc.get_traced_memory()[1] / 1e6
    finally:
        tracemalloc.stop()


def _jit_s(accel: str) -> float | None:
    """Seconds to compile (or load from numba's cache) the compiled path; None for NumPy."""
    if accel != "numba":
        return None
    from ..vector.jit_engine import warm_up

    return warm_up()


def measure(sizes: Sequence[int] = (1, 64, 1024, 8192), duration_s: float | Sequence[float] = 1.0,
            floor_steps: int = 20000, accel: str = "numpy") -> dict:
    """Vehicle-steps per second and memory for each N (one process), with the floor of the same run.

    ``duration_s``: simulated seconds per N (one value, or one per size; short runs time the same per-step
    work, steps are independent of t apart from the scenario's phases). ``accel``: 'numpy' or 'numba' (its
    compilation, or loading from the cache, is timed apart: ``jit_s``)."""
    durations = list(duration_s) if isinstance(duration_s, (list, tuple)) else [float(duration_s)] * len(sizes)
    load0 = os.getloadavg()
    jit_s = _jit_s(accel)
    floor_before = rk4_floor_us(floor_steps)
    floor_cpu_before = rk4_floor_us(floor_steps, clock=time.process_time)
    rows = {}
    for n, d in zip(sizes, durations):
        wall, cpu = _fly(n, d, accel)
        steps = int(round(d / 1e-3))
        vs = n * steps / wall
        rows[str(n)] = {"flights": n, "simulated_s": d, "wall_s": round(wall, 3), "cpu_s": round(cpu, 3),
                        "vehicle_steps_per_s": vs, "us_per_vehicle_step": 1e6 / vs,
                        "cpu_us_per_vehicle_step": cpu * 1e6 / (n * steps),
                        "real_time_factor_aggregate": n * d / wall,
                        "peak_mb": round(_peak_mb(n, min(d, 0.05), accel), 1)}
    floor_after = rk4_floor_us(floor_steps)
    floor_cpu_after = rk4_floor_us(floor_steps, clock=time.process_time)
    floor = 0.5 * (floor_before + floor_after)
    floor_cpu = 0.5 * (floor_cpu_before + floor_cpu_after)
    for r in rows.values():
        r["ratio_to_rk4_floor"] = floor / r["us_per_vehicle_step"]
        r["cpu_ratio_to_rk4_floor"] = floor_cpu / r["cpu_us_per_vehicle_step"]
    return {"accel": accel, "jit_s": jit_s, "rk4_floor_us": floor, "rk4_floor_us_before_after": [floor_before, floor_after],
            "rk4_floor_cpu_us": floor_cpu, "load_average_start_end": [load0, os.getloadavg()], "by_flights": rows}


def _worker(args):
    n, lo, hi, duration_s, accel = args
    from ..vector.accel import flights_function

    simulate_flights = flights_function(accel)
    exp, ctrls, plants, kw = _setup(n)
    sub = {k: (v[lo:hi] if isinstance(v, (list, np.ndarray)) else v) for k, v in kw.items()}
    t0, c0 = time.perf_counter(), time.process_time()
    r = simulate_flights(ctrls[lo:hi], plants[lo:hi], exp.scenario, duration_s=duration_s, **sub)
    return time.perf_counter() - t0, int(np.isnan(r.diverged_at_s).sum()), time.process_time() - c0


def campaign(flights: int = 1000, duration_s: float = 80.0, workers: int = 2, floor_steps: int = 20000,
             accel: str = "numpy") -> dict:
    """Wall time of ``flights`` PTFSMC flights of ``duration_s`` of the paper scenario, split evenly over
    ``workers`` processes (each a batch), and the aggregate real-time factor; floor measured alongside.

    ``wall_s`` is end to end (process start, the controller's design with its ``auto`` switching gain, the
    compiled path's JIT or cache load (numba), the simulation); ``worker_wall_s`` and ``worker_cpu_s`` the
    simulation alone in each worker; ``cpu_s_all`` this process and its workers. No metrics: the whole
    ``quadfo-mav sim --runs`` (metrics and tables included) is the acceptance command (docs/performance.md)."""
    import resource
    from concurrent.futures import ProcessPoolExecutor

    def cpu_all() -> float:
        a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
        return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime

    floor_before = rk4_floor_us(floor_steps)
    bounds = np.linspace(0, flights, workers + 1).astype(int)
    jobs = [(flights, int(a), int(b), duration_s, accel) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
    t0, cpu0 = time.perf_counter(), cpu_all()
    jit_s = _jit_s(accel)
    with ProcessPoolExecutor(max_workers=len(jobs)) as pool:
        parts = list(pool.map(_worker, jobs))
    wall, cpu_s_all = time.perf_counter() - t0, cpu_all() - cpu0
    floor = 0.5 * (floor_before + rk4_floor_us(floor_steps))
    vs = flights * duration_s / 1e-3 / wall
    return {"accel": accel, "jit_s": jit_s, "cpu_s_all": round(cpu_s_all, 2),
            "flights": flights, "simulated_s": duration_s, "workers": len(jobs), "wall_s": round(wall, 2),
            "worker_wall_s": [round(p[0], 2) for p in parts], "worker_cpu_s": [round(p[2], 2) for p in parts],
            "cpu_us_per_vehicle_step": sum(p[2] for p in parts) * 1e6 / (flights * duration_s / 1e-3),
            "completed": sum(p[1] for p in parts),
            "real_time_factor_aggregate": flights * duration_s / wall, "vehicle_steps_per_s": vs,
            "rk4_floor_us": floor, "ratio_to_rk4_floor": floor / (1e6 / vs), "load_average": os.getloadavg()}


REGIMES = (("torque", "perfect"), ("torque", "mocap"), ("torque", "gps"), ("attitude", "perfect"),
           ("attitude", "gps"))
"""(output, sensing profile) pairs timed by :func:`regimes`."""


def regimes(n: int = 64, duration_s: float = 2.0, scalar_flights: int = 2, controller: str = "ptfsmc",
            floor_steps: int = 20000, pairs: Sequence[tuple[str, str]] = REGIMES) -> dict:
    """CPU µs per vehicle-step of the batched engine (one batch of ``n`` flights) and of simulate()
    (``scalar_flights`` flights) for each (output, sensing profile) of ``pairs``: ``controller`` at 1 kHz
    physics, the flights of :func:`_setup`, attitude output with the controller every 2 ms and the autopilot's
    attitude loop every 1 ms step, each flight its own noise seed. CPU time, as the machine is shared; the
    floor (plain-Python RK4 step, CPU) measured before and after."""
    import copy

    from ..experiment import prepare
    from ..plant import Plant
    from ..simulate import simulate
    from ..vector import simulate_flights

    load0 = os.getloadavg()
    floor0 = rk4_floor_us(floor_steps, clock=time.process_time)
    out = {}
    for output, profile in pairs:
        exp = prepare(controllers=[controller], output=output, sensors=profile,
                      control_dt_s=0.002 if output == "attitude" else None)
        _, _, plants, kw = _setup(n)
        ctrl = exp.build(controller)
        sensors = None if profile == "perfect" else exp.sensors
        cdt = exp.sim_control_dt_s
        seeds = list(range(n))
        sc = exp.scenario.replace(duration_s=duration_s)
        c0 = time.process_time()
        simulate_flights([ctrl] * n, plants, sc, control_dt_s=cdt, noise_seed=seeds, sensors=sensors, **kw)
        vec = (time.process_time() - c0) * 1e6 / (n * round(duration_s / exp.dt_s))
        c0 = time.process_time()
        for i in range(scalar_flights):
            sci = sc.replace(start_pos_nwu_m=tuple(kw["starts_nwu_m"][i].tolist()),
                             disturbance_scale=sc.disturbance_scale * kw["disturbance_scale"][i])
            simulate(copy.deepcopy(ctrl), Plant(plants[i]), sci, control_dt_s=cdt, seed=i, alloc_params=exp.vehicle,
                     land_detector=exp.land_detector, sensors=sensors)
        sca = (time.process_time() - c0) * 1e6 / (scalar_flights * round(duration_s / exp.dt_s))
        out[f"{output}/{profile}"] = {"vector_cpu_us_per_vehicle_step": round(vec, 2),
                                      "scalar_cpu_us_per_vehicle_step": round(sca, 2),
                                      "speedup_cpu": round(sca / vec, 2)}
    floor = 0.5 * (floor0 + rk4_floor_us(floor_steps, clock=time.process_time))
    for r in out.values():
        r["vector_ratio_to_rk4_floor"] = round(floor / r["vector_cpu_us_per_vehicle_step"], 3)
        r["scalar_ratio_to_rk4_floor"] = round(floor / r["scalar_cpu_us_per_vehicle_step"], 3)
    return {"controller": controller, "flights": n, "scalar_flights": scalar_flights, "simulated_s": duration_s,
            "rk4_floor_cpu_us": round(floor, 2), "load_average_start_end": [load0, os.getloadavg()], "by_regime": out}


if __name__ == "__main__":  # python -m quadfo_mav.bench.vector [campaign ARGS | regimes ARGS] [--accel A]
    import json
    import sys

    argv = sys.argv[1:]
    accel = "numpy"
    if "--accel" in argv:
        i = argv.index("--accel")
        accel = argv[i + 1]
        del argv[i:i + 2]
    nums = [float(a) if "." in a else int(a) for a in argv[1:]]
    if argv[:1] == ["campaign"]:
        print(json.dumps(campaign(*nums, accel=accel), indent=1))
    elif argv[:1] == ["regimes"]:
        print(json.dumps(regimes(*nums), indent=1))
    else:
        print(json.dumps(measure(duration_s=(1.0, 1.0, 0.25, 0.1), accel=accel), indent=1))
