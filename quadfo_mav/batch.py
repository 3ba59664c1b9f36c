"""Campaigns (batch mode of ``quadfo-mav sim``): many sampled flights, sharded over workers, one metrics table.

    quadfo-mav sim --runs 200 --vary mass=0.8:1.2 --vary disturbance=0:2 --vary initial_error=0:0.5 --jobs 2
    quadfo-mav sim --runs 10000 --vary mass=0.8:1.2 --scheduler tcp://HOST:8786 --out runs/mc  # a Dask cluster

Parameters (``--vary PARAM=LO:HI``, uniform on [LO, HI]; ``PARAM=V`` fixes it):

- ``mass``: factor on the *plant's* mass;
- ``inertia``: factor on the plant's three moments of inertia (one factor for all three);
- ``motor_time_constant``: factor on the plant's motor time constant;
- ``disturbance``: factor on every disturbance of the scenario;
- ``initial_error``: distance (m) of the vehicle's start from the scenario's start, in a uniformly random
  horizontal direction (it still starts on the ground);
- ``sensors`` (``--vary sensors=perfect,gps``: a list, not a range): each run's sensing profile, drawn
  uniformly from the list (default: every run flies ``--sensors``).

Every run also has a noise seed of its own (``noise_seed`` in batch.csv), drawn from a stream of its own: the
sensor noise and the ``gps``/``mocap`` estimators of two runs are independent (one seed for all runs would fly
every run on the same noise), and it does not depend on which parameters vary.

The controllers are designed for the *nominal* vehicle and scenario (gains, switching gains, mixer): the
campaign measures robustness to what their designer did not know.

How it runs (docs/campaigns.md):

1. All samples are drawn up front from ``numpy.random.default_rng(seed)`` (in the order runs × sorted
   parameters): results do not depend on workers, shards or scheduling.
2. The flights (run × controller) are cut into **shards**, a few flights of one controller each. A shard is
   the unit of work: ``run_shard(experiment, flights) -> rows`` of the chosen engine (:data:`ENGINES`; the
   scalar engine here flies each with :func:`quadfo_mav.simulate.simulate`), executed in this process
   (``--jobs 1``), a local process pool (``--jobs J``) or a Dask cluster (``--scheduler``).
3. Each finished shard is appended to ``results.jsonl`` at once (:mod:`quadfo_mav.campaign_store`): a
   killed campaign restarted with the same arguments skips what is done.
4. When every flight is done, the tables are built from ``results.jsonl`` alone, in run order: ``batch.csv``
   (one row per run and controller: samples and headline metrics), ``batch.json`` (the samples and full
   metrics of every run) and ``summary.json`` (per controller and headline metric: mean, p50, p95, worst
   and which run was worst; diverged runs); the summary is printed. ``timing.json`` says how long it took.
"""
from __future__ import annotations

import copy
import csv
import importlib
import json
import math
import os
import shlex
import signal
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

import numpy as np

from .campaign_store import CampaignStore
from .config import ConfigError
from .experiment import Experiment
from .metrics import compute_metrics_with_truth, definitions
from .pools import stop_now
from .progress import progress
from .sensing.profiles import PROFILES
from .timeseries import CHANNELS

VARY = {
    "mass": (0.05, 20.0, "factor on the plant's mass"),
    "inertia": (0.05, 20.0, "factor on the plant's moments of inertia"),
    "motor_time_constant": (0.05, 20.0, "factor on the plant's motor time constant"),
    "disturbance": (0.0, 100.0, "factor on every disturbance"),
    "initial_error": (0.0, 100.0, "horizontal start offset in m, random direction"),
}
CHOICES = {"sensors": (PROFILES, "sensing profile, drawn uniformly from the list")}
"""``--vary NAME=A,B,...``: parameters drawn from a list of names (a range means nothing for them)."""
NOISE_STREAM = 0x5EED
"""The per-run noise seeds are drawn from ``default_rng((seed, NOISE_STREAM))``, apart from the parameters' stream."""
HEADLINE = (
    [f"rmse_{c}" for c in CHANNELS] + [f"max_abs_err_{c}" for c in CHANNELS]
    + [f"rmse_{c}_truth" for c in CHANNELS[:3]]
    + ["settling_pos_worst_s", "tv_torque", "effort_torque", "saturation_any_s"]
)
"""Columns of batch.csv after the samples; 'worst' settling is +inf when a position step never settled. A run
with a sensing regime (mocap, gps) flies its estimate: ``rmse_*`` are on the estimate, ``rmse_*_truth`` on what
the vehicle did (NaN for a perfect run, whose estimate is the truth)."""


