"""The tuning evaluator on the batched simulator (:mod:`quadfo_mav.vector`): a generation's G × S flights as a
few :func:`~quadfo_mav.vector.engine.simulate_flights` calls instead of G × S ``simulate()`` runs.

Same seam and same numbers as :class:`.evaluate.ScalarEvaluator` (``tests/test_tune_vector.py`` checks them
against each other): every flight is ``Problem.fly``'s flight (the sample's plant, start, disturbance, noise
and seed; the controller built for the nominal vehicle at the sample's own controller period; escape at
100 m; the land detector), and each flight's metrics row comes from the same
:func:`~quadfo_mav.metrics.compute_metrics` and :func:`.objective.flight_metrics`.

What the engine takes per flight and what it does not:

- mass, inertia and motor time constant: per flight (the plant vehicle; the lag is per-flight in the engine);
- disturbance scale, start offset, sensor-noise level and noise seed: per flight;
- the controller period (``sample.control_dt_s`` cycles 250 / 500 Hz) and the sensing profile
  (``sample.sensors``): one of each per engine call, so the flights are split by the pair first;
- the controller design: the NumPy engine runs one batch per design (kind, step and, for PTFSMC, the
  fractional orders α: each tuned α is a batch of its own, see docs/tuning.md "Speed"); the compiled engine
  (``accel="numba"``, :mod:`quadfo_mav.vector.jit_engine`) takes every gain, α included, per flight, so a
  generation's G gain sets × S samples at one controller period are one batch (perfect sensing: a sensed
  profile's flights fly on NumPy);
- attitude output: the controller wrapped as ``Problem.build`` wraps it, flown with the autopilot's attitude
  loop every ``attitude_dt_s`` (the engine's :class:`~quadfo_mav.vector.engine.AutopilotAttitudeArrays`; the
  NumPy path only: the compiled one flies torque output).

On the NumPy path a batch of one is flown as two, as :mod:`quadfo_mav.vector.runs` does: at N = 1 numpy takes a
SIMD pow for PTTSMM's (3, 1) power terms, which rounds unlike libm's.

Work is spread over ``jobs`` processes: per controller period, the flights are cut into ``jobs`` tasks at
gain-set boundaries, each task flown ``chunk`` flights per engine call (memory: the record of
:func:`~quadfo_mav.vector.engine.metric_columns`, 21 floats per sample and flight, 27 sensed).
"""
from __future__ import annotations

import math
import signal
from typing import Any, Mapping, Sequence

import numpy as np

from ..metrics import compute_metrics
from . import sample as sampling
from .evaluate import PooledEvaluator, Problem, failed_row
from .objective import METRICS, flight_metrics, scored
from .space import start_values

__all__ = ["VectorEvaluator", "unsupported", "batch_width", "resolve_engine", "make_evaluator", "ENGINES", "MIN_BATCH"]

ENGINES = ("auto", "vector", "scalar")
"""``--engine`` of ``quadfo-mav tune``: auto is the vector engine wherever it can fly the problem."""

DEFAULT_CHUNK = 64
"""Flights per engine call: 64 × 6.7 MB of record for an 80 s flight at dt 2 ms."""


def unsupported(problem: Problem) -> str | None:
    """Why the batched simulator cannot fly ``problem``'s flights as ``Problem.fly`` does (None: it can)."""
    from ..vector.engine import CONTROLLER_ARRAYS

    try:
        c = problem.build(start_values(problem.gains, problem.space, problem.controller))
    except (ValueError, ArithmeticError) as e:
        return f"the starting gains do not build ({e})"
    c = getattr(c, "outer", c)  # attitude output: the autopilot's attitude loop around the controller
    if type(c) not in CONTROLLER_ARRAYS:
        return f"controller {type(c).__name__} (no batched form)"
    ops = getattr(c, "_ops", None)
    if ops is not None and not hasattr(ops, "_w_slot"):
        return f"fractional method {c.fractional_method!r} (the vector engine has sumexp and oustaloup)"
    return None


