"""The issue-13 speed figure: a tuning run of one controller (CMA-ES over the default tuning sample) on the paper
scenario, timed end to end, with CPU time beside wall time and a plain-Python RK4 floor measured in the same run.

    python -m quadfo_mav.bench.tune [--controller ptfsmc] [--engine vector|scalar] [--accel numpy|numba]
                                    [--evaluations 12] [--duration 80] [--dt S] [--jobs 2] [--target 2000]

It runs :func:`quadfo_mav.tuning.tuner.run` (the starting gains, then whole CMA-ES generations) for
``evaluations`` into a temporary directory with the evaluator of ``engine`` over ``jobs`` processes, and
reports the wall and CPU time (this process and its workers), the µs per vehicle-step, the floor (wall and
CPU; CPU time per vehicle-step is given in CPU floor steps, wall in wall floor steps) and the ratios, the load average before and after, and the time ``target`` evaluations would take at the measured
rate per evaluation. That last figure is an extrapolation (linear in evaluations; a flight's cost is
linear in its steps, except that flights which diverge stop early): it is labelled as one.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import tempfile
import time
from pathlib import Path

from .vector import rk4_floor_us


def _cpu_s() -> float:
    """CPU time of this process and its reaped children (the pool's workers once it is shut down)."""
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def measure(controller: str = "ptfsmc", engine: str = "vector", evaluations: int = 12, duration_s: float = 80.0,
            jobs: int = 2, target: int = 2000, seed: int = 0, floor_steps: int = 20000, accel: str = "numpy",
            dt_s: float | None = None) -> dict:
    from ..tuning import sample as sampling
    from ..tuning import tuner
    from ..tuning.session import TuneArgs, make_problem
    from ..tuning.settings import load_tuning
    from ..tuning.space import start_values
    from ..tuning.vector_evaluate import make_evaluator

    settings = load_tuning()
    settings["flight"] = dict(settings["flight"], duration_s=duration_s, **({"dt_s": dt_s} if dt_s else {}))
    a = TuneArgs(controller, output="torque", jobs=jobs)
    problem = make_problem(a, settings)
    samples = sampling.draw(settings["sample"], settings["sample"]["size"], seed)
    start = start_values(problem.gains, problem.space, controller)
    opt = settings["optimiser"]
    load0 = os.getloadavg()
    floor0, floor0_cpu = rk4_floor_us(floor_steps), rk4_floor_us(floor_steps, clock=time.process_time)
    cpu0, t0 = _cpu_s(), time.perf_counter()
    ev = make_evaluator(problem, engine, jobs, accel)  # numba: compiled (or loaded from its cache) in here
    try:
        with tempfile.TemporaryDirectory(prefix="quadfo-bench-tune-") as d:
            st = tuner.run(ev, problem.space, start, samples, settings["objective"], evaluations, seed,
                           opt["sigma0"], opt["popsize"], Path(d), "bench")
    finally:
        ev.close()
    wall, cpu = time.perf_counter() - t0, _cpu_s() - cpu0
    floor = 0.5 * (floor0 + rk4_floor_us(floor_steps))
    floor_cpu = 0.5 * (floor0_cpu + rk4_floor_us(floor_steps, clock=time.process_time))
    flights = st.evaluations * len(samples)
    steps = flights * round(problem.scenario.duration_s / problem.dt_s)
    us_step_cpu = cpu * 1e6 / steps
    return {
        "controller": controller, "engine": engine, "accel": accel if engine == "vector" else None,
        "jit_s": getattr(ev, "jit_s", None), "jobs": jobs, "evaluations": st.evaluations,
        "generations": len(st.generations), "popsize": int(st.es.popsize), "flights": flights,
        "flight_s": problem.scenario.duration_s, "dt_s": problem.dt_s,
        "control_dt_s": sorted({problem.control_dt_of(s) for s in samples}), "vehicle_steps": steps,
        "wall_s": round(wall, 2), "cpu_s": round(cpu, 2), "cpu_per_wall": round(cpu / wall, 2),
        "cpu_us_per_vehicle_step": round(us_step_cpu, 2), "rk4_floor_us": round(floor, 3),
        "rk4_floor_cpu_us": round(floor_cpu, 3),
        "cpu_per_vehicle_step_in_floor_steps": round(us_step_cpu / floor_cpu, 2),
        "wall_per_vehicle_step_in_floor_steps": round(wall * 1e6 / steps / floor, 2),
        "wall_s_per_evaluation": round(wall / st.evaluations, 3), "cpu_s_per_evaluation": round(cpu / st.evaluations, 3),
        "extrapolated": {"evaluations": target, "wall_s_at_this_load": round(wall / st.evaluations * target),
                         "cpu_s": round(cpu / st.evaluations * target),
                         "wall_s_on_jobs_idle_cores": round(cpu / st.evaluations * target / jobs)},
        "best_score": st.best["score"], "start_score": st.start_score,
        "load_average_before": load0, "load_average_after": os.getloadavg(),
    }


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m quadfo_mav.bench.tune", description=__doc__.split("\n\n")[0])
    p.add_argument("--controller", default="ptfsmc")
    p.add_argument("--engine", default="vector", choices=("vector", "scalar"))
    p.add_argument("--evaluations", type=int, default=12, help="budget of the measured run (default 12: the "
                                                                  "start and one generation of 11)")
    p.add_argument("--duration", type=float, default=80.0, help="flight length in s (default 80: the paper scenario)")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--target", type=int, default=2000)
    p.add_argument("--accel", default="numpy", choices=("numpy", "numba"), help="the vector engine's implementation")
    p.add_argument("--dt", type=float, default=None, help="plant step in s (default: config/tuning.yaml's flight)")
    a = p.parse_args(argv)
    print(json.dumps(measure(a.controller, a.engine, a.evaluations, a.duration, a.jobs, a.target, accel=a.accel,
                             dt_s=a.dt), indent=1))


if __name__ == "__main__":
    main()