def parse_vary(items: Sequence[str]) -> dict[str, tuple]:
    """``--vary`` items as ``{name: (lo, hi)}``, or ``{name: (choice, ...)}`` for :data:`CHOICES`."""
    out: dict[str, tuple] = {}
    for item in items:
        name, sep, rng = item.partition("=")
        name = name.strip()
        if sep and name in CHOICES:
            allowed, _ = CHOICES[name]
            picks = tuple(dict.fromkeys(p.strip() for p in rng.split(",")))
            if not picks or any(p not in allowed for p in picks):
                raise ConfigError(f"--vary {item!r} is not allowed: {name} takes a comma-separated list of "
                                  + ", ".join(allowed))
            if name in out:
                raise ConfigError(f"--vary {name} given twice")
            out[name] = picks
            continue
        if not sep or name not in VARY:
            raise ConfigError(f"--vary {item!r} is not allowed: expected PARAM=LO:HI with PARAM one of "
                              + ", ".join(VARY) + ", or " + ", ".join(f"{c}=A,B,..." for c in CHOICES))
        lo_s, _, hi_s = rng.partition(":")
        try:
            lo = float(lo_s)
            hi = float(hi_s) if hi_s else lo
        except ValueError:
            raise ConfigError(f"--vary {item!r} is not allowed: LO and HI must be numbers") from None
        vmin, vmax, what = VARY[name]
        if not (math.isfinite(lo) and math.isfinite(hi) and vmin <= lo <= hi <= vmax):
            raise ConfigError(f"--vary {item!r} is not allowed: {name} ({what}) needs {vmin:g} <= LO <= HI <= {vmax:g}")
        if name in ("mass", "inertia") and lo <= 0:
            raise ConfigError(f"--vary {item!r} is not allowed: {name} factors must be > 0")
        if name in out:
            raise ConfigError(f"--vary {name} given twice")
        out[name] = (lo, hi)
    return out


def sample(vary: Mapping[str, tuple], runs: int, seed: int) -> list[dict[str, Any]]:
    """One dict per run: every parameter of VARY (nominal where not varied), a varied choice of CHOICES, and the
    run's ``noise_seed``; drawn up front."""
    rng = np.random.default_rng(seed)
    noise_seeds = np.random.default_rng((seed, NOISE_STREAM)).integers(0, 2**31, size=runs)
    out = []
    for k in range(runs):
        s: dict[str, Any] = {"mass": 1.0, "inertia": 1.0, "motor_time_constant": 1.0, "disturbance": 1.0,
                             "initial_error": 0.0, "initial_error_dir_rad": 0.0}
        for name in sorted(vary):
            if name in CHOICES:
                s[name] = vary[name][int(rng.integers(len(vary[name])))]
                continue
            lo, hi = vary[name]
            s[name] = float(rng.uniform(lo, hi)) if hi > lo else lo
            if name == "initial_error":
                s["initial_error_dir_rad"] = float(rng.uniform(0.0, 2 * math.pi))
        s["noise_seed"] = int(noise_seeds[k])
        out.append(s)
    return out