def fly_flights(problem: Problem, control_dt_s: float, flights: Sequence[tuple[Mapping[str, float], Mapping[str, Any]]],
                chunk: int = DEFAULT_CHUNK, accel: str = "numpy") -> np.ndarray:
    """METRICS rows ``[len(flights), len(METRICS)]`` of ``(gain_set, sample)`` flights, all at ``control_dt_s``
    and in one sensing profile, on the batched simulator's ``accel`` implementation ('numpy' or 'numba'; the
    compiled path flies perfect sensing only, so a sensed profile's flights fly on NumPy)."""
    from ..vector.accel import flights_function
    from ..vector.engine import _group_key, metric_columns

    sensors = problem.sensors_of(flights[0][1]) if flights else None
    if sensors is not None:
        accel = "numpy"
    simulate_flights = flights_function(accel)

    out = np.empty((len(flights), len(METRICS)))
    dur = problem.scenario.duration_s
    built: dict[int, Any] = {}
    ok: list[int] = []
    for i, (g, _) in enumerate(flights):
        k = id(g)
        if k not in built:
            try:
                built[k] = problem.build(g, control_dt_s)
            except (ValueError, ArithmeticError):  # gains the law cannot be built with: a failed flight, as simulate
                built[k] = None
        if built[k] is None:
            out[i] = failed_row(dur)
        else:
            ok.append(i)
    if accel == "numba":
        ok = _fly_narrow_fallbacks(problem, flights, built, ok, out)
    v = problem.vehicle
    prof = problem.noise_profile
    sim_cdt = problem.sim_control_dt(control_dt_s)
    for c0 in range(0, len(ok), chunk):
        part = ok[c0:c0 + chunk]
        ctrls = [built[id(flights[i][0])] for i in part]
        keys = [_group_key(c) for c in ctrls]
        fly = list(part)
        for j, key in enumerate(keys):  # a design flown alone is flown twice (numpy's N = 1 pow; module docstring)
            if accel == "numpy" and keys.count(key) == 1:
                fly.append(part[j])
        ctrls = [built[id(flights[i][0])] for i in fly]
        samples = [flights[i][1] for i in fly]
        scen = [sampling.flight_scenario(problem.scenario, s, prof) for s in samples]
        n = len(fly)
        res = simulate_flights(
            ctrls, [sampling.plant_vehicle(v, s) for s in samples], problem.scenario, models=[v] * n,
            starts_nwu_m=np.array([sc.start_pos_nwu_m for sc in scen]),
            disturbance_scale=np.array([float(s["disturbance"]) for s in samples]),
            noise_seed=[int(s["seed"]) for s in samples],
            sensor_noise=np.array([[sc.sensor_noise[k] for k in ("pos_m", "vel_m_s", "euler_rad", "euler_rate_rad_s")]
                                   for sc in scen]),
            dt_s=problem.dt_s, control_dt_s=sim_cdt, land_detector=problem.land_detector, escape_m=100.0,
            record_every=1, record_columns=metric_columns(sensors is not None), sensors=sensors)
        for j, i in enumerate(part):
            m = compute_metrics(scored(res.series(j, scen[j], disturbance=False)))
            out[i] = flight_metrics(m, v.torque_max_flu_nm, dur, not math.isnan(res.diverged_at_s[j]))
    return out


def _fly_narrow_fallbacks(problem: Problem, flights, built: dict, ok: list[int], out: np.ndarray) -> list[int]:
    """On the compiled path: fly with simulate() (``Problem.fly``, the scalar evaluator's flight, rows into
    ``out``) the flights whose PTFSMC bank has no compiled form (jit_engine.bank_form: Caputo starts; every
    sumexp bank without them compiles) when their design is flown by fewer than :data:`MIN_BATCH` flights,
    where the NumPy engine would be slower than simulate() (one batch per α). Returns the flights left for the
    batched call."""
    import copy

    from ..vector.engine import _group_key
    from ..vector.jit_engine import bank_form

    def ctrl(i):
        return built[id(flights[i][0])]

    fallback = [i for i in ok if hasattr(ctrl(i), "_ops") and bank_form(ctrl(i)._ops) is None]
    keys = [_group_key(ctrl(i)) for i in fallback]
    narrow = {i for i, key in zip(fallback, keys) if keys.count(key) < MIN_BATCH}
    for i in narrow:
        try:
            out[i] = problem.fly(copy.deepcopy(ctrl(i)), flights[i][1])
        except (ValueError, ArithmeticError):  # as Problem.evaluate_one: a failed flight
            out[i] = failed_row(problem.scenario.duration_s)
    return [i for i in ok if i not in narrow]


