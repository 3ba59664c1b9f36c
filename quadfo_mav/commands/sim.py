"""`quadfo-mav sim`: run controllers on the plant in-process (the paper's experiment), no MAVLink.

    quadfo-mav sim [--scenario paper] [--controller ptfsmc --controller pttsmm --controller pid]
                   [--out DIR] [--config FILE] [--fractional-method M] [--duration S] [--dt S]
                   [--control-dt S] [--seed N] [--output torque|attitude] [--sensors perfect|mocap|gps|all]
                   [--no-plots] [--save-every K]
    quadfo-mav sim --runs N --vary PARAM=LO:HI [--vary ...] [--jobs J | --scheduler tcp://HOST:8786]
                   [--shard-size K] ...   (a campaign: quadfo_mav/batch.py, docs/campaigns.md)

Writes a run directory (docs/run-directory.md): metrics.json (deterministic), timeseries-<controller>.npz,
config.yaml (every value used), the PNGs of the paper's figures 3-11, report.md, timing.json (wall-clock
speed, the only non-deterministic file). Progress goes to stderr (a bar on a terminal, else one line per
controller at its end); the summary table to stdout.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import TextIO

import yaml

from ..config import ConfigError
from ..experiment import Experiment, prepare
from ..progress import progress
from ..report import dump_metrics, summary_table, write_report


def add_arguments(parser: argparse.ArgumentParser) -> None:
    # Values are parsed and checked in run(), so that a bad one gives one line, not argparse's usage block.
    parser.add_argument("--scenario", default="paper", metavar="NAME|FILE",
                        help="bundled scenario name (config/scenarios/) or a YAML path (default: paper)")
    parser.add_argument("--controller", action="append", metavar="NAME",
                        help="ptfsmc, pttsmm or pid; repeat for several (default: all three)")
    parser.add_argument("--out", metavar="DIR", help="run directory (default: runs/sim-<timestamp>)")
    parser.add_argument("--config", metavar="FILE",
                        help="YAML with sections vehicle/ptfsmc/pttsmm/pid/scenario overriding the bundled values")
    parser.add_argument("--fractional-method", metavar="M", help="sumexp (default), oustaloup or gl (PTFSMC)")
    parser.add_argument("--duration", metavar="S", help="simulated time in s (default: the scenario's)")
    parser.add_argument("--dt", default="0.001", metavar="S", help="plant step in s (default 0.001)")
    parser.add_argument("--control-dt", metavar="S", help="controller period in s, a multiple of --dt (default: --dt)")
    parser.add_argument("--seed", default="0", metavar="N", help="seed of sensor noise and batch sampling (default 0)")
    parser.add_argument("--output", default="torque", metavar="torque|attitude",
                        help="torque: the controller's own attitude law (default); attitude: an autopilot's attitude "
                             "loop (PX4's, pid.yaml) flies its attitude setpoint every --dt, as SET_ATTITUDE_TARGET")
    parser.add_argument("--sensors", metavar="P",
                        help="what the controllers see: perfect (the plant state), mocap, gps (config/sensors.yaml; "
                             "default: its profile, perfect), or all: one run directory per profile under --out "
                             "and a comparison.md/comparison.json of the three")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG figures (report.md still written)")
    parser.add_argument("--save-every", default="1", metavar="K",
                        help="store every K-th sample in timeseries-*.npz (default 1: all; metrics always use all)")
    batch = parser.add_argument_group("batch mode (Monte-Carlo)")
    batch.add_argument("--runs", metavar="N", help="number of sampled runs per controller")
    batch.add_argument("--vary", action="append", metavar="PARAM=LO:HI",
                       help="mass, inertia, motor_time_constant, disturbance (factors) or initial_error (m); "
                            "sensors=perfect,mocap,gps draws each run's sensing profile from the list; repeatable")
    batch.add_argument("--jobs", metavar="J", help="local worker processes (default: all cores)")
    batch.add_argument("--scheduler", metavar="tcp://HOST:8786",
                       help="run the shards on this Dask distributed cluster instead (docs/campaigns.md)")
    batch.add_argument("--shard-size", metavar="K", help="flights per task (default: the engine's choice)")
    batch.add_argument("--engine", metavar="E",
                       help="vector (the flights of a shard flown together as arrays; the default: every output and "
                            "sensing profile) or scalar (one simulate() per flight)")
    batch.add_argument("--accel", metavar="auto|numpy|numba",
                       help="the vector engine's implementation: numpy, numba (compiled: torque output, perfect "
                            "sensing; pip install 'quadfo-mav[fast]'), or auto (default: numba where installed and "
                            "it can fly the campaign, else numpy); same results")


def _int(name: str, value: str | None, lo: int, default: int | None = None) -> int | None:
    if value is None:
        return default
    try:
        v = int(value)
    except ValueError:
        raise ConfigError(f"{name} {value!r} is not allowed: expected a whole number >= {lo}") from None
    if v < lo:
        raise ConfigError(f"{name} {value!r} is not allowed: expected a whole number >= {lo}")
    return v


class SimProgress:
    """``simulate()``'s ``progress(k, n)`` callback driving a :mod:`quadfo_mav.progress` bar in simulated
    seconds (so its rate is the real-time factor)."""

    def __init__(self, bar, duration_s: float):
        self.bar, self.duration, self.t = bar, duration_s, 0.0

    def __call__(self, k: int, n: int) -> None:
        t = self.duration * min(k, n - 1) / max(n - 1, 1)
        self.bar.update(t - self.t)
        self.t = t


def run(args: argparse.Namespace) -> int:
    # Cheap checks of the command line first, then the configuration files.
    seed = _int("--seed", args.seed, 0, 0)
    save_every = _int("--save-every", args.save_every, 1, 1)
    batch = args.runs is not None or bool(args.vary)
    for opt, value in (("--jobs", args.jobs), ("--scheduler", args.scheduler), ("--shard-size", args.shard_size),
                       ("--accel", args.accel)):
        if value is not None and not batch:
            raise ConfigError(f"{opt} needs --runs N (it is an option of campaigns)")
    if args.jobs is not None and args.scheduler is not None:
        raise ConfigError("--jobs and --scheduler exclude each other: --jobs is for this machine, the cluster's "
                          "workers are started with 'dask worker'")
    if batch:
        from ..batch import default_engine, parse_vary, run_batch

        runs = _int("--runs", args.runs, 1, None)
        if runs is None:
            raise ConfigError("--vary needs --runs N (the number of sampled runs)")
        jobs = _int("--jobs", args.jobs, 1, None)
        shard = _int("--shard-size", args.shard_size, 1, None)
        parse_vary(args.vary or [])
    from ..sensing import PROFILES

    if args.sensors is not None and args.sensors not in PROFILES + ("all",):
        raise ConfigError(f"--sensors {args.sensors!r} is not allowed: expected one of {', '.join(PROFILES + ('all',))}")
    profiles = PROFILES if args.sensors == "all" else (args.sensors,)
    if batch and len(profiles) > 1:
        raise ConfigError("--sensors all runs single experiments; give one profile with --runs")
    exps = [prepare(scenario=args.scenario, controllers=args.controller, config_file=args.config,
                    fractional_method=args.fractional_method, duration_s=args.duration, dt_s=args.dt,
                    control_dt_s=args.control_dt, seed=seed, output=args.output, sensors=p) for p in profiles]
    out = Path(args.out) if args.out else Path("runs") / time.strftime("sim-%Y%m%d-%H%M%S")
    if batch:
        return run_batch(exps[0], runs, args.vary or [], jobs, out, scheduler=args.scheduler, shard_flights=shard,
                         engine_name=args.engine or default_engine(exps[0]), accel=args.accel)
    if len(exps) == 1:
        return run_single(exps[0], out, plots=not args.no_plots, save_every=save_every)
    from ..comparison import write_comparison

    docs = {}
    for exp in exps:
        print(f"== sensors: {exp.sensor_profile}", file=sys.stdout)
        run_single(exp, out / exp.sensor_profile, plots=not args.no_plots, save_every=save_every)
        docs[exp.sensor_profile] = json.loads((out / exp.sensor_profile / "metrics.json").read_text(encoding="utf-8"))
    path = write_comparison(out, docs)
    print(f"comparison of the sensing regimes: {path}", file=sys.stdout)
    return 0


def run_single(exp: Experiment, out: Path, plots: bool = True, save_every: int = 1, stderr: TextIO | None = None,
               stdout: TextIO | None = None) -> int:
    err = sys.stderr if stderr is None else stderr
    so = sys.stdout if stdout is None else stdout
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ConfigError(f"--out {str(out)!r}: cannot create the run directory: {e.strerror}") from None
    results, timing, gains_used = {}, {}, {}
    for name in exp.controllers:
        t0 = time.perf_counter()
        ctrl = exp.build(name)
        build_s = time.perf_counter() - t0
        h = getattr(ctrl, "switching_gain", None)
        if h is not None:
            gains_used[name] = tuple(float(v) for v in h)
        with progress(total=exp.duration_s, unit="sim s", desc=name, stream=err) as bar:
            res = exp.run(name, controller=ctrl, progress=SimProgress(bar, exp.duration_s))
        results[name] = res
        timing[name] = {"build_s": build_s, "sim_wall_s": res.wall_s, "real_time_factor": res.real_time_factor,
                        "plant_steps": res.steps}
        res.series.thin(save_every).save_npz(out / f"timeseries-{name}.npz")

    doc = exp.metrics_doc(results)
    (out / "metrics.json").write_text(dump_metrics(doc), encoding="utf-8")
    config = exp.resolved_config(gains_used)
    (out / "config.yaml").write_text(
        "# Every value this run used: bundled config/ merged with --config (quadfo-mav sim).\n"
        + yaml.safe_dump(config, sort_keys=False, allow_unicode=True), encoding="utf-8")
    (out / "timing.json").write_text(json.dumps(timing, indent=1) + "\n", encoding="utf-8")
    write_report(out, {n: r.series for n, r in results.items()}, doc, config, figures=plots)

    print(summary_table(doc, {n: t["real_time_factor"] for n, t in timing.items()}), file=so)
    for name, h in gains_used.items():
        print(f"{name} switching gain used (x, y, z, φ, θ, ψ): " + ", ".join(f"{v:.4g}" for v in h), file=so)
    for name, r in results.items():
        if r.diverged_at_s is not None:
            print(f"{name}: diverged at t = {r.diverged_at_s:.3f} s ({r.reason})", file=so)
    print(f"run directory: {out}  (report.md, metrics.json, timeseries-*.npz, config.yaml)", file=so)
    return 0