def headline(m: Mapping[str, Any]) -> dict[str, float]:
    """The batch.csv columns of one run's metrics (NaN where undefined, +inf for 'never settled')."""
    row: dict[str, float] = {}
    nan = math.nan
    for c in CHANNELS:
        cm = m.get(c, {})
        row[f"rmse_{c}"] = nan if cm.get("rmse") is None else cm["rmse"]
        row[f"max_abs_err_{c}"] = nan if cm.get("max_abs_err") is None else cm["max_abs_err"]
    truth = m.get("on_truth") or {}
    for c in CHANNELS[:3]:
        rmse = (truth.get(c) or {}).get("rmse")
        row[f"rmse_{c}_truth"] = nan if rmse is None else rmse
    worst = 0.0
    for c in CHANNELS[:3]:
        cm = m.get(c, {})
        for v, a in zip(cm.get("settling_s", []), cm.get("step_amplitude", [])):
            if a is not None and abs(a) > 1e-9:
                worst = max(worst, math.inf if v is None else v)
    row["settling_pos_worst_s"] = worst if m.get("samples") else nan
    row["tv_torque"] = sum((m.get(s) or {}).get("total_variation") or 0.0 for s in ("tau_phi", "tau_theta", "tau_psi"))
    row["effort_torque"] = sum((m.get(s) or {}).get("effort") or 0.0 for s in ("tau_phi", "tau_theta", "tau_psi"))
    row["saturation_any_s"] = (m.get("saturation_s") or {}).get("any") or 0.0
    return row


# --------------------------------------------------------------------------------- the unit of work
Flight = dict
"""One flight to fly: ``{"run": k, "controller": name, "sample": sample(...)[k]}`` (plain data: it travels to
worker processes and Dask workers)."""
Row = dict
"""One flown flight: ``{"run", "controller", "sample", "metrics"}``, ``metrics`` being
:func:`quadfo_mav.metrics.compute_metrics` of its series plus ``diverged_reason`` (plain JSON data)."""

ENGINES: dict[str, str] = {"vector": "quadfo_mav.vector.runs:run_shard", "scalar": "quadfo_mav.batch:run_shard"}
"""Engine name → ``module:function`` with the signature of :func:`run_shard`. Every engine must give the
same rows for the same flights, whatever the shards (a campaign may be resumed with other shards): the vector
engine (quadfo_mav.vector, a shard's flights as arrays) equals simulate() per flight, tested."""

DEFAULT_SHARD_FLIGHTS = {"scalar": 8, "vector": 128}
"""Most flights in one shard when ``--shard-size`` is not given (fewer when there are few flights per
worker): a scalar flight of the paper scenario takes seconds, and a killed shard is flown again; the vector
engine's cost per flight falls with the batch up to about a hundred flights (docs/performance.md)."""


def default_engine(exp: Experiment) -> str:
    """``vector`` where the batched simulator flies what ``exp`` asks for, else ``scalar``."""
    from .vector.runs import unsupported

    return "scalar" if unsupported(exp) else "vector"


def flights(controllers: Sequence[str], samples: Sequence[Mapping[str, float]]) -> list[Flight]:
    """Every flight of the campaign, controller by controller (so that a shard has one controller)."""
    return [{"run": k, "controller": c, "sample": dict(s)} for c in controllers for k, s in enumerate(samples)]


def shards(todo: Sequence[Flight], size: int) -> list[list[Flight]]:
    """``todo`` cut into consecutive shards of at most ``size`` flights, none across two controllers."""
    out: list[list[Flight]] = []
    for f in todo:
        if not out or len(out[-1]) >= size or out[-1][-1]["controller"] != f["controller"]:
            out.append([])
        out[-1].append(f)
    return out


def shard_size(engine: str, n_flights: int, workers: int) -> int:
    """Shards small enough for every worker to get about four, at most the engine's default."""
    return max(1, min(DEFAULT_SHARD_FLIGHTS.get(engine, 8), math.ceil(n_flights / (4 * max(1, workers)))))


def perturbed(exp: Experiment, s: Mapping[str, Any]):
    """(plant vehicle, scenario) of one sample: the true vehicle and flight, not what the controller knows."""
    v = exp.vehicle
    plant_v = v.replace(mass_kg=v.mass_kg * s["mass"], inertia_kg_m2=tuple(i * s["inertia"] for i in v.inertia_kg_m2),
                        motor_time_constant_s=v.motor_time_constant_s * s["motor_time_constant"])
    sc = exp.scenario
    sx, sy, sz = sc.start_pos_nwu_m
    r, a = s["initial_error"], s["initial_error_dir_rad"]
    sc = sc.replace(disturbance_scale=sc.disturbance_scale * s["disturbance"],
                    start_pos_nwu_m=(sx + r * math.cos(a), sy + r * math.sin(a), sz))
    return plant_v, sc