_PROBLEM: Problem | None = None


def _init(problem: Problem) -> None:
    global _PROBLEM
    _PROBLEM = problem
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the main process's: it stops the pool


def _task(control_dt_s: float, flights, chunk: int, accel: str) -> np.ndarray:
    assert _PROBLEM is not None
    return fly_flights(_PROBLEM, control_dt_s, flights, chunk, accel)


def _split(items: list, parts: int, boundary) -> list[list]:
    """``items`` cut into at most ``parts`` contiguous, near-equal pieces, cutting only where ``boundary(i)``
    (the first item of a gain set)."""
    cuts = [i for i in range(1, len(items)) if boundary(i)]
    out, start = [], 0
    for k in range(1, parts):
        want = round(k * len(items) / parts)
        best = min((c for c in cuts if c > start), key=lambda c: abs(c - want), default=None)
        if best is None or best >= len(items):
            break
        out.append(items[start:best])
        start = best
    out.append(items[start:])
    return [p for p in out if p]


class VectorEvaluator(PooledEvaluator):
    """The evaluator on the batched simulator (``accel``: its 'numpy' or 'numba' implementation), over ``jobs``
    worker processes (1: in this process). A context manager; the pool lives until :meth:`close`."""

    def __init__(self, problem: Problem, jobs: int = 1, chunk: int = DEFAULT_CHUNK, accel: str = "numpy"):
        why = unsupported(problem)
        if why:
            raise ValueError(f"the vector engine cannot fly {why}")
        self.chunk, self.accel = int(chunk), accel
        if accel == "numba":  # compiled (or loaded from numba's cache) here, before the workers load it
            from ..vector.jit_engine import warm_up

            self.jit_s = warm_up()
        super().__init__(problem, jobs, _init)

    def evaluate(self, gain_sets: Sequence[Mapping[str, float]], samples: Sequence[Mapping[str, Any]]) -> np.ndarray:
        G, S = len(gain_sets), len(samples)
        out = np.empty((G, S, len(METRICS)))
        by_kind: dict[tuple[float, str], list[tuple[int, int]]] = {}
        for g in range(G):
            for s, smp in enumerate(samples):
                kind = (self.problem.control_dt_of(smp), smp.get("sensors", "perfect"))
                by_kind.setdefault(kind, []).append((g, s))
        tasks = []  # (control_dt_s, [(g, s)]): a (period, profile) per worker, or each cut among the workers
        parts = tasks_per_period(self.jobs, len(by_kind))
        for (cdt, _), idx in by_kind.items():
            for part in _split(idx, parts, lambda i, idx=idx: idx[i][0] != idx[i - 1][0]):
                tasks.append((cdt, part))
        gs = [dict(g) for g in gain_sets]
        payload = [(cdt, [(gs[g], samples[s]) for g, s in part]) for cdt, part in tasks]
        if self._pool is None:
            rows = [fly_flights(self.problem, cdt, fl, self.chunk, self.accel) for cdt, fl in payload]
        else:
            rows = self._map(_task, [p[0] for p in payload], [p[1] for p in payload], [self.chunk] * len(payload),
                             [self.accel] * len(payload))
        for (_, part), r in zip(tasks, rows):
            for (g, s), row in zip(part, r):
                out[g, s] = row
        return out


