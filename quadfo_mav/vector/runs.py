"""Batch-mode runs on the batched simulator: the metrics of sampled flights, as quadfo_mav.batch computes them.

:func:`run_samples` is the vector engine's counterpart of ``quadfo_mav.batch.run_shard`` for many runs at
once: the same true vehicle, start, disturbance, noise seed and sensing per sample (``batch.sample``'s dicts),
the controller designed for the nominal vehicle and scenario, and for each run the metrics dict of
:func:`quadfo_mav.metrics.compute_metrics` on the flight's series plus ``diverged_reason``. Flights are
simulated ``chunk`` at a time with only the columns the metrics read (:func:`.engine.metric_columns`):
21 floats per sample and flight (27 with a sensing regime), 13 MB per 80 s flight. Attitude output and the
mocap / gps sensing regimes are flown as simulate() flies them (``Experiment.run``).
"""
from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from ..metrics import compute_metrics_with_truth
from .accel import flights_function
from .engine import BATCHED_FRACTIONAL_METHODS, metric_columns

__all__ = ["run_samples", "run_shard", "unsupported", "DEFAULT_CHUNK"]

DEFAULT_CHUNK = 64
"""Flights per engine call: 64 × 13 MB of record for the 80 s paper scenario."""


def run_samples(exp, controller: str, samples: Sequence[Mapping[str, Any]], chunk: int = DEFAULT_CHUNK,
                design=None, accel: str = "numpy") -> list[dict[str, Any]]:
    """Metrics of each sampled run of ``controller`` (``exp``: a :class:`quadfo_mav.experiment.Experiment`).

    Each sample flies its own true vehicle, start, disturbance, noise seed and sensing regime
    (:func:`quadfo_mav.batch.perturbed`, :func:`~quadfo_mav.batch.sensors_of`); one engine call per sensing
    profile and ``chunk`` flights. ``design``: the controller to fly (default ``exp.build(controller)``, the
    nominal design); ``accel``: the simulator's implementation, 'numpy' or 'numba' (:mod:`.accel`; the compiled
    path flies perfect sensing only, so a sensed profile's flights fly on NumPy)."""
    from ..batch import perturbed, sensors_of

    ctrl = exp.build(controller) if design is None else design
    out: list[dict[str, Any] | None] = [None] * len(samples)
    regimes = [sensors_of(exp, s) for s in samples]
    for profile in dict.fromkeys(r.profile for r in regimes):
        idx = [i for i, r in enumerate(regimes) if r.profile == profile]
        sensors = None if profile == "perfect" else regimes[idx[0]]
        path = accel if sensors is None else "numpy"
        simulate_flights = flights_function(path)
        for c0 in range(0, len(idx), chunk):
            part = idx[c0:c0 + chunk]
            # A batch of one is flown as two on NumPy: with N = 1 the (3, N) power terms of PTTSMM have the shape
            # of their (3, 1) exponents, and numpy then takes its contiguous SIMD pow, which rounds unlike libm's
            # pow that simulate() and every wider batch use (measured: pttsmm run 2 of tests/test_campaign.py).
            flown = part * 2 if len(part) == 1 and path == "numpy" else part
            truth = [perturbed(exp, samples[i]) for i in flown]
            res = simulate_flights([ctrl] * len(flown), [t[0] for t in truth], exp.scenario,
                                   models=[exp.vehicle] * len(flown),
                                   starts_nwu_m=np.array([t[1].start_pos_nwu_m for t in truth]),
                                   disturbance_scale=np.array([samples[i]["disturbance"] for i in flown]),
                                   noise_seed=[samples[i]["noise_seed"] for i in flown], dt_s=exp.dt_s,
                                   control_dt_s=exp.sim_control_dt_s, land_detector=exp.land_detector, record_every=1,
                                   record_columns=metric_columns(sensors is not None), sensors=sensors,
                                   meta={"controller": controller})
            for j, i in enumerate(part):
                m = compute_metrics_with_truth(res.series(j, truth[j][1], disturbance=False))
                m["diverged_reason"] = res.reason[j]
                out[i] = m
    return out


def unsupported(exp) -> str | None:
    """Why the batched simulator cannot fly ``exp`` as simulate() would (None: it can): every output and
    sensing profile it can; not the PTFSMC operators without a batched form (``gl``)."""
    if "ptfsmc" in exp.controllers:  # by name: building a PTFSMC to look costs a second, and this runs per shard
        method = exp.fractional_method or exp.gains["ptfsmc"].get("fractional_method")
        if method not in BATCHED_FRACTIONAL_METHODS:
            return f"fractional method {method!r} (the vector engine has {', '.join(BATCHED_FRACTIONAL_METHODS)})"
    return None


def run_shard(exp, shard: Sequence[Mapping[str, Any]], accel: str = "numpy") -> list[dict[str, Any]]:
    """The vector engine behind :func:`quadfo_mav.batch.run_shard`'s signature: the shard's flights (one
    controller per shard, as quadfo_mav.batch cuts them) as one batch, on the ``accel`` implementation."""
    from ..config import ConfigError

    why = unsupported(exp)
    if why:
        raise ConfigError(f"--engine vector cannot fly {why}: use --engine scalar")
    rows: list[dict[str, Any]] = []
    for c in dict.fromkeys(f["controller"] for f in shard):
        mine = [f for f in shard if f["controller"] == c]
        for f, m in zip(mine, run_samples(exp, c, [f["sample"] for f in mine], accel=accel)):
            rows.append({"run": f["run"], "controller": c, "sample": f["sample"], "metrics": m})
    return rows