def sensors_of(exp: Experiment, s: Mapping[str, Any]):
    """The sensing regime a sample flies: its own ``sensors`` choice, else the experiment's."""
    return exp.sensors if "sensors" not in s else exp.sensors.with_profile(s["sensors"])


_PROTOS: tuple[Any, dict[str, Any]] | None = None
"""(experiment, controllers built for it) of this worker: building is slow, a deep copy is not."""


def _controller(exp: Experiment, name: str):
    global _PROTOS
    if _PROTOS is None or _PROTOS[0] is not exp:  # holding exp keeps its id from being reused
        _PROTOS = (exp, {})
    protos = _PROTOS[1]
    if name not in protos:
        protos[name] = exp.build(name)
    return copy.deepcopy(protos[name])


def run_shard(exp: Experiment, shard: Sequence[Flight]) -> list[Row]:
    """The scalar engine: each flight of ``shard`` with :func:`quadfo_mav.simulate.simulate`, in order."""
    rows = []
    for f in shard:
        plant_v, sc = perturbed(exp, f["sample"])
        res = exp.run(f["controller"], plant_vehicle=plant_v, scenario=sc, controller=_controller(exp, f["controller"]),
                      seed=f["sample"]["noise_seed"], sensors=sensors_of(exp, f["sample"]))
        m = compute_metrics_with_truth(res.series)
        m["diverged_reason"] = res.reason
        rows.append({"run": f["run"], "controller": f["controller"], "sample": f["sample"], "metrics": m})
    return rows


def engine(name: str) -> Callable[[Experiment, Sequence[Flight]], list[Row]]:
    if name not in ENGINES:
        raise ConfigError(f"--engine {name!r} is not allowed: choose one of {', '.join(ENGINES)}")
    modname, _, fn = ENGINES[name].partition(":")
    return getattr(importlib.import_module(modname), fn)


def fly_shard(engine_name: str, exp: Experiment, shard: Sequence[Flight], accel: str | None = None) -> list[Row]:
    """What a worker runs for one shard (a module-level function: Dask and process pools send it by name);
    ``accel``: the vector engine's implementation (quadfo_mav.vector.accel), None for the scalar engine."""
    if accel is None:
        return engine(engine_name)(exp, shard)
    return engine(engine_name)(exp, shard, accel=accel)


# ---------------------------------------------------------------------------------------- executors
# Each yields the rows of one shard at a time, as shards finish, and stops its workers when closed.

def _in_process(engine_name: str, exp: Experiment, work: list[list[Flight]], accel: str | None) -> Iterator[list[Row]]:
    for shard in work:
        yield fly_shard(engine_name, exp, shard, accel)


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's: it saves and stops the workers


def _process_pool(engine_name: str, exp: Experiment, work: list[list[Flight]], jobs: int,
                  accel: str | None) -> Iterator[list[Row]]:
    pool = ProcessPoolExecutor(max_workers=jobs, initializer=_ignore_sigint)
    finished = False
    try:
        pending = {pool.submit(fly_shard, engine_name, exp, shard, accel) for shard in work}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                yield f.result()
        finished = True
    finally:
        if finished:  # idle workers: let them exit (and be reaped)
            pool.shutdown(wait=True)
        else:  # interrupted or failed: the running shards would otherwise finish first (their flights are lost)
            stop_now(pool)


def _dask(engine_name: str, exp: Experiment, work: list[list[Flight]], address: str,
          accel: str | None) -> Iterator[list[Row]]:
    client = _dask_client(address)
    futures = []
    try:
        [exp_f] = client.scatter([exp], broadcast=True)  # sent once to every worker, not with every shard
        futures = [client.submit(fly_shard, engine_name, exp_f, shard, accel, pure=False) for shard in work]
        from distributed import as_completed

        for f in as_completed(futures):
            try:
                rows = f.result()
            except ImportError as e:  # raised on a worker, unpickling the task
                raise ConfigError(f"--scheduler {address!r}: a Dask worker cannot import {e.name or 'quadfo_mav'} ({e}): "
                                  "install the same quadfo-mav on every worker (docs/campaigns.md)") from None
            yield rows
    finally:
        if futures:
            client.cancel(futures)
        client.close()


