"""Batch mode of ``quadfo-mav sim``: many sampled flights, in parallel, one metrics table.

    quadfo-mav sim --runs 200 --vary mass=0.8:1.2 --vary disturbance=0:2 --vary initial_error=0:0.5 --jobs 2

Parameters (``--vary PARAM=LO:HI``, uniform on [LO, HI]; ``PARAM=V`` fixes it):

- ``mass``: factor on the *plant's* mass;
- ``inertia``: factor on the plant's three moments of inertia (one factor for all three);
- ``disturbance``: factor on every disturbance of the scenario;
- ``initial_error``: distance (m) of the vehicle's start from the scenario's start, in a uniformly random
  horizontal direction (it still starts on the ground).

The controllers are designed for the *nominal* vehicle and scenario (gains, switching gains, mixer): the
batch measures robustness to what their designer did not know. All samples are drawn up front from
``numpy.random.default_rng(seed)`` (in the order runs × sorted parameters), so results do not depend on
the number of workers or their scheduling. Each run × controller is one task for a
:class:`concurrent.futures.ProcessPoolExecutor`; each worker builds its controllers once and deep-copies
them per task.

Writes ``batch.csv`` (one row per run and controller: samples and headline metrics), ``batch.json`` (the
samples and full metrics of every run) and ``summary.json`` (per controller and headline metric: mean,
p50, p95, worst and which run was worst; diverged runs), and prints the summary.
"""
from __future__ import annotations

import copy
import csv
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .config import ConfigError
from .experiment import Experiment, prepare
from .metrics import compute_metrics, definitions
from .timeseries import CHANNELS

VARY = {
    "mass": (0.05, 20.0, "factor on the plant's mass"),
    "inertia": (0.05, 20.0, "factor on the plant's moments of inertia"),
    "disturbance": (0.0, 100.0, "factor on every disturbance"),
    "initial_error": (0.0, 100.0, "horizontal start offset in m, random direction"),
}
HEADLINE = (
    [f"rmse_{c}" for c in CHANNELS] + [f"max_abs_err_{c}" for c in CHANNELS]
    + ["settling_pos_worst_s", "tv_torque", "effort_torque", "saturation_any_s"]
)
"""Columns of batch.csv after the samples; 'worst' settling is +inf when a position step never settled."""


def parse_vary(items: Sequence[str]) -> dict[str, tuple[float, float]]:
    out: dict[str, tuple[float, float]] = {}
    for item in items:
        name, sep, rng = item.partition("=")
        name = name.strip()
        if not sep or name not in VARY:
            raise ConfigError(f"--vary {item!r} is not allowed: expected PARAM=LO:HI with PARAM one of "
                              + ", ".join(VARY))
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


