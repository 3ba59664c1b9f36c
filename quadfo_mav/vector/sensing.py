"""The sensing regimes (``mocap``, ``gps``) for N flights of the batched simulator, as simulate() runs them.

:class:`quadfo_mav.sensing.regime.SensedState` is the reference (one flight); this is the same regime with a
flight axis: every estimator period (``gps.estimator_rate_hz``) the regime's step of
:mod:`quadfo_mav.sensing.pipeline` (:func:`~quadfo_mav.sensing.gps_init`, :func:`~quadfo_mav.sensing.gps_step`,
:func:`~quadfo_mav.sensing.mocap_step`, called through their public signatures, so that a change of the
estimator flows into both engines) runs on every flight's true state, and the error it makes
(estimate − truth, per published quantity) is held until the next step.

Per-flight noise: those functions draw from "the caller's generator" one (N, k) block per call. Here that
generator is :class:`FlightStreams`: flight i's columns come from its own ``numpy.random.default_rng(seed_i)``,
consumed in the order the scalar regime consumes it (a normal stream drawn in blocks equals the same stream
drawn a row at a time), so each flight sees exactly the noise of ``simulate(..., seed=seed_i)``.

Shapes: the sensing package has the flight axis first ((N, 3) arrays); the engine has it last ((3, N)).
:func:`regime_step` takes and returns the engine's layout.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..sensing import gps_init, gps_step, mocap_step

__all__ = ["FlightStreams", "Regime", "regime_init", "regime_step", "preroll"]


class FlightStreams:
    """N seeded normal streams behind the one-generator interface the sensing pipeline draws from:
    ``standard_normal((N, k))`` returns the next k normals of every flight's own stream (row i: flight i)."""

    def __init__(self, seeds: Sequence[int], block: int = 1024):
        self.rngs = [np.random.default_rng(int(s)) for s in seeds]
        self.block = int(block)
        self.buf = np.empty((len(self.rngs), 0))
        self.j = 0

    def standard_normal(self, shape) -> np.ndarray:
        n, k = shape
        if n != len(self.rngs):
            raise ValueError(f"{n} rows asked of {len(self.rngs)} flight streams")
        if self.j + k > self.buf.shape[1]:
            more = max(self.block, k)
            fresh = np.stack([r.standard_normal(more) for r in self.rngs])
            self.buf = np.concatenate([self.buf[:, self.j:], fresh], axis=1)
            self.j = 0
        w = self.buf[:, self.j:self.j + k]
        self.j += k
        return w


@dataclass
class Regime:
    """A sensing regime's state for N flights: the profile, the streams, the estimator state (gps), the last
    true velocity (for the accelerometer) and the error held since the last step."""

    config: object
    """:class:`~quadfo_mav.sensing.SensorConfig` (profile ``mocap`` or ``gps``)."""
    gravity_m_s2: float
    streams: FlightStreams
    period_us: int
    gps: object = None
    v_last: np.ndarray | None = None
    err: np.ndarray | None = None
    """(12, N): pos, vel, euler, rate errors (NWU/FLU), the engine's layout."""


def regime_init(config, seeds: Sequence[int], gravity_m_s2: float) -> Regime:
    """SensedState.__init__ for N flights (gravity: one value per batch, as the estimator takes one)."""
    streams = FlightStreams(seeds)
    period_us = int(round(1e6 / config.gps.estimator_rate_hz))
    g = gps_init(streams, len(seeds), config.gps) if config.profile == "gps" else None
    return Regime(config, gravity_m_s2, streams, period_us, g, None, np.zeros((12, len(seeds))))


def _body_rates(eul: np.ndarray, de: np.ndarray) -> np.ndarray:
    """(N, 3) body rates of (N, 3) Euler angles and rates: frames.euler_rates_to_body_rates, term by term."""
    sphi, cphi, sth, cth = np.sin(eul[:, 0]), np.cos(eul[:, 0]), np.sin(eul[:, 1]), np.cos(eul[:, 1])
    return np.stack([de[:, 0] - de[:, 2] * sth, de[:, 1] * cphi + de[:, 2] * sphi * cth,
                     -de[:, 1] * sphi + de[:, 2] * cphi * cth], axis=1)


def regime_step(R: Regime, X: np.ndarray) -> np.ndarray:
    """One regime step on the true plant states ``X`` (16, N): SensedState.update for every flight. Returns
    (and keeps in ``R.err``) the error (12, N)."""
    pos, vel, eul = X[6:12:2].T.copy(), X[7:12:2].T.copy(), X[0:6:2].T.copy()
    rates = _body_rates(eul, X[1:6:2].T)
    if R.config.profile == "gps":
        acc = np.zeros_like(vel) if R.v_last is None else (vel - R.v_last) / (R.period_us * 1e-6)
        R.gps, est = gps_step(R.gps, R.streams, R.config.gps, pos, vel, acc, eul, rates, R.gravity_m_s2)
    else:
        est = mocap_step(R.streams, R.config.mocap, pos, vel, eul, rates)
    R.v_last = vel
    de = est.euler_rad - eul
    de[:, 2] = (de[:, 2] + math.pi) % (2 * math.pi) - math.pi
    R.err = np.concatenate([est.pos_nwu_m - pos, est.vel_nwu_m_s - vel, de, est.rates_flu_rad_s - rates], axis=1).T
    return R.err


def preroll(R: Regime, X: np.ndarray, preroll_s: float) -> np.ndarray:
    """simulate()'s pre-roll: the estimator run ``preroll_s`` on the vehicles at rest (``X``, 16 × N), converged
    as before a take-off. Returns the truth offset (N, 3): the mean position error over the last second."""
    k_pre = int(round(preroll_s * 1e6 / R.period_us))
    k_avg = max(1, int(round(1e6 / R.period_us)))
    errs = []
    for k in range(k_pre):
        e = regime_step(R, X)
        if k >= k_pre - k_avg:
            errs.append(e[0:3].T)
    return np.mean(errs, axis=0) if errs else np.zeros((X.shape[1], 3))