def fly(engine_name: str, exp: Experiment, work: list[list[Flight]], workers: int,
        scheduler: str | None = None, accel: str | None = None) -> Iterator[list[Row]]:
    """The rows of every shard of ``work``, shard by shard as they finish (in no fixed order): on the Dask
    cluster at ``scheduler``, else on a local pool of ``workers`` processes, else (one worker) here.
    Closing the iterator (or Ctrl-C while it waits) stops the workers. ``accel``: the vector engine's
    implementation ('numpy' or 'numba'; None for the scalar engine)."""
    if scheduler:
        return _dask(engine_name, exp, work, scheduler, accel)
    if workers > 1 and len(work) > 1:
        return _process_pool(engine_name, exp, work, min(workers, len(work)), accel)
    return _in_process(engine_name, exp, work, accel)


DASK_CONNECT_TIMEOUT_S = 20.0
"""How long to wait for the scheduler to answer before giving up (Dask retries within it)."""


def _dask_client(address: str):
    try:
        from distributed import Client
    except ImportError:
        raise ConfigError("--scheduler needs Dask distributed: pip install 'quadfo-mav[cluster]'") from None
    try:
        return Client(address, timeout=DASK_CONNECT_TIMEOUT_S)
    except OSError as e:
        raise ConfigError(f"--scheduler {address!r}: cannot reach the Dask scheduler ({e})") from None


def _dask_workers(address: str) -> int:
    client = _dask_client(address)
    try:
        return max(1, sum(client.nthreads().values()))
    finally:
        client.close()


# ------------------------------------------------------------------------------------------- tables
def _pct(values: list[float], q: float) -> float | None:
    v = [x for x in values if not math.isnan(x)]  # +inf (never settled) is a value; an observed one is reported
    return float(np.percentile(v, q, method="inverted_cdf")) if v else None


def _json_num(x: float | None) -> float | str | None:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return None
    if isinstance(x, float) and math.isinf(x):
        return "inf"
    return x