def sample(vary: Mapping[str, tuple[float, float]], runs: int, seed: int) -> list[dict[str, float]]:
    """One dict per run: every parameter of VARY (nominal where not varied), drawn up front."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(runs):
        s = {"mass": 1.0, "inertia": 1.0, "disturbance": 1.0, "initial_error": 0.0, "initial_error_dir_rad": 0.0}
        for name in sorted(vary):
            lo, hi = vary[name]
            s[name] = float(rng.uniform(lo, hi)) if hi > lo else lo
            if name == "initial_error":
                s["initial_error_dir_rad"] = float(rng.uniform(0.0, 2 * math.pi))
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


# ------------------------------------------------------------------------------------------ workers
_EXP: Experiment | None = None
_PROTOS: dict[str, Any] = {}


def _init(spec: dict[str, Any]) -> None:
    global _EXP
    _EXP = prepare(**spec)
    _PROTOS.clear()


def _task(run: int, controller: str, s: dict[str, float]) -> tuple[int, str, dict[str, Any]]:
    exp = _EXP
    assert exp is not None
    if controller not in _PROTOS:
        _PROTOS[controller] = exp.build(controller)
    ctrl = copy.deepcopy(_PROTOS[controller])
    v = exp.vehicle
    plant_v = v.replace(mass_kg=v.mass_kg * s["mass"],
                        inertia_kg_m2=tuple(i * s["inertia"] for i in v.inertia_kg_m2))
    sc = exp.scenario
    sx, sy, sz = sc.start_pos_nwu_m
    r, a = s["initial_error"], s["initial_error_dir_rad"]
    sc = sc.replace(disturbance_scale=sc.disturbance_scale * s["disturbance"],
                    start_pos_nwu_m=(sx + r * math.cos(a), sy + r * math.sin(a), sz))
    res = exp.run(controller, plant_vehicle=plant_v, scenario=sc, controller=ctrl)
    m = compute_metrics(res.series)
    m["diverged_reason"] = res.reason
    return run, controller, m


def _vector_task(controller: str, runs: list[int], samples: list[dict[str, float]]) -> list[tuple[int, str, dict]]:
    """Runs ``runs`` of ``controller`` on the batched simulator (quadfo_mav.vector), one engine call per chunk."""
    from .vector.runs import run_samples

    assert _EXP is not None
    return [(k, controller, m) for k, m in zip(runs, run_samples(_EXP, controller, samples))]


# ------------------------------------------------------------------------------------------- driver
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
        for k in keys:
            st = s["metrics"][k]

            def f(x):
                return f"{'n/a':>10}" if x is None else f"{x:>10}" if isinstance(x, str) else f"{x:>10.4g}"
            lines.append(f"{c:<10} {k:<22} {f(st['mean'])} {f(st['p50'])} {f(st['p95'])} {f(st['worst'])}  "
                         f"{st['worst_run'] if st['worst_run'] is not None else ''}")
        lines.append(f"{c:<10} diverged: {s['diverged']} of {s['runs']}"
                     + (f" (runs {', '.join(map(str, s['diverged_runs'][:10]))})" if s["diverged"] else ""))
    return "\n".join(lines)


ENGINES = ("vector", "scalar")
"""``vector``: flights as arrays (quadfo_mav.vector), each worker one batch of runs; ``scalar``: one
simulate() per run and controller. Same metrics (the vector engine equals simulate(), tested)."""


def run_batch(exp: Experiment, runs: int, vary_items: Sequence[str], jobs: int | None, out: Path,
              stderr=None, stdout=None, engine: str = "vector") -> int:
    err = sys.stderr if stderr is None else stderr
    so = sys.stdout if stdout is None else stdout
    vary = parse_vary(vary_items)
    samples = sample(vary, runs, exp.seed)
    out.mkdir(parents=True, exist_ok=True)
    workers = jobs or os.cpu_count() or 1
    if engine not in ENGINES:
        raise ConfigError(f"--engine {engine!r} is not allowed: expected one of {', '.join(ENGINES)}")
    tasks = [(k, c, samples[k]) for k in range(runs) for c in exp.controllers]
    results: dict[tuple[int, str], dict[str, Any]] = {}
    tty = bool(getattr(err, "isatty", lambda: False)())
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers, initializer=_init, initargs=(exp.spec(),)) as pool:
        if engine == "vector":  # each worker flies an even share of the runs of one controller as one batch
            futures = []
            for c in exp.controllers:
                for part in np.array_split(np.arange(runs), min(workers, runs)):
                    ks = part.tolist()
                    futures.append(pool.submit(_vector_task, c, ks, [samples[k] for k in ks]))
            for f in futures:
                for run, c, m in f.result():
                    results[(run, c)] = m
        else:
            futures = [pool.submit(_task, *t) for t in tasks]
            for i, f in enumerate(futures):
                run, c, m = f.result()
                results[(run, c)] = m
                if tty:
                    err.write(f"\rbatch: {i + 1}/{len(tasks)} flights ({workers} workers, "
                              f"{time.perf_counter() - t0:.0f} s)" + ("\n" if i + 1 == len(tasks) else ""))
                    err.flush()

    rows = []
    for k in range(runs):
        for c in exp.controllers:
            m = results[(k, c)]
            rows.append({"run": k, "controller": c, **samples[k], "diverged_at_s": m.get("diverged_at_s"),
                         **headline(m)})
    fields = list(rows[0]) if rows else []
    with open(out / "batch.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if v is None else v) for k, v in r.items()})
    doc = {"run": {**exp.run_facts(), "runs": runs, "vary": {k: list(v) for k, v in sorted(vary.items())}},
           "definitions": {"vary": {k: v[2] for k, v in VARY.items()}, "headline": "see quadfo_mav/batch.py",
                           "metrics": definitions()},
           "runs": [{"run": k, "sample": samples[k], "controllers": {c: results[(k, c)] for c in exp.controllers}}
                    for k in range(runs)]}
    (out / "batch.json").write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    summary = summarize(rows, exp.controllers)
    (out / "summary.json").write_text(json.dumps({"run": doc["run"], "summary": summary}, indent=1,
                                                 allow_nan=False) + "\n", encoding="utf-8")
    print(summary_text(summary), file=so)
    print(f"batch directory: {out}  (batch.csv, batch.json, summary.json); {len(tasks)} flights in "
          f"{time.perf_counter() - t0:.1f} s on {workers} workers", file=so)
    return 0