def tasks_per_period(jobs: int, periods: int) -> int:
    """Engine tasks per controller period: as few as keep ``jobs`` workers busy (wider batches are cheaper)."""
    return max(1, -(-jobs // max(1, periods)))


MIN_BATCH = 32
"""Flights per engine batch from which auto picks the vector engine. Measured on the 2-core machine (load
15-19, 18 Dec 2026, ``python -m quadfo_mav.bench.tune``, CPU time per evaluation): a PTTSMM generation of
10 gain sets × 4 flights of 8 s in batches of 10 cost 1.78 s on the vector engine and 0.79 s on simulate();
PTFSMC, whose every α is a batch of 2 flights, 2.0 s against 0.46 s (2 s flights). A step of the engine costs
~0.6-1 ms of NumPy calls whatever N, plus ~7 µs per flight; simulate() costs ~50 µs per flight-step here."""


def batch_width(problem: Problem, settings: Mapping[str, Any], jobs: int) -> float:
    """Mean flights per engine batch in a generation of the tune of ``settings`` (config/tuning.yaml).

    The NumPy engine's width (:func:`resolve_engine` does not apply it to the compiled path, which flies every
    α in one batch)."""
    n = len(problem.space)
    pop = settings["optimiser"]["popsize"] or 4 + int(3 * math.log(n))  # cma's default
    size = settings["sample"]["size"]
    kinds = min(size, len(settings["sample"]["control_dt_s"] or (problem.control_dt_s,))
                * len(settings["sample"].get("sensors") or ("perfect",)))  # (period, sensing profile) pairs
    per_kind = size / kinds
    if problem.controller == "ptfsmc" and any(p.path[-1] == "alpha" for p in problem.space):
        return per_kind  # each gain set's fractional orders are an engine batch of their own
    return pop * per_kind / tasks_per_period(jobs, kinds)


def resolve_engine(problem: Problem, engine: str, width: float | None = None,
                   accel: str = "numpy") -> tuple[str, str]:
    """``(engine name, one-line message)`` for ``--engine`` ``engine`` (:data:`ENGINES`): auto is the vector
    engine wherever :func:`unsupported` has no objection and its batches (``width`` flights, see
    :func:`batch_width`; None: not known) hold at least :data:`MIN_BATCH` flights, else the scalar one; vector
    refuses a problem it cannot fly (ConfigError) rather than fly another. ``accel``: the vector engine's
    implementation, named in the message; on the compiled path ('numba') the width rule does not apply: it is
    faster than simulate() at any width (4.4 against ~50 µs per vehicle-step at N = 1), every α in one batch,
    and the flights it cannot compile fly on simulate() where their batch would be narrow
    (:func:`_fly_narrow_fallbacks`), so auto on numba is never slower than the scalar evaluator."""
    from ..config import ConfigError

    if engine not in ENGINES:
        raise ConfigError(f"--engine {engine!r} is not allowed: expected one of {', '.join(ENGINES)}")
    why = None if engine == "scalar" else unsupported(problem)
    if engine == "vector" and why:
        raise ConfigError(f"--engine vector cannot fly {why}: use --engine scalar")
    if engine == "auto" and not why and width is not None and width < MIN_BATCH and accel != "numba":
        why = (f"batches of {width:.3g} flights (the vector engine is faster than simulate() from about "
               f"{MIN_BATCH} flights per batch: raise optimiser.popsize or sample.size, or force --engine vector)")
        return "scalar", f"tune: scalar evaluator (simulate()); the vector engine would fly {why}"
    if engine == "scalar" or why:
        return "scalar", "tune: scalar evaluator (simulate())" + ("" if engine == "scalar" else
                                                                  f"; the vector engine cannot fly {why}")
    return "vector", "tune: vector evaluator (batched simulator" + (", numba)" if accel == "numba" else ")")


def make_evaluator(problem: Problem, engine: str, jobs: int, accel: str = "numpy"):
    """The evaluator of engine ``engine`` ('vector' or 'scalar', as :func:`resolve_engine` names it); ``accel``:
    the vector engine's implementation."""
    from .evaluate import ScalarEvaluator

    return VectorEvaluator(problem, jobs, accel=accel) if engine == "vector" else ScalarEvaluator(problem, jobs)