def summarize(rows: list[dict[str, Any]], controllers: Sequence[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for c in controllers:
        rs = [r for r in rows if r["controller"] == c]
        stats = {}
        for key in HEADLINE:
            vals = [float(r[key]) for r in rs]
            finite = [(v, r["run"]) for v, r in zip(vals, rs) if not math.isnan(v)]
            worst = max(finite, default=(None, None))
            stats[key] = {"mean": _json_num(float(np.mean([v for v, _ in finite])) if finite else None),
                          "p50": _json_num(_pct(vals, 50)), "p95": _json_num(_pct(vals, 95)),
                          "worst": _json_num(worst[0]), "worst_run": worst[1]}
        out[c] = {"runs": len(rs), "diverged": sum(r["diverged_at_s"] is not None for r in rs),
                  "diverged_runs": [r["run"] for r in rs if r["diverged_at_s"] is not None], "metrics": stats}
    return out


def summary_text(summary: Mapping[str, Any]) -> str:
    keys = ["rmse_x", "rmse_y", "rmse_z", "max_abs_err_z", "settling_pos_worst_s", "tv_torque"]
    lines = [f"{'controller':<10} {'metric':<22} {'mean':>10} {'p50':>10} {'p95':>10} {'worst':>10}  run"]
    lines.append("-" * len(lines[0]))
    for c, s in summary.items():
        truth = [f"rmse_{a}_truth" for a in "xyz" if s["metrics"][f"rmse_{a}_truth"]["mean"] is not None]
        for k in keys[:3] + truth + keys[3:]:  # on the truth too where some runs flew an estimate
            st = s["metrics"][k]

            def f(x):
                return f"{'n/a':>10}" if x is None else f"{x:>10}" if isinstance(x, str) else f"{x:>10.4g}"
            lines.append(f"{c:<10} {k:<22} {f(st['mean'])} {f(st['p50'])} {f(st['p95'])} {f(st['worst'])}  "
                         f"{st['worst_run'] if st['worst_run'] is not None else ''}")
        lines.append(f"{c:<10} diverged: {s['diverged']} of {s['runs']}"
                     + (f" (runs {', '.join(map(str, s['diverged_runs'][:10]))})" if s["diverged"] else ""))
    return "\n".join(lines)


# ------------------------------------------------------------------------------------------- driver
def _number(x: float) -> str:
    """Exactly the value (repr), without a trailing '.0'."""
    if isinstance(x, int):
        return str(x)
    s = repr(float(x))
    return s[:-2] if s.endswith(".0") else s


def resume_command(exp: Experiment, runs: int, vary: Mapping[str, tuple[float, float]], out: Path,
                   engine_name: str) -> list[str]:
    """The command line that runs this campaign again (and so resumes it), from its resolved arguments."""
    spec = exp.spec()
    cmd = ["quadfo-mav", "sim", "--runs", str(runs)]
    for name, v in sorted(vary.items()):
        cmd += ["--vary", f"{name}={','.join(v)}" if name in CHOICES else f"{name}={_number(v[0])}:{_number(v[1])}"]
    cmd += ["--scenario", spec["scenario"]]
    for c in spec["controllers"]:
        cmd += ["--controller", c]
    for opt, key in (("--config", "config_file"), ("--fractional-method", "fractional_method"),
                     ("--duration", "duration_s"), ("--dt", "dt_s"), ("--control-dt", "control_dt_s"),
                     ("--seed", "seed")):
        v = spec[key]
        if v is not None:
            cmd += [opt, _number(v) if isinstance(v, (int, float)) else str(v)]
    if engine_name != "scalar":
        cmd += ["--engine", engine_name]
    return cmd + ["--out", str(out)]


def run_batch(exp: Experiment, runs: int, vary_items: Sequence[str], jobs: int | None, out: Path,
              stderr=None, stdout=None, scheduler: str | None = None, engine_name: str = "vector",
              shard_flights: int | None = None, accel: str | None = None) -> int:
    """Run (or resume) the campaign in ``out``; 0 when every flight is done, 130 when interrupted. ``accel``:
    ``--accel`` of the vector engine (quadfo_mav.vector.accel; default auto)."""
    err = sys.stderr if stderr is None else stderr
    so = sys.stdout if stdout is None else stdout
    engine(engine_name)  # a bad name fails before anything is written
    if engine_name == "vector":
        from .vector.runs import unsupported

        why = unsupported(exp)
        if why:
            raise ConfigError(f"--engine vector cannot fly {why}: use --engine scalar")
    accel_used = None
    if engine_name == "vector":
        from .vector.accel import resolve_accel

        accel_used, accel_note = resolve_accel(accel, [exp.build(c) for c in exp.controllers], exp.sensors)
    elif accel not in (None, "auto"):
        raise ConfigError(f"--accel {accel} is an option of the vector engine (not of --engine {engine_name})")
    vary = parse_vary(vary_items)
    samples = sample(vary, runs, exp.seed)
    every = flights(exp.controllers, samples)
    campaign = {"runs": runs, "vary": {k: list(v) for k, v in sorted(vary.items())}, "engine": engine_name,
                "experiment": exp.resolved_config()}
    command = resume_command(exp, runs, vary, out, engine_name)
    with CampaignStore(out, campaign, command) as store:
        expected = {(f["run"], f["controller"]): f for f in every}
        for key, row in store.rows.items():
            if key not in expected or json.dumps(row["sample"]) != json.dumps(expected[key]["sample"]):
                raise ConfigError(f"{store.results_path}: the record of run {key[0]} {key[1]} does not belong to "
                                  "this campaign (its sample differs); use another --out")
        todo = [f for f in every if (f["run"], f["controller"]) not in store.rows]
        workers = (_dask_workers(scheduler) if scheduler else (jobs or os.cpu_count() or 1)) if todo else 0
        size = shard_flights or shard_size(engine_name, len(todo), workers)
        work = shards(todo, size)
        where = (f"Dask scheduler {scheduler} ({workers} worker threads)" if scheduler
                 else f"{workers} worker process{'es' if workers > 1 else ''}" if workers > 1 else "this process")
        if store.dropped_partial_line:
            print(f"campaign: dropped the cut-short last line of {store.results_path}", file=err)
        if store.rows:
            print(f"campaign: resuming {out}: {len(store.rows)} of {len(every)} flights were done", file=err)
        t0 = time.perf_counter()
        if work and accel_used == "numba":  # before the workers start: they load what this compiles
            from .vector.jit_engine import warm_up

            accel_note += f", compiled or loaded from numba's cache in {warm_up():.1f} s"
        if work and accel_used:
            print(f"campaign: {accel_note}", file=err)
        flown = 0
        execute = fly(engine_name, exp, work, workers, scheduler, accel_used)
        try:
            if work:
                with progress(total=len(every), unit="flight", desc="campaign", stream=err,
                              initial=len(store.rows)) as bar:
                    bar.note(where)
                    for rows in execute:
                        n = store.append(rows)
                        flown += n
                        bar.update(n)
        except KeyboardInterrupt:
            execute.close()
            again = command + (["--scheduler", scheduler] if scheduler else ["--jobs", str(jobs)] if jobs else []) + (
                ["--shard-size", str(shard_flights)] if shard_flights else []) + (["--accel", accel] if accel else [])
            print(f"quadfo-mav: interrupted: {len(store.rows)} of {len(every)} flights are saved in "
                  f"{store.results_path}; resume with: {shlex.join(again)}", file=err)
            return 130
        finally:
            execute.close()
        wall = time.perf_counter() - t0
        rows = store.rows

    summary = write_tables(exp, runs, vary, samples, rows, out)
    sim_s = flown * exp.duration_s
    timing = {"flights": len(every), "flown_now": flown, "done_before": len(every) - flown, "wall_s": wall,
              "where": where, "engine": engine_name, "accel": accel_used, "shard_flights": size if todo else None,
              "aggregate_real_time_factor": sim_s / wall if flown and wall > 0 else None}
    (out / "timing.json").write_text(json.dumps(timing, indent=1) + "\n", encoding="utf-8")
    print(summary_text(summary), file=so)
    speed = (f"; {flown} flown in {wall:.1f} s on {where}, {timing['aggregate_real_time_factor']:.0f}x real time "
             "aggregate" if flown else "; all were done before")
    print(f"campaign directory: {out}  (batch.csv, batch.json, summary.json, results.jsonl); {len(every)} flights"
          + speed, file=so)
    return 0


def write_tables(exp: Experiment, runs: int, vary: Mapping[str, tuple[float, float]],
                 samples: Sequence[Mapping[str, float]], results: Mapping[tuple[int, str], Row], out: Path) -> dict:
    """batch.csv, batch.json and summary.json from the finished flights, in run order; returns the summary."""
    rows = []
    for k in range(runs):
        for c in exp.controllers:
            m = results[(k, c)]["metrics"]
            rows.append({"run": k, "controller": c, **samples[k], "diverged_at_s": m.get("diverged_at_s"),
                         **headline(m)})
    fields = list(rows[0]) if rows else []
    with open(out / "batch.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if v is None else v) for k, v in r.items()})
    doc = {"run": {**exp.run_facts(), "runs": runs, "vary": {k: list(v) for k, v in sorted(vary.items())}},
           "definitions": {"vary": {**{k: v[2] for k, v in VARY.items()}, **{k: v[1] for k, v in CHOICES.items()},
                                    "noise_seed": "the run's seed of its sensor noise and estimator"},
                           "headline": "see quadfo_mav/batch.py",
                           "metrics": definitions()},
           "runs": [{"run": k, "sample": samples[k],
                     "controllers": {c: results[(k, c)]["metrics"] for c in exp.controllers}} for k in range(runs)]}
    (out / "batch.json").write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    summary = summarize(rows, exp.controllers)
    (out / "summary.json").write_text(json.dumps({"run": doc["run"], "summary": summary}, indent=1,
                                                 allow_nan=False) + "\n", encoding="utf-8")
    return summary
