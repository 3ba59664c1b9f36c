"""A sensing regime run on one vehicle's true state (:mod:`quadfo_mav.sensing` with a batch of N = 1): what
the bundled SITL and the in-process simulation publish to their controllers. A plain class, ``update`` on the
simulated clock, no I/O (the PositionControl pattern).

Every estimator period (``gps.estimator_rate_hz``, 250 Hz by default) the regime's step runs on the true state
and the error it makes (estimate − truth, per published quantity) is kept; between steps the published state
is the true state plus that error. For ``gps`` that carries the estimate forward by the true motion over at most
one period (what EKF2's output predictor does with the IMU at its full rate); for ``mocap`` it holds each noise
draw for one period (a 250 Hz motion-capture system). Seeded with its own ``numpy`` generator, stepped on the
simulated clock only: deterministic in lockstep.
"""
from __future__ import annotations

import math

import numpy as np

from .. import frames
from .pipeline import gps_init, gps_step, mocap_step
from .profiles import SensorConfig


PREROLL_S = 5.0
"""s: how long the regime runs on the vehicle at rest before its clock starts (t = 0): a vehicle is powered, its
estimator converging, before anyone arms it (PX4's EKF2 fuses GNSS only after its checks have passed for 10 s,
``EKF2_REQ_*``). Without it the bundled SITL's gps estimate was still 0.3 m below the truth when the client armed
1 s in, and the scenario was flown 0.3 m nearer the ground (seeds 0 and 2 of the 10-seed gps landing table)."""


class SensedState:
    """Estimate − truth of the published state, refreshed by :meth:`update` every :attr:`period_us`."""

    def __init__(self, config: SensorConfig, seed: int, gravity_m_s2: float) -> None:
        self.config = config
        self.profile = config.profile
        self.rng = np.random.default_rng(seed)
        self.gravity = gravity_m_s2
        self.period_us = int(round(1e6 / config.gps.estimator_rate_hz))
        self.next_us = 0
        self._gps = gps_init(self.rng, 1, config.gps) if self.profile == "gps" else None
        self._v_last: tuple | None = None
        self.err = ((0.0,) * 3,) * 4
        """(pos, vel, euler, rates) errors, NWU/FLU."""

    def update(self, t_us: int, x: tuple) -> None:
        """One regime step on the plant state ``x`` at ``t_us``."""
        pos = np.array([[x[6], x[8], x[10]]])
        vel = np.array([[x[7], x[9], x[11]]])
        eul = np.array([[x[0], x[2], x[4]]])
        rates = np.array([frames.euler_rates_to_body_rates((x[0], x[2], x[4]), (x[1], x[3], x[5]))])
        if self._gps is not None:
            dt = self.period_us * 1e-6
            acc = np.zeros((1, 3)) if self._v_last is None else (vel - self._v_last) / dt
            self._gps, est = gps_step(self._gps, self.rng, self.config.gps, pos, vel, acc, eul, rates, self.gravity)
        else:
            est = mocap_step(self.rng, self.config.mocap, pos, vel, eul, rates)
        self._v_last = vel
        de = est.euler_rad - eul
        de[:, 2] = (de[:, 2] + math.pi) % (2 * math.pi) - math.pi
        self.err = tuple(tuple(a[0].tolist()) for a in (est.pos_nwu_m - pos, est.vel_nwu_m_s - vel, de,
                                                         est.rates_flu_rad_s - rates))
        self.next_us = t_us + self.period_us

    def preroll(self, x: tuple, seconds: float = PREROLL_S) -> np.ndarray:
        """Run the regime ``seconds`` on the resting state ``x`` before t = 0, then restart its clock at 0.

        Returns the mean position error (estimate − truth, NWU m) over the pre-roll's last second: the offset of
        the estimate's frame at the start (:mod:`quadfo_mav.truth`)."""
        k_pre = int(round(seconds * 1e6 / self.period_us))
        k_avg = max(1, int(round(1e6 / self.period_us)))
        errs = []
        for k in range(k_pre):
            self.update(self.next_us, x)
            if k >= k_pre - k_avg:
                errs.append(self.err[0])
        self.next_us = 0
        return np.mean(errs, axis=0) if errs else np.zeros(3)
