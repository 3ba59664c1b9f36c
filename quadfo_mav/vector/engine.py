"""N flights as arrays: the closed loop of :func:`quadfo_mav.simulate.simulate`, one array element per flight.

Struct of arrays, float64: every per-flight quantity is an array whose last axis is the flight (shape
``(..., N)``); the plant state is ``X`` of shape (16, N) (rows: φ, φ̇, θ, θ̇, ψ, ψ̇, x, ẋ, y, ẏ, z, ż, Ω1..Ω4,
the layout of :mod:`quadfo_mav.plant`). Constants that may differ per flight (plant parameters, controller
gains, limits) are arrays of shape (N,) or (rows, N) built once at the start from the scalar objects themselves
(``Plant``, ``PTFSMC``, ``PTTSMM``, ``CascadePID``), so the batch and the reference use the very same numbers.

One step, in this order (:func:`simulate_flights` composes it once, before the loop):

    every estimator period: sensing regime (optional: mocap or gps, :mod:`.sensing`; the estimate error held)
    at a control tick:      sense → land detector → controller → idle the landed → allocate (held rotor commands)
    every 100 samples:      divergence check
    every sample:           record (optional)
    every plant step:       plant (rotor lag, RK4 with the gyroscopic term and drag, ground contact)

The controller stage is one of :data:`CONTROLLER_ARRAYS` (``make(controllers, N)`` then
``update(arrays, meas, ref, run, all_run) -> outputs``): PTFSMC, PTTSMM, the cascade PID, and attitude output
(:class:`AutopilotAttitudeArrays`: any of them as the outer law, its attitude setpoint and thrust flown by the
autopilot's attitude loop, :func:`attitude_loop_update`, the stage the cascade PID also ends with).

The array functions follow the scalar code's order of operations term by term, so that each flight's
arithmetic is the reference's, bit for bit; the PTFSMC operator bank runs the scalar bank's own matrices
through the same BLAS products (:class:`OperatorSumArrays`). Nothing looser would do: the PTFSMC closed loop
amplifies any rounding difference (summing the history in another order moved rotor commands by 2.5e-2
within 5 s). Controllers of landed flights are not stepped (their state is held at the reset), as in
simulate(). Not matched: when a flight diverges, the time reported can differ from simulate()'s (it checks
every 100 samples and at non-finite rotor commands; the scalar loop also stops at a math error).

Sensing: ``sense`` adds the regime's estimate error (``sensors``: mocap or gps, each flight's noise from its
own seed, after simulate()'s pre-roll, the scenario flown from the estimated start) and each flight's seeded
white noise to the true state. A caller's ``sensing(t, X) -> (pos, vel, euler, rate, residual)`` can replace
it instead.

Memory: O(N) state plus the optional record (41 floats per recorded sample and flight).
"""
from __future__ import annotations

import bisect
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from threadpoolctl import threadpool_limits

from ..controllers.autopilot_attitude import AutopilotAttitude
from ..controllers.pid import AttitudeLoop, CascadePID
from ..controllers.ptfsmc import ERROR_LIMIT, PTFSMC
from ..controllers.pttsmm import PTTSMM
from ..land_detector import LandDetectorConfig
from ..model import Coefficients, VehicleParams
from ..scenario import Scenario, _min_jerk
from ..sensing.regime import PREROLL_S
from ..simulate import _NCOL, check_steps
from ..state import SAT_ROTOR, SAT_THRUST, SAT_TILT, SAT_TORQUE, SAT_VERTICAL
from ..timeseries import TimeSeries
from .sensing import preroll, regime_init, regime_step

__all__ = ["simulate_flights", "FlightsResult", "METRIC_COLUMNS", "SENSED_COLUMNS", "metric_columns"]

METRIC_COLUMNS = (0, 2, 4, 6, 8, 10, 16, 17, 18, 19, 20, 21, 22, 23, 34, 35, 36, 37, 38, 39, 40)
"""The columns of simulate()'s row that :func:`quadfo_mav.metrics.compute_metrics` reads (angles, positions,
attitude setpoint, thrust, torques, saturation, σ, landed): 21 of 41, for campaigns that record only them."""

SENSED_COLUMNS = tuple(range(_NCOL, _NCOL + 12))
"""With a sensing regime the record has 12 more columns after simulate()'s 41: the estimate's error (estimate −
truth) in position, velocity, Euler angles and body rates, as simulate() keeps it beside its row."""
_ERR_POS, _ERR_VEL, _ERR_EUL, _ERR_RATE = (_NCOL, _NCOL + 3), (_NCOL + 3, _NCOL + 6), (_NCOL + 6, _NCOL + 9), \
    (_NCOL + 9, _NCOL + 12)


def metric_columns(sensed: bool) -> tuple[int, ...]:
    """:data:`METRIC_COLUMNS`, plus the position and attitude estimate errors with a sensing regime (the metrics
    are taken on what the controller saw, the estimate, as simulate()'s series has it)."""
    return METRIC_COLUMNS + (tuple(range(*_ERR_POS)) + tuple(range(*_ERR_EUL)) if sensed else ())

_L = ERROR_LIMIT
_PI = math.pi
_TWO_PI = 2.0 * math.pi
_FLUSH_BELOW = 1e-280  # as quadfo_mav.fractional.sumexp: states below this are zeroed every 256 steps


def _col(values) -> np.ndarray:
    """Per-flight values as an (N,) float array."""
    return np.asarray(values, dtype=float)


def _rows(rows) -> np.ndarray:
    """Per-row per-flight values: a sequence of rows, each (N,) → (rows, N) float array."""
    return np.asarray(rows, dtype=float)


def _clip(v: np.ndarray, lim) -> np.ndarray:
    """``v if -lim < v < lim else ±lim`` of the scalar code (equal for finite v; NaN stays NaN here)."""
    return np.minimum(np.maximum(v, -lim), lim)


def _finite(v: np.ndarray, default=0.0) -> np.ndarray:
    """``v if -1e9 < v < 1e9 else default`` (quadfo_mav.controllers.pid._finite)."""
    return np.where((v > -1e9) & (v < 1e9), v, default)


def _wrap(a: np.ndarray) -> np.ndarray:
    """``(a + π) % 2π − π`` (np.remainder is Python's float %)."""
    return np.remainder(a + _PI, _TWO_PI) - _PI


# =========================================================================================== the plant
class PlantArrays:
    """The constants of :class:`quadfo_mav.plant.Plant` for N vehicles (each (N,) unless noted)."""

    def __init__(self, vehicles: Sequence[VehicleParams], dt: float):
        cs = [Coefficients.of(p) for p in vehicles]
        lam = _rows([c.lam for c in cs]).T  # (11, N)
        self.l1, self.l2, self.l3, self.l4, self.l5, self.l6, self.l7, self.l8, self.l9, self.l10, self.l11 = lam
        self.iixx = _col([1.0 / p.inertia_kg_m2[0] for p in vehicles])
        self.iiyy = _col([1.0 / p.inertia_kg_m2[1] for p in vehicles])
        self.iizz = _col([1.0 / p.inertia_kg_m2[2] for p in vehicles])
        self.im = _col([1.0 / p.mass_kg for p in vehicles])
        self.g = _col([p.gravity_m_s2 for p in vehicles])
        self.b = _col([p.thrust_coeff_n_s2 for p in vehicles])
        self.lb = _col([p.arm_length_m * p.thrust_coeff_n_s2 for p in vehicles])
        self.cd = _col([p.drag_torque_coeff_n_m_s2 for p in vehicles])
        self.lo = _col([p.rotor_speed_min_rad_s for p in vehicles])
        self.hi = _col([p.rotor_speed_max_rad_s for p in vehicles])
        self.lag = _col([math.exp(-0.5 * dt / p.motor_time_constant_s) for p in vehicles])
        self.lag2 = self.lag * self.lag
        self.dt, self.h2, self.s6 = dt, 0.5 * dt, dt / 6.0


def _rotor_inputs(P: PlantArrays, w: np.ndarray) -> tuple:
    """(T/m, τφ/Ixx, τθ/Iyy, τψ/Izz, λ2 Ω̄, λ5 Ω̄) of rotor speeds ``w`` (4, N): Plant's rotor_inputs."""
    s = w * w
    s1, s2, s3, s4 = s
    residual = w[0] - w[1] + w[2] - w[3]
    return (P.b * (s1 + s2 + s3 + s4) * P.im, P.lb * (s1 - s3) * P.iixx, P.lb * (s2 - s4) * P.iiyy,
            P.cd * (s1 - s2 + s3 - s4) * P.iizz, P.l2 * residual, P.l5 * residual)


def _stage(P: PlantArrays, y: np.ndarray, u: tuple, d: np.ndarray) -> np.ndarray:
    """dy/dt (12, N) at the stage state ``y`` (12, N), Plant's ``stage`` with ``y + h k`` done by the caller."""
    tm, u_phi, u_th, u_psi, gyro_phi, gyro_th = u
    dphi, dth, dpsi = y[1], y[3], y[5]
    vx, vy, vz = y[7], y[9], y[11]
    sa = np.sin(y[0:6:2])
    ca = np.cos(y[0:6:2])
    sphi, sth, spsi = sa
    cphi, cth, cpsi = ca
    k = np.empty_like(y)
    k[0:12:2] = y[1:12:2]
    k[1] = P.l1 * dth * dpsi + gyro_phi * dth + P.l3 * dphi * dphi + u_phi + d[3]
    k[3] = P.l4 * dphi * dpsi + gyro_th * dphi + P.l6 * dth * dth + u_th + d[4]
    k[5] = P.l7 * dphi * dth + P.l8 * dpsi * dpsi + u_psi + d[5]
    k[7] = P.l9 * vx + tm * (cphi * sth * cpsi + sphi * spsi) + d[0]
    k[9] = P.l10 * vy + tm * (cphi * sth * spsi - sphi * cpsi) + d[1]
    k[11] = P.l11 * vz + tm * cphi * cth - P.g + d[2]
    return k


def plant_step(P: PlantArrays, X: np.ndarray, cmd: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The plant state ``dt`` later (16, N), rotor commands ``cmd`` (4, N) held; Plant.step for every flight.

    ``d`` (6, N) is the disturbance at the start of the step. Commands are clamped to each rotor's range.
    """
    c = np.minimum(np.maximum(cmd, P.lo), P.hi)
    e = X[12:16] - c
    w1 = c + e * P.lag2
    u0 = _rotor_inputs(P, X[12:16])
    uh = _rotor_inputs(P, c + e * P.lag)
    u1 = _rotor_inputs(P, w1)
    x = X[:12]
    k1 = _stage(P, x, u0, d)
    k2 = _stage(P, x + P.h2 * k1, uh, d)
    k3 = _stage(P, x + P.h2 * k2, uh, d)
    k4 = _stage(P, x + P.dt * k3, u1, d)
    Y = np.empty_like(X)
    Y[:12] = x + P.s6 * (k1 + 2.0 * (k2 + k3) + k4)
    Y[12:16] = w1
    low = Y[10] <= 0.0
    if low.any():  # ground contact: only flights on or below the ground pay for it
        every = bool(low.all())  # (all of them after a landing: then in place, no gather and scatter)
        idx = slice(None) if every else np.flatnonzero(low)
        y = Y if every else Y[:, idx]
        y[10] = 0.0
        y[11] = np.where(y[11] < 0.0, 0.0, y[11])
        lift = P.l11[idx] * y[11] + u1[0][idx] * np.cos(y[0]) * np.cos(y[2]) - P.g[idx] + d[2][idx]
        rest = lift <= 0.0
        if rest.any():
            xi = X[:, idx]
            still = (xi[10] <= 0.0) & (xi[11] <= 0.0)
            for j in (0, 1, 2, 3, 5, 7, 9, 11):
                y[j] = np.where(rest, 0.0, y[j])
            for j in (4, 6, 8):
                y[j] = np.where(rest & still, xi[j], y[j])
        if not every:
            Y[:, idx] = y
    return Y


# ================================================================================= shared controller parts
class ThrustVectorArrays:
    """ThrustVectorLimits and the mass, per flight."""

    def __init__(self, limits, masses):
        self.uc_min = _col([lm.uc_min_m_s2 for lm in limits])
        self.tan_tilt = _col([lm.tan_tilt_max for lm in limits])
        self.t_min = _col([lm.thrust_min_n for lm in limits])
        self.t_max = _col([lm.thrust_max_n for lm in limits])
        self.m = _col(masses)


def thrust_vector(TV: ThrustVectorArrays, ua, ub, uc, psi_d):
    """thrust_vector_limited: (T, φd, θd, flags, Ua', Ub', Uc'), arrays (N,), flags int64."""
    flags = np.zeros(ua.shape, dtype=np.int64)
    low = uc < TV.uc_min
    uc = np.where(low, TV.uc_min, uc)
    flags |= np.where(low, SAT_VERTICAL, 0)
    h = np.sqrt(ua * ua + ub * ub)
    hmax = uc * TV.tan_tilt
    tilt = h > hmax
    if tilt.any():
        s = np.where(tilt, hmax / np.where(tilt, h, 1.0), 1.0)
        ua = np.where(tilt, ua * s, ua)
        ub = np.where(tilt, ub * s, ub)
        h = np.where(tilt, hmax, h)
        flags |= np.where(tilt, SAT_TILT, 0)
    norm = np.sqrt(h * h + uc * uc)
    sp, cp = np.sin(psi_d), np.cos(psi_d)
    s_phi = (ua * sp - ub * cp) / norm
    phi_d = np.arcsin(np.minimum(np.maximum(s_phi, -1.0), 1.0))
    theta_d = np.arctan2(ua * cp + ub * sp, uc)
    thrust = TV.m * norm
    hi, lo = thrust > TV.t_max, thrust < TV.t_min
    thrust = np.where(hi, TV.t_max, np.where(lo, TV.t_min, thrust))
    flags |= np.where(hi | lo, SAT_THRUST, 0)
    k = thrust / (TV.m * norm)
    return thrust, phi_d, theta_d, flags, ua * k, ub * k, uc * k


class TorqueLimitArrays:
    """The constants of thrust_vector.torque_limits for each flight's (controller-side) vehicle."""

    def __init__(self, vehicles: Sequence[VehicleParams]):
        self.f_lo = _col([p.thrust_coeff_n_s2 * p.rotor_speed_min_rad_s ** 2 for p in vehicles])
        self.f_hi = _col([p.thrust_coeff_n_s2 * p.rotor_speed_max_rad_s ** 2 for p in vehicles])
        self.l = _col([p.arm_length_m for p in vehicles])
        self.yaw_k = _col([p.thrust_coeff_n_s2 / p.drag_torque_coeff_n_m_s2 for p in vehicles])


def clamp_torque(TL: TorqueLimitArrays, thrust, tx, ty, tz):
    """torque_limits' clamp: (tx, ty, tz, saturated) per flight."""
    r = 0.5 * thrust - 2.0 * TL.f_lo
    r2 = 2.0 * TL.f_hi - 0.5 * thrust
    r = np.where(r2 < r, r2, r)
    r = TL.l * np.where(r > 0.0, r, 0.0)
    sat = (tx > r) | (tx < -r) | (ty > r) | (ty < -r)
    tx = np.where(tx > r, r, np.where(tx < -r, -r, tx))
    ty = np.where(ty > r, r, np.where(ty < -r, -r, ty))
    ax, ay = np.abs(tx) / TL.l, np.abs(ty) / TL.l
    y_lo = 2.0 * (2.0 * TL.f_lo + ax) - thrust
    y2 = thrust - 2.0 * (2.0 * TL.f_hi - ay)
    y_lo = np.where(y2 > y_lo, y2, y_lo)
    y_hi = 2.0 * (2.0 * TL.f_hi - ax) - thrust
    y2 = thrust - 2.0 * (2.0 * TL.f_lo + ay)
    y_hi = np.where(y2 < y_hi, y2, y_hi)
    y = tz * TL.yaw_k
    above, below = y > y_hi, y < y_lo
    tz = np.where(above, np.where(0.0 > y_hi, 0.0, y_hi) / TL.yaw_k,
                  np.where(below, np.where(0.0 < y_lo, 0.0, y_lo) / TL.yaw_k, tz))
    return tx, ty, tz, sat | above | below


class FilterArrays:
    """CommandFilter constants per flight, and its state: x, v (2, N), started (N,)."""

    def __init__(self, filters, n: int):
        subs = {f._sub for f in filters}
        if len(subs) != 1:
            raise ValueError("flights whose command filters need different numbers of sub-steps (natural "
                             "frequency × dt) cannot share a batch")
        self.sub = subs.pop()
        self.h = _col([f._h for f in filters])
        self.w2 = _col([f._w2 for f in filters])
        self.k2 = _col([f._k2 for f in filters])
        self.vmax = _col([f.rate_max for f in filters])
        self.amax = _col([f.acc_max for f in filters])
        self.x = np.zeros((2, n))
        self.v = np.zeros((2, n))
        self.started = np.zeros(n, dtype=bool)

    def reset(self, idx: np.ndarray) -> None:
        self.x[:, idx] = 0.0
        self.v[:, idx] = 0.0
        self.started[idx] = False


def filter_peek(F: FilterArrays, u0, u1, run):
    """CommandFilter.peek2 for the flights in ``run``: starts the filter at (u0, u1) on its first call."""
    start = run & ~F.started
    if start.any():
        F.x[0] = np.where(start, u0, F.x[0])
        F.x[1] = np.where(start, u1, F.x[1])
        F.started |= start
    return F.x[0].copy(), F.v[0].copy(), F.x[1].copy(), F.v[1].copy()


def filter_advance(F: FilterArrays, u: np.ndarray, run, all_run: bool):
    """CommandFilter.advance2: the first sub-step's accelerations (2, N); the state advances where ``run``."""
    x, v, dt, amax, vmax = F.x, F.v, F.h, F.amax, F.vmax
    first = None
    for k in range(F.sub):
        a = F.w2 * (u - x) - F.k2 * v
        a = np.minimum(np.maximum(a, -amax), amax)
        v1 = v + a * dt
        up, dn = v1 > vmax, v1 < -vmax
        a = np.where(up, (vmax - v) / dt, np.where(dn, (-vmax - v) / dt, a))
        v1 = np.where(up, vmax, np.where(dn, -vmax, v1))
        x = x + (v + 0.5 * a * dt) * dt
        v = v1
        if k == 0:
            first = a
    if all_run:
        F.x, F.v = x, v
    else:
        F.x, F.v = np.where(run, x, F.x), np.where(run, v, F.v)
    return first


# ==================================================================================== fractional operators
BATCHED_FRACTIONAL_METHODS = ("sumexp", "oustaloup")
"""The PTFSMC operator designs :class:`OperatorSumArrays` batches (those whose bank has the slot matrices)."""

_BLAS_FLIGHTS = 96
"""Flights per matrix product of the operator bank: one block's state (87 × 96·12 floats, 800 kB) fits the
L2 cache. The products run with BLAS limited to one thread (threadpoolctl): multithreaded OpenBLAS rounds
the skinny history product of a wide matrix unlike the scalar bank's 2 × 87 by 87 × 12 one (measured here:
different from 256 flights per product on), and on 2 shared cores its threads make these small products
30-60x slower. Single-threaded, every flight's columns are the scalar's bit for bit at any width."""


class OperatorSumArrays:
    """The PTFSMC operator-sum bank (:class:`quadfo_mav.fractional.sums.ExpSum`) for N flights of one design.

    The scalar bank's own matrices and layout, one copy of its state matrix (rows × 12 columns) per flight,
    in blocks of B ≤ :data:`_BLAS_FLIGHTS` flights: ``S`` is (blocks, rows, 12, B), a block's column
    ``c·B + j`` being column c of flight j. Each of the bank's products (history ``W_slot @ S``, update
    ``PQ_slot @ slots``) is taken per block and per group of identical operators (ExpSum's column groups are
    contiguous here), on the group's own columns only: every element is the same BLAS dot product over the
    same rows as in the scalar bank, so each flight's values are the scalar's bit for bit. The newest-sample
    slot alternates per flight as in the scalar bank. N is padded to blocks × B with flights that are fed
    zeros (their state stays zero).
    """

    def __init__(self, template, n: int):
        t = template
        self.R, self.C = R, C = t._s.shape
        self.k = k = t._u.shape[0]
        nb = -(-n // _BLAS_FLIGHTS)
        self.B = B = -(-n // nb)
        self.NB, self.n, self.np = nb, n, nb * B
        self.ng = ng = t._hist.shape[0]
        self.cm = cm = C // ng  # columns per group
        self.tm = t._pq_slot[0].shape[1] // (2 * ng)  # terms per column
        # per slot parity: the history matrix (both rows) and the update matrix over every slot row. A group's
        # own slot rows alone would skip exact zeros of the dot products, which OpenBLAS then rounds
        # differently for 2 rows (oustaloup: 1e-10 after 2 s), although not for 4 (sumexp)
        self.W = [np.ascontiguousarray(t._w_slot[p]) for p in (0, 1)]
        self.PQ = [[np.ascontiguousarray(t._pq_slot[p]) for g in range(ng)]
                   for p in (0, 1)]
        self.decay = np.repeat(t._decay, B, axis=1)[None]  # (1, k, C·B)
        rows, cols = np.unravel_index(np.asarray(t._put_slot), t._s.shape)  # (2, inputs) each
        self.put_row, self.put_col = rows, cols
        self.x0_row, self.x0_col = np.unravel_index(t._put_x0, t._s.shape)
        self.caputo = t._caputo[:, None]
        self.any_caputo = t._any_caputo
        self.start = np.asarray(t._start)[:, None]
        self.running = np.asarray(t._running)[:, None]
        cols_h = t._hist.shape[1]
        self.pick = []  # per channel: the (group, column) entries of the mixing matrix (one or two)
        for c in range(t.channels):
            self.pick.append([(int(j) // cols_h, int(j) % cols_h) for j in np.flatnonzero(t._mix[c])])
        for ent in self.pick:
            for g, at in ent:
                if not g * cm <= at < (g + 1) * cm:
                    raise ValueError("operator layout: a channel reads another group's column")
        self.inputs = t.inputs
        self.S = np.zeros((nb, R, C * B))
        self.S4 = self.S.reshape(nb, R, C, B)
        self.H = np.zeros((nb, ng, C * B))  # every group's history row for every column
        self.H4 = self.H.reshape(nb, ng, C, B)
        self.tmp = np.zeros((nb, ng, k, cm * B))  # the update's products, group by group
        self.xp = np.zeros((self.inputs, self.np))
        self.x0 = np.zeros((self.inputs, self.np))
        self.slot = np.zeros(self.np, dtype=np.intp)
        self.count = np.zeros(self.np, dtype=np.int64)

    def _pad(self, m: np.ndarray, fill: bool) -> np.ndarray:
        if self.np == self.n:
            return m
        return np.concatenate([m, np.full(self.np - self.n, fill)])

    def reset(self, idx: np.ndarray) -> None:
        b, j = idx // self.B, idx % self.B
        self.S4[b, :, :, j] = 0.0
        self.x0[:, idx] = 0.0
        self.slot[idx] = 0
        self.count[idx] = 0

    def _blocks(self, fn) -> None:
        """Run ``fn(b, p, cols)`` for every block and slot parity present in it (``cols``: None = all flights)."""
        par = self.slot
        p0 = int(par[0])
        if bool(np.all(par == p0)):
            for b in range(self.NB):
                fn(b, p0, None)
            return
        P = par.reshape(self.NB, self.B)
        for b in range(self.NB):
            for p in (0, 1):
                sel = np.flatnonzero(P[b] == p)
                if sel.size:
                    fn(b, p, None if sel.size == self.B else sel)

    def history(self) -> np.ndarray:
        """(channels, N): the part of each channel's value fixed by earlier samples (ExpSum.history)."""
        S, H, B = self.S, self.H, self.B

        def hist(b, p, sel):  # all columns: a one-row product would be a BLAS gemv, which sums in another order
            if sel is None:
                np.dot(self.W[p], S[b], out=H[b])
            else:
                h = np.dot(self.W[p], S[b]).reshape(self.ng, self.C, B)
                self.H4[b][:, :, sel] = h[:, :, sel]
        self._blocks(hist)
        H4, n = self.H4, self.n
        out = np.empty((len(self.pick), n))
        for c, ent in enumerate(self.pick):
            g, at = ent[0]
            out[c] = H4[:, g, at].reshape(-1)[:n]
            for g, at in ent[1:]:
                out[c] += H4[:, g, at].reshape(-1)[:n]
        return out

    def gain(self) -> np.ndarray:
        """(inputs, N): each input's coefficient at this sample (the start gain before the first commit)."""
        return np.where(self.count[:self.n] > 0, self.running, self.start)

    def commit(self, x: np.ndarray, run: np.ndarray, all_run: bool) -> None:
        """Feed this tick's inputs ``x`` (inputs, N) for the flights in ``run`` and advance them (ExpSum.commit)."""
        xp = self.xp
        xp[:, :self.n] = x
        runp = self._pad(run, True)
        first = runp & (self.count == 0)
        act = runp & (self.count > 0)
        S, S4, B, nb, k, cm, tm = self.S, self.S4, self.B, self.NB, self.k, self.cm, self.tm
        if self.any_caputo and first.any():
            self.x0 = np.where(first, xp * self.caputo, self.x0)
            fi = np.flatnonzero(first)
            S4[(fi // B)[None, :], self.x0_row[:, None], self.x0_col[:, None], (fi % B)[None, :]] = self.x0[:, fi]
        v = (xp - self.x0 if self.any_caputo else xp).reshape(-1, nb, B)
        for p in (0, 1):
            sel = runp & (self.slot == p)
            if all_run and sel.all():
                S4[:, self.put_row[p], self.put_col[p], :] = v.transpose(1, 0, 2)
            elif sel.any():
                fi = np.flatnonzero(sel)
                S4[(fi // B)[None, :], self.put_row[p][:, None], self.put_col[p][:, None], (fi % B)[None, :]] = \
                    v.reshape(-1, self.np)[:, fi]
        if act.any():
            tmp = self.tmp

            def update(b, p, sel):
                for g in range(self.ng):
                    cs = slice(g * cm * B, (g + 1) * cm * B)
                    rows = slice(k, k + 2 * tm * self.ng)
                    if sel is None:
                        np.dot(self.PQ[p][g], S[b, rows, cs], out=tmp[b, g])
                    else:
                        r = np.dot(self.PQ[p][g], S[b, rows, cs]).reshape(k, cm, B)
                        tmp[b, g].reshape(k, cm, B)[:, :, sel] = r[:, :, sel]
            self._blocks(update)
            u = S[:, :k]
            u *= self.decay
            if not act.all():  # flights not started (or landed) have a zero state: keep it zero
                tmp.reshape(nb, self.ng, k, cm, B)[...] *= act.reshape(nb, 1, 1, 1, B)
            u.reshape(nb, k, self.ng, cm * B)[...] += tmp.transpose(0, 2, 1, 3)
        self.slot = np.where(runp, 1 - self.slot, self.slot)
        self.count += runp
        flush = act & ((self.count & 255) == 0)
        if flush.any():
            u4 = S4[:, :k]
            np.copyto(u4, 0.0, where=(np.abs(u4) < _FLUSH_BELOW) & flush.reshape(nb, 1, 1, B))


# ================================================================================================ PTFSMC
def _sliding_mode_common(arrays, ctrls, n: int) -> None:
    """What PTFSMC and PTTSMM share, per flight: λ, the inertia terms, arm length, g, the thrust-vector and
    torque limits, and the attitude command filter."""
    arrays.lam = _rows([c._lam for c in ctrls]).T
    arrays.ib = _rows([c._ib for c in ctrls]).T
    arrays.arm = _col([c._arm for c in ctrls])
    arrays.g = _col([c._g for c in ctrls])
    arrays.tv = ThrustVectorArrays([c._tv_limits for c in ctrls], [c._m for c in ctrls])
    arrays.tl = TorqueLimitArrays([c.vehicle for c in ctrls])
    arrays.filter = FilterArrays([c._filter for c in ctrls], n)


class PTFSMCArrays:
    """Gains and state of :class:`~quadfo_mav.controllers.ptfsmc.PTFSMC` for N flights (one design of the
    fractional operators; everything else per flight)."""

    def __init__(self, ctrls: Sequence[PTFSMC], n: int):
        c0 = ctrls[0]
        key = (c0.fractional_method, repr(c0.fractional_options), c0.gains["position"]["alpha"],
               c0.gains["attitude"]["alpha"], c0.dt_s)
        for c in ctrls:
            k = (c.fractional_method, repr(c.fractional_options), c.gains["position"]["alpha"],
                 c.gains["attitude"]["alpha"], c.dt_s)
            if k != key:
                raise ValueError("PTFSMC flights of one batch must share the fractional method, options, alpha "
                                 "and step (simulate_flights groups them)")
        if not hasattr(c0._ops, "_w_slot"):
            raise ValueError(f"no batched form of the '{c0.fractional_method}' operators (sumexp and oustaloup have one)")
        self.ops = OperatorSumArrays(c0._ops, n)
        # per channel (6, N): γ, k_c, 1−q, 1+q, k_s, 1−qs, 1+qs (rows x, y, z from position, φ, θ, ψ from attitude)
        kp = _rows([c._kp for c in ctrls]).T  # (7, N)
        ka = _rows([c._ka for c in ctrls]).T
        kk = np.concatenate([np.repeat(kp[:, None], 3, axis=1), np.repeat(ka[:, None], 3, axis=1)], axis=1)
        self.gam, self.kc, self.p1, self.p2, self.ks, self.s1, self.s2 = kk  # each (6, N)
        self.h = _rows([c.switching_gain for c in ctrls]).T  # (6, N)
        _sliding_mode_common(self, ctrls, n)

    def reset(self, idx: np.ndarray) -> None:
        self.ops.reset(idx)
        self.filter.reset(idx)


def ptfsmc_update(C: PTFSMCArrays, meas, ref, run, all_run: bool) -> dict:
    """PTFSMC.update for every flight (outputs of flights not in ``run`` are discarded by the caller)."""
    pos, vel, eul, rate, om = meas
    L = _L
    psi_d = ref["yaw"]
    psi_d = np.where((psi_d > -L) & (psi_d < L), psi_d, 0.0)
    phi, theta, psi = eul
    F = C.filter
    phi_d, dphi_d, theta_d, dtheta_d = filter_peek(F, np.where((phi > -1.6) & (phi < 1.6), phi, 0.0),
                                                   np.where((theta > -1.6) & (theta < 1.6), theta, 0.0), run)
    e = np.empty((6,) + phi.shape)
    de = np.empty_like(e)
    e[0:3] = pos - ref["pos"]
    de[0:3] = vel - ref["vel"]
    e[3], e[4], e[5] = phi - phi_d, theta - theta_d, psi - psi_d
    de[3], de[4], de[5] = rate[0] - dphi_d, rate[1] - dtheta_d, rate[2] - ref["yaw_rate"]
    e5 = e[5]
    e[0:5] = _clip(e[0:5], L)
    e[5] = np.where((e5 > -L) & (e5 < L), _wrap(e5), 0.0)
    de = _clip(de, L)

    ops = C.ops
    hs = ops.history()
    k = ops.gain()
    a = np.abs(e)
    f = np.copysign(C.kc * (np.power(a, C.p1) + np.power(a, C.p2)), e)
    g = C.gam * e + de
    sig = hs[0:6] + k[0:6] * f + k[6:12] * g
    a = np.abs(sig)
    w = np.where(a > 0.0, np.copysign(C.ks * (np.power(a, C.s1) + np.power(a, C.s2)) + C.h, sig), 0.0)
    v = hs[6:12] + k[12:18] * w
    ops.commit(np.concatenate([f, g, w]), run, all_run)

    lam = C.lam
    vc = _clip(vel, L)
    acc = _clip(ref["acc"], L)
    gam = C.gam
    ua = acc[0] - lam[8] * vc[0] - gam[0] * de[0] - f[0] - v[0]
    ub = acc[1] - lam[9] * vc[1] - gam[1] * de[1] - f[1] - v[1]
    uc = acc[2] + C.g - lam[10] * vc[2] - gam[2] * de[2] - f[2] - v[2]
    thrust, phi_raw, theta_raw, flags, _, _, _ = thrust_vector(C.tv, ua, ub, uc, psi_d)
    ddphi_d, ddtheta_d = filter_advance(F, np.stack([phi_raw, theta_raw]), run, all_run)

    om = np.where((om > -1e5) & (om < 1e5), om, 0.0)
    dp, dt_, dy_ = _clip(rate, L)
    ydd = _clip(ref["yaw_acc"], L)
    ib = C.ib
    tau_phi = ib[0] * (ddphi_d - lam[0] * dt_ * dy_ - lam[1] * om * dt_ - lam[2] * dp * dp - gam[3] * de[3] - f[3]
                       - v[3])
    tau_theta = ib[1] * (ddtheta_d - lam[3] * dp * dy_ - lam[4] * om * dp - lam[5] * dt_ * dt_ - gam[4] * de[4]
                         - f[4] - v[4])
    tau_psi = ib[2] * (ydd - lam[6] * dp * dt_ - lam[7] * dy_ * dy_ - gam[5] * de[5] - f[5] - v[5])
    arm = C.arm
    tx, ty, tz, sat = clamp_torque(C.tl, thrust, arm * tau_phi, arm * tau_theta, tau_psi)
    flags |= np.where(sat, SAT_TORQUE, 0)
    return {"thrust": thrust, "torque": (tx, ty, tz), "euler_sp": (phi_d, theta_d, psi_d), "flags": flags,
            "error": e, "sigma": sig}


# ================================================================================================ PTTSMM
class PTTSMMArrays:
    """Gains and state (the command filter) of :class:`~quadfo_mav.controllers.pttsmm.PTTSMM` for N flights."""

    _LAW = ("q", "kc", "p1", "p2", "dp1", "dp2", "eps", "ca", "cc", "ks", "ps1", "ps2", "ib")

    def __init__(self, ctrls: Sequence[PTTSMM], n: int):
        for loop, attr in (("lp", "_lp"), ("la", "_la")):
            setattr(self, loop, {k: _col([getattr(getattr(c, attr), k) for c in ctrls]) for k in self._LAW})
        k = _rows([c.switching_gain for c in ctrls]).T
        self.kpos, self.katt = k[0:3], k[3:6]
        _sliding_mode_common(self, ctrls, n)

    def reset(self, idx: np.ndarray) -> None:
        self.filter.reset(idx)


def _pttsmm_terms(law: dict, e, de, k):
    """_Law.terms for (3, N) blocks: (s, Φ'(e) ė + Φs(s) + k sign s)."""
    a = np.abs(e)
    inside = a < law["eps"]
    ca, cc = law["ca"], law["cc"]
    with np.errstate(divide="ignore", invalid="ignore"):
        aq = np.power(a, law["q"])
        f = np.where(inside, e * (ca + cc * e * e), np.copysign(law["kc"] * (np.power(a, law["p1"])
                                                                             + np.power(a, law["p2"])), e))
        df = np.where(inside, ca + 3.0 * cc * e * e, law["dp1"] / aq + law["dp2"] * aq)
        s = de + f
        b = np.abs(s)
        kb = b * law["ib"]
        r = np.where(b > 0.0, np.copysign(law["ks"] * (np.power(b, law["ps1"]) + np.power(b, law["ps2"]))
                                          + np.where(kb >= 1.0, k, k * kb), s), 0.0)
    return s, df * de + r


def pttsmm_update(C: PTTSMMArrays, meas, ref, run, all_run: bool) -> dict:
    """PTTSMM.update for every flight."""
    pos, vel, eul, rate, om = meas
    L = _L
    lam = C.lam
    e_p = _clip(pos - ref["pos"], L)
    s_p, w_p = _pttsmm_terms(C.lp, e_p, _clip(vel - ref["vel"], L), C.kpos)
    acc = _clip(ref["acc"], L)
    vc = _clip(vel, L)
    ua = acc[0] - lam[8] * vc[0] - w_p[0]
    ub = acc[1] - lam[9] * vc[1] - w_p[1]
    uc = acc[2] + C.g - lam[10] * vc[2] - w_p[2]
    psi_d = ref["yaw"]
    psi_d = np.where((psi_d > -L) & (psi_d < L), psi_d, 0.0)
    thrust, phi_raw, theta_raw, flags, _, _, _ = thrust_vector(C.tv, ua, ub, uc, psi_d)
    phi, theta, psi = eul
    F = C.filter
    phi_d, dphi_d, theta_d, dtheta_d = filter_peek(F, np.where((phi > -1.6) & (phi < 1.6), phi, 0.0),
                                                   np.where((theta > -1.6) & (theta < 1.6), theta, 0.0), run)
    ddphi_d, ddtheta_d = filter_advance(F, np.stack([phi_raw, theta_raw]), run, all_run)
    dp, dt_, dy_ = _clip(rate, L)
    e_a = np.empty_like(e_p)
    e_a[0], e_a[1] = _clip(phi - phi_d, L), _clip(theta - theta_d, L)
    e5 = psi - psi_d
    e_a[2] = np.where((e5 > -L) & (e5 < L), _wrap(e5), 0.0)
    de_a = np.stack([_clip(dp - dphi_d, L), _clip(dt_ - dtheta_d, L), _clip(dy_ - ref["yaw_rate"], L)])
    s_a, w_a = _pttsmm_terms(C.la, e_a, de_a, C.katt)
    om = np.where((om > -1e5) & (om < 1e5), om, 0.0)
    ib = C.ib
    tau_phi = ib[0] * (ddphi_d - lam[0] * dt_ * dy_ - lam[1] * om * dt_ - lam[2] * dp * dp - w_a[0])
    tau_theta = ib[1] * (ddtheta_d - lam[3] * dp * dy_ - lam[4] * om * dp - lam[5] * dt_ * dt_ - w_a[1])
    tau_psi = ib[2] * (_clip(ref["yaw_acc"], L) - lam[6] * dp * dt_ - lam[7] * dy_ * dy_ - w_a[2])
    arm = C.arm
    tx, ty, tz, sat = clamp_torque(C.tl, thrust, arm * tau_phi, arm * tau_theta, tau_psi)
    flags |= np.where(sat, SAT_TORQUE, 0)
    return {"thrust": thrust, "torque": (tx, ty, tz), "euler_sp": (phi_d, theta_d, psi_d), "flags": flags,
            "error": np.concatenate([e_p, e_a]), "sigma": np.concatenate([s_p, s_a])}


# =================================================================================================== PID
class AttitudeLoopArrays:
    """Gains and state of :class:`~quadfo_mav.controllers.pid.AttitudeLoop` (attitude P + rate PID) for N
    flights: the cascade PID's inner loops, and the autopilot's attitude loop of attitude output."""

    def __init__(self, loops: Sequence[AttitudeLoop], n: int):
        A = loops
        self.dt = _col([a.dt_s for a in A])
        self.p_att = _rows([a._p_att for a in A]).T
        self.rate_max = _rows([a._rate_max for a in A]).T
        self.r_kp, self.r_ki, self.r_kd = (_rows([getattr(a, k) for a in A]).T for k in ("_kp", "_ki", "_kd"))
        self.r_lim = _rows([a._int_lim for a in A]).T
        self.r_kf = _col([a._k_d for a in A])
        self.scale = _rows([a._scale for a in A]).T
        self.weight = _col([a.vehicle.weight_n for a in A])
        self.t_max = _col([a.vehicle.thrust_max_n for a in A])
        self.t_min = _col([a.vehicle.thrust_min_n for a in A])
        self.tl = TorqueLimitArrays([a.vehicle for a in A])
        self.r_int = np.zeros((3, n))
        self.r_prev = np.zeros((3, n))
        self.r_dot = np.zeros((3, n))
        self.sat_sign = np.zeros((3, n))
        self.started = np.zeros(n, dtype=bool)

    def reset(self, idx: np.ndarray) -> None:
        for a in (self.r_int, self.r_prev, self.r_dot, self.sat_sign):
            a[:, idx] = 0.0
        self.started[idx] = False


def attitude_loop_update(C: AttitudeLoopArrays, eul, rate, euler_sp, yaw_rate_ff, thrust, run, all_run: bool):
    """AttitudeLoop.update for every flight: (thrust limited, torques (tx, ty, tz), torque saturated) of the
    attitude setpoint ``euler_sp`` (φd, θd, ψd) and ``thrust``; the state advances where ``run``."""
    keep = None if all_run else ~run

    def commit(old, new):
        return new if keep is None else np.where(keep, old, new)

    phi_d, theta_d, yaw_sp = euler_sp
    phi, theta, psi = eul
    # attitude P → rate setpoint
    ea = np.stack([phi_d - phi, theta_d - theta, _wrap(yaw_sp - psi)])
    r = C.p_att * _finite(ea)
    r[0] += 0.0
    r[1] += 0.0
    r[2] += yaw_rate_ff
    r = np.where(r > C.rate_max, C.rate_max, np.where(r < -C.rate_max, -C.rate_max, r))
    # rate PID
    dt = C.dt
    th = _finite(thrust, C.weight)
    th = np.where(th > C.t_max, C.t_max, np.where(th < C.t_min, C.t_min, th))
    meas_r = _finite(rate)
    rprev = np.where(run & ~C.started, meas_r, C.r_prev)
    er = _finite(r) - meas_r
    r_dot = C.r_dot + C.r_kf * ((meas_r - rprev) / dt - C.r_dot)
    s = C.sat_sign
    frozen = (s != 0.0) & ((er > 0.0) == (s > 0.0))
    ri = C.r_int + C.r_ki * er * dt
    ri = np.where(ri > C.r_lim, C.r_lim, np.where(ri < -C.r_lim, -C.r_lim, ri))
    r_int = np.where(frozen, C.r_int, ri)
    u = C.r_kp * er + r_int - C.r_kd * r_dot
    t = u * C.scale
    cx, cy, cz, sat = clamp_torque(C.tl, th, t[0], t[1], t[2])
    cc = np.stack([cx, cy, cz])
    sat_sign = np.where(cc == t, 0.0, np.where(t > cc, 1.0, -1.0))
    C.r_int, C.r_dot, C.r_prev = commit(C.r_int, r_int), commit(C.r_dot, r_dot), commit(C.r_prev, meas_r)
    C.sat_sign = commit(C.sat_sign, sat_sign)
    C.started |= run
    return th, (cx, cy, cz), sat


class PIDArrays:
    """Gains and state of :class:`~quadfo_mav.controllers.pid.CascadePID` for N flights."""

    def __init__(self, ctrls: Sequence[CascadePID], n: int):
        P = [c.position for c in ctrls]
        self.dt = _col([p.dt_s for p in P])
        self.p_pos = _rows([p._p_pos for p in P]).T
        self.vmax_xy = _col([p._vmax_xy for p in P])
        self.vmax_up = _col([p._vmax_up for p in P])
        self.vmax_dn = _col([p._vmax_dn for p in P])
        self.v_kp, self.v_ki, self.v_kd = (_rows([getattr(p, k) for p in P]).T for k in ("_kp", "_ki", "_kd"))
        self.v_lim = _rows([p._int_lim for p in P]).T
        self.v_kf = _col([p._k_d for p in P])
        self.g = _col([p.vehicle.gravity_m_s2 for p in P])
        self.tv = ThrustVectorArrays([p._limits for p in P], [p.vehicle.mass_kg for p in P])
        self.attitude = AttitudeLoopArrays([c.attitude for c in ctrls], n)
        self.v_int = np.zeros((3, n))
        self.v_prev = np.zeros((3, n))
        self.v_dot = np.zeros((3, n))
        self.started = np.zeros(n, dtype=bool)

    def reset(self, idx: np.ndarray) -> None:
        for a in (self.v_int, self.v_prev, self.v_dot):
            a[:, idx] = 0.0
        self.started[idx] = False
        self.attitude.reset(idx)


def _hypot_exact(vx, vy):
    """math.hypot per flight (CPython's own algorithm, which numpy's hypot may miss by an ulp)."""
    return _col([math.hypot(a, b) for a, b in zip(vx.tolist(), vy.tolist())])


def pid_update(C: PIDArrays, meas, ref, run, all_run: bool) -> dict:
    """CascadePID.update for every flight; the state advances where ``run``."""
    pos, vel, eul, rate, om = meas
    keep = None if all_run else ~run

    def commit(old, new):
        return new if keep is None else np.where(keep, old, new)

    # position loop: P → velocity setpoint, limited
    v = C.p_pos * _finite(ref["pos"] - pos) + _finite(ref["vel"])
    h = np.hypot(v[0], v[1])
    near = h > C.vmax_xy * (1.0 - 1e-12)
    if near.any():  # the limit is active or close: the scalar's math.hypot decides
        idx = np.flatnonzero(near)
        h[idx] = _hypot_exact(v[0, idx], v[1, idx])
    over = h > C.vmax_xy
    if over.any():
        k = np.where(over, C.vmax_xy / np.where(over, h, 1.0), 1.0)
        v[0] = np.where(over, v[0] * k, v[0])
        v[1] = np.where(over, v[1] * k, v[1])
    v[2] = np.where(v[2] > C.vmax_up, C.vmax_up, np.where(v[2] < -C.vmax_dn, -C.vmax_dn, v[2]))
    # velocity PID
    dt = C.dt
    velf = _finite(vel)
    first = run & ~C.started
    vprev = np.where(first, velf, C.v_prev)
    e = _finite(v) - velf
    v_dot = C.v_dot + C.v_kf * ((velf - vprev) / dt - C.v_dot)
    acc = C.v_kp * e + C.v_int - C.v_kd * v_dot + _finite(ref["acc"])
    thrust, phi_d, theta_d, flags, ua, ub, uc = thrust_vector(C.tv, acc[0], acc[1], acc[2] + C.g, ref["yaw"])
    v_int = C.v_int.copy()
    for i, produced in ((0, ua), (1, ub)):
        kp = C.v_kp[i]
        with np.errstate(divide="ignore", invalid="ignore"):
            ei = np.where(kp > 0.0, e[i] - (2.0 / kp) * (acc[i] - produced), e[i])
        vi = v_int[i] + C.v_ki[i] * ei * dt
        v_int[i] = np.where(vi > C.v_lim[i], C.v_lim[i], np.where(vi < -C.v_lim[i], -C.v_lim[i], vi))
    vert_sat = (flags & (SAT_THRUST | SAT_VERTICAL)) != 0
    pushes_up = e[2] > 0.0
    at_max = uc < acc[2] + C.g
    integ = ~(vert_sat & (pushes_up == at_max))
    vi = v_int[2] + C.v_ki[2] * e[2] * dt
    vi = np.where(vi > C.v_lim[2], C.v_lim[2], np.where(vi < -C.v_lim[2], -C.v_lim[2], vi))
    v_int[2] = np.where(integ, vi, v_int[2])
    C.v_int, C.v_dot, C.v_prev = commit(C.v_int, v_int), commit(C.v_dot, v_dot), commit(C.v_prev, velf)
    C.started |= run
    yaw_sp = ref["yaw"]
    th, (cx, cy, cz), sat = attitude_loop_update(C.attitude, eul, rate, (phi_d, theta_d, yaw_sp), ref["yaw_rate"],
                                                 thrust, run, all_run)
    flags = flags | np.where(sat, SAT_TORQUE, 0)
    phi, theta, psi = eul
    err = np.empty((6,) + phi.shape)
    err[0:3] = pos - ref["pos"]
    err[3], err[4], err[5] = phi - phi_d, theta - theta_d, _wrap(psi - yaw_sp)
    return {"thrust": th, "torque": (cx, cy, cz), "euler_sp": (phi_d, theta_d, yaw_sp), "flags": flags,
            "error": err, "sigma": np.zeros_like(err)}


# ===================================================================================== attitude output
class AutopilotAttitudeArrays:
    """:class:`~quadfo_mav.controllers.autopilot_attitude.AutopilotAttitude` for N flights: the outer
    controller's arrays (any kind of :data:`CONTROLLER_ARRAYS`), the autopilot's attitude loop, each flight's
    call count (the outer law runs on every ``every``-th call since its last reset) and the held outer output."""

    def __init__(self, ctrls: Sequence[AutopilotAttitude], n: int):
        everies = {c.outer_every for c in ctrls}
        if len(everies) != 1:
            raise ValueError("attitude-output flights of one batch must share the outer controller's period")
        self.every = everies.pop()
        make, self.outer_update = CONTROLLER_ARRAYS[type(ctrls[0].outer)]
        self.outer = make([c.outer for c in ctrls], n)
        self.inner = AttitudeLoopArrays([c.inner for c in ctrls], n)
        self.k = np.zeros(n, dtype=np.int64)
        self.held: dict | None = None

    def reset(self, idx: np.ndarray) -> None:
        self.outer.reset(idx)
        self.inner.reset(idx)
        self.k[idx] = 0


def _hold(held: dict | None, new: dict, due: np.ndarray, all_due: bool) -> dict:
    """The outer output where ``due``, the held one elsewhere."""
    if held is None or all_due:
        return new
    out = {}
    for key, v in new.items():
        if isinstance(v, tuple):
            out[key] = tuple(np.where(due, a, b) for a, b in zip(v, held[key]))
        else:
            out[key] = np.where(due, v, held[key])
    return out


def autopilot_attitude_update(C: AutopilotAttitudeArrays, meas, ref, run, all_run: bool) -> dict:
    """AutopilotAttitude.update for every flight: the outer law where its call is due (held elsewhere), then
    the autopilot's attitude loop on its attitude setpoint and thrust; the command's flags are the outer
    law's without its torque saturation, plus the attitude loop's."""
    due = run & (C.k % C.every == 0)
    if due.any():
        all_due = bool(due.all())
        C.held = _hold(C.held, C.outer_update(C.outer, meas, ref, due, all_due), due, all_due)
    C.k += run
    h = C.held
    th, torque, sat = attitude_loop_update(C.inner, meas[2], meas[3], h["euler_sp"], ref["yaw_rate"], h["thrust"],
                                           run, all_run)
    flags = (h["flags"] & ~SAT_TORQUE) | np.where(sat, SAT_TORQUE, 0)
    return {"thrust": th, "torque": torque, "euler_sp": h["euler_sp"], "flags": flags, "error": h["error"],
            "sigma": h["sigma"]}


CONTROLLER_ARRAYS: dict[type, tuple[type, Callable]] = {
    PTFSMC: (PTFSMCArrays, ptfsmc_update),
    PTTSMM: (PTTSMMArrays, pttsmm_update),
    CascadePID: (PIDArrays, pid_update),
    AutopilotAttitude: (AutopilotAttitudeArrays, autopilot_attitude_update),
}


# ==================================================================================== allocation, detector
class AllocationArrays:
    """quadfo_mav.model.allocate's constants for each flight's controller-side vehicle."""

    def __init__(self, vehicles: Sequence[VehicleParams]):
        self.b = _col([p.thrust_coeff_n_s2 for p in vehicles])
        self.l = _col([p.arm_length_m for p in vehicles])
        self.cd = _col([p.drag_torque_coeff_n_m_s2 for p in vehicles])
        self.lo = _col([p.rotor_speed_min_rad_s for p in vehicles])
        self.hi = _col([p.rotor_speed_max_rad_s for p in vehicles])
        self.f_lo = self.b * self.lo * self.lo
        self.f_hi = self.b * self.hi * self.hi


def allocate(A: AllocationArrays, thrust, torque) -> tuple[np.ndarray, np.ndarray]:
    """Rotor speed commands (4, N) and whether a rotor was clamped (N,): model.allocate per flight."""
    tx, ty, tz = torque
    yaw_split = tz * A.b / A.cd
    s13 = 0.5 * (thrust + yaw_split)
    s24 = 0.5 * (thrust - yaw_split)
    fx, fy = tx / A.l, ty / A.l
    f = np.stack([0.5 * (s13 + fx), 0.5 * (s24 + fy), 0.5 * (s13 - fx), 0.5 * (s24 - fy)])
    low, high = f < A.f_lo, f > A.f_hi
    with np.errstate(invalid="ignore"):
        w = np.where(low, A.lo, np.where(high, A.hi, np.sqrt(f / A.b)))
    return w, (low | high).any(axis=0)


class LandArrays:
    """LandDetector per flight: config (shared), thrust limit and ground height per flight, and its state."""

    def __init__(self, cfg: LandDetectorConfig, masses, gravity, ground_z: np.ndarray):
        self.cfg = cfg
        self.thrust_max = cfg.max_thrust_weight_ratio * _col(masses) * _col(gravity)
        self.ground = ground_z
        n = ground_z.shape[0]
        self.landed = np.zeros(n, dtype=bool)
        self.since = np.full(n, np.nan)


def land_update(D: LandArrays, t: float, pos, vel, ref_z, ref_vz, thrust) -> np.ndarray:
    """LandDetector.update per flight: landed now? (N,) bool."""
    c = D.cfg
    ref_on = (ref_z - D.ground <= c.ref_max_height_m) & (ref_vz <= c.ref_max_climb_m_s)
    ok = ((pos[2] - D.ground <= c.max_height_m) & (np.abs(vel[2]) <= c.max_climb_rate_m_s)
          & (np.hypot(vel[0], vel[1]) <= c.max_horizontal_speed_m_s) & (thrust <= D.thrust_max))
    keep = D.landed & ref_on
    cand = ref_on & ~D.landed & ok
    since = np.where(cand, np.where(np.isnan(D.since), t, D.since), np.nan)
    since = np.where(keep, D.since, since)
    newly = cand & (t - since >= c.hold_s - 1e-9)
    D.since = since
    D.landed = keep | newly
    return D.landed


# ========================================================================================= the simulation
@dataclass
class FlightsResult:
    """What :func:`simulate_flights` returns; arrays have one entry per flight."""

    n: int
    t_s: np.ndarray | None
    """Recorded sample times (shared by all flights), or None without a record."""
    record: np.ndarray | None
    """(samples, columns, N): the ``columns`` of simulate()'s row (state, command, errors, σ, landed)."""
    columns: tuple[int, ...]
    recorded: np.ndarray
    """Rows of ``record`` that are valid per flight (a diverged flight keeps the samples before it)."""
    diverged_at_s: np.ndarray
    """NaN for a complete flight."""
    reason: list[str]
    landed_at_s: np.ndarray | None
    wall_s: float
    steps: int
    meta: dict = field(default_factory=dict)
    origin_nwu_m: np.ndarray | None = None
    """(N, 3) with a sensing regime: where each flight's estimate put its start, the origin its scenario was
    flown from (``scenario.relative_to``, as simulate() flies it); None without."""
    truth_offset_m: np.ndarray | None = None
    """(N, 3) with a sensing regime: each flight's mean position error over the pre-roll's last second
    (simulate()'s ``meta.truth_offset_at_start_m``)."""

    def series(self, i: int, scenario: Scenario, meta: Mapping[str, Any] | None = None,
               disturbance: bool = True) -> TimeSeries:
        """Flight ``i`` as the TimeSeries simulate() would return (``scenario``: that flight's); ``disturbance``
        False leaves its disturbance out (the metrics do not read it; 15 ms of an 80 s flight's ~75 ms)."""
        if self.record is None:
            raise ValueError("no record: call simulate_flights(..., record_every=k)")
        m = int(self.recorded[i])
        at = {c: j for j, c in enumerate(self.columns)}
        rec = self.record

        def cols(a: int, b: int | None = None, step: int = 1, dtype=float):
            want = [a] if b is None else list(range(a, b, step))
            if not all(c in at for c in want):
                return None
            v = rec[:m, [at[c] for c in want], i].astype(dtype, copy=False)  # a gather: already a copy
            return v[:, 0] if b is None else v

        def zeros3(v):
            return np.broadcast_to(0.0, (m, 3)) if v is None else v
        t = self.t_s[:m]
        info = dict(self.meta)
        info["diverged_at_s"] = None if math.isnan(self.diverged_at_s[i]) else float(self.diverged_at_s[i])
        info["diverged_reason"] = self.reason[i]
        if self.landed_at_s is not None:
            info["landed_at_s"] = None if math.isnan(self.landed_at_s[i]) else float(self.landed_at_s[i])
        state = {"pos_nwu_m": cols(6, 11, 2), "vel_nwu_m_s": cols(7, 12, 2), "euler_rad": cols(0, 5, 2),
                 "euler_rate_rad_s": cols(1, 6, 2)}
        truth = {}
        if self.origin_nwu_m is not None:  # the state is the estimate, the plant state the truth (as simulate())
            scenario = scenario.relative_to(tuple(self.origin_nwu_m[i].tolist()))
            off = self.truth_offset_m[i]
            truth = {"true_pos_nwu_m": None if state["pos_nwu_m"] is None else state["pos_nwu_m"] + off,
                     "true_vel_nwu_m_s": state["vel_nwu_m_s"],
                     "true_euler_rad": state["euler_rad"]}
            for k, (a, b) in zip(state, (_ERR_POS, _ERR_VEL, _ERR_EUL, _ERR_RATE)):
                err = cols(a, b)
                state[k] = None if state[k] is None or err is None else state[k] + err
            if state["euler_rad"] is not None:
                state["euler_rad"][:, 2] = (state["euler_rad"][:, 2] + np.pi) % (2 * np.pi) - np.pi
            info["truth_offset_at_start_m"] = [float(v) for v in off]
        info.update(meta or {})
        ref = scenario.reference_arrays(t)
        return TimeSeries(
            t_s=t, pos_nwu_m=state["pos_nwu_m"], vel_nwu_m_s=zeros3(state["vel_nwu_m_s"]),
            euler_rad=state["euler_rad"], euler_rate_rad_s=zeros3(state["euler_rate_rad_s"]), **truth,
            ref_pos_nwu_m=ref["pos"], ref_vel_nwu_m_s=ref["vel"],
            ref_acc_nwu_m_s2=ref["acc"], ref_yaw_rad=ref["yaw"], euler_sp_rad=cols(16, 19), thrust_n=cols(19),
            torque_flu_nm=cols(20, 23), saturation=cols(23, dtype=np.int64), ctrl_error=cols(28, 34),
            sigma=cols(34, 40), rotor_speed_rad_s=cols(12, 16), rotor_cmd_rad_s=cols(24, 28),
            disturbance=scenario.disturbance_array(t) if disturbance else None,
            landed=None if self.landed_at_s is None else cols(40, dtype=np.int64), meta=info)


class _References:
    """The scenario's references per flight (flights differ by their start, which the first waypoint's
    segment starts from, and, flown relative to an estimated start, by their waypoints): the arrays of
    Scenario.reference_arrays, evaluated the same way."""

    def __init__(self, scenario: Scenario, starts: np.ndarray, origins: np.ndarray | None = None):
        """``starts`` (N, 3): each flight's scenario start; ``origins`` (N, 3): fly flight i's scenario
        ``relative_to(origins[i])`` (the waypoints keep their offsets from the start) instead."""
        self.sc = scenario
        n = starts.shape[0]
        wps = np.asarray(scenario.waypoint_pos_nwu_m, dtype=float).reshape(-1, 3)[:, :, None]  # (W, 3, 1)
        if origins is None:
            self.starts = starts.T.copy()  # (3, N)
        else:  # Scenario.relative_to without a yaw: origin + (waypoint - start), coordinate by coordinate
            self.starts = origins.T.copy()
            wps = self.starts[None] + (wps - starts.T[None])
        self.times = list(scenario.waypoint_times_s)
        W = len(self.times)
        self.prev = np.zeros((W, 3, n))
        self.delta = np.zeros((W, 3, n))
        self.prev_yaw = np.zeros(W)
        self.dyaw = np.zeros(W)
        for k in range(W):
            _, prev_yaw, _, yaw = scenario._segment(k)
            prev = self.starts if k == 0 else wps[k - 1]
            self.prev[k] = prev
            self.delta[k] = wps[k] - prev
            self.prev_yaw[k], self.dyaw[k] = prev_yaw, yaw - prev_yaw
        self._cache_k = None
        self._cache = None

    def at(self, t: float) -> dict:
        sc = self.sc
        n = self.starts.shape[1]
        k = bisect.bisect_right(self.times, t) - 1 if self.times else -1
        if k < 0:
            z3, z = np.zeros((3, n)), np.zeros(n)
            return {"pos": self.starts, "vel": z3, "acc": z3, "yaw": np.full(n, sc.start_yaw_rad), "yaw_rate": z,
                    "yaw_acc": z}
        if sc.transition == "min_jerk":
            T = sc.transition_s
            s, ds, dds = _min_jerk(min((t - self.times[k]) / T, 1.0))
            ds, dds = ds / T, dds / (T * T)
        else:
            if self._cache_k == k:
                return self._cache
            s, ds, dds = 1.0, 0.0, 0.0
        d = self.delta[k]
        dy = self.dyaw[k]
        out = {"pos": self.prev[k] + s * d, "vel": ds * d, "acc": dds * d,
               "yaw": np.full(n, self.prev_yaw[k] + dy * s), "yaw_rate": np.full(n, dy * ds),
               "yaw_acc": np.full(n, dy * dds)}
        if sc.transition != "min_jerk":
            self._cache_k, self._cache = k, out
        return out


class _Noise:
    """Each flight's seeded white noise, drawn as simulate() draws it (same stream, in blocks)."""

    def __init__(self, seeds: Sequence[int], scale: np.ndarray):
        self.BLOCK = max(16, min(1024, (1 << 20) // max(1, len(seeds))))  # ≤ 8 MB of drawn noise at a time
        self.rngs = [np.random.default_rng(int(s)) for s in seeds]
        self.scale = scale  # (N, 12)
        self.noisy = bool(np.any(scale > 0.0))
        self.buf = None
        self.j = self.BLOCK

    def next(self) -> np.ndarray:
        """(12, N): the next tick's noise."""
        if self.j == self.BLOCK:
            self.buf = np.stack([r.standard_normal((self.BLOCK, 12)) * s for r, s in zip(self.rngs, self.scale)],
                                axis=2)  # (BLOCK, 12, N)
            self.j = 0
        w = self.buf[self.j]
        self.j += 1
        return w


def _sensing_start(sensors, seeds: Sequence[int], plants: Sequence[VehicleParams], X: np.ndarray, dt_s: float,
                   preroll_s: float):
    """(regime, plant steps per regime step, origins (N, 3), truth offsets (N, 3)) of a sensing regime, after
    simulate()'s pre-roll on the vehicles at rest ``X``; (None, 0, None, None) without one."""
    if sensors is None or sensors.profile == "perfect":
        return None, 0, None, None
    gravity = {p.gravity_m_s2 for p in plants}
    if len(gravity) != 1:
        raise ValueError("flights of one sensing batch must share the gravity (the estimator takes one)")
    regime = regime_init(sensors, seeds, gravity.pop())
    every = int(round(regime.period_us * 1e-6 / dt_s))
    if every < 1 or abs(every * dt_s - regime.period_us * 1e-6) > 1e-9:
        raise ValueError(f"estimator period {regime.period_us * 1e-6:g} s must be a whole multiple of the plant "
                         f"step {dt_s!r} s")
    offset = preroll(regime, X, preroll_s)
    e0 = regime.err[0:3]
    origins = np.stack([X[6] + e0[0], X[8] + e0[1], X[10] + e0[2]], axis=1)
    return regime, every, origins, offset


def _group_key(c) -> tuple:
    if isinstance(c, AutopilotAttitude):
        return ("attitude", c.outer_every, c.inner.dt_s) + _group_key(c.outer)
    if isinstance(c, PTFSMC):
        return ("ptfsmc", c.fractional_method, repr(c.fractional_options), c.gains["position"]["alpha"],
                c.gains["attitude"]["alpha"], c.dt_s)
    if isinstance(c, PTTSMM):
        return ("pttsmm", c.dt_s, c._filter._sub)
    if isinstance(c, CascadePID):
        return ("pid", c.dt_s)
    raise TypeError(f"no batched form of controller {type(c).__name__}")


def _merge(parts: list, n: int, wall: float) -> FlightsResult:
    """One FlightsResult (flights in the caller's order) from the results of flight subsets ``(indices, r)``."""
    r0 = parts[0][1]
    rec = None if r0.record is None else np.empty(r0.record.shape[:2] + (n,))
    recorded = np.zeros(n, dtype=np.int64)
    div = np.full(n, np.nan)
    landed = None if r0.landed_at_s is None else np.full(n, np.nan)
    reason = [""] * n
    t_s = r0.t_s
    sensed = r0.origin_nwu_m is not None
    origin, offset = (np.empty((n, 3)), np.empty((n, 3))) if sensed else (None, None)
    for idx, r in parts:
        if sensed:
            origin[idx], offset[idx] = r.origin_nwu_m, r.truth_offset_m
        if rec is not None:
            m = r.record.shape[0]
            rec[:m, :, idx] = r.record
            if r.t_s is not None and len(r.t_s) > len(t_s):
                t_s = r.t_s
        recorded[idx] = r.recorded
        div[idx] = r.diverged_at_s
        if landed is not None:
            landed[idx] = r.landed_at_s
        for j, i in enumerate(idx):
            reason[i] = r.reason[j]
    return FlightsResult(n=n, t_s=t_s, record=rec, columns=r0.columns, recorded=recorded, diverged_at_s=div,
                         reason=reason, landed_at_s=landed, wall_s=wall, steps=r0.steps, meta=r0.meta,
                         origin_nwu_m=origin, truth_offset_m=offset)


def per_flight_inputs(scenario: Scenario, N: int, disturbance_scale, starts_nwu_m, sensor_noise):
    """``simulate_flights``' per-flight arguments with their defaults: (the scenario at disturbance scale 1, each
    flight's disturbance scale (N,), start (N, 3) and 1-σ sensor noise (N, 4): pos, vel, euler, euler rate)."""
    base = scenario.replace(disturbance_scale=1.0)
    dscale = scenario.disturbance_scale * (np.ones(N) if disturbance_scale is None else _col(disturbance_scale))
    if starts_nwu_m is None:
        starts = np.tile(np.asarray(scenario.start_pos_nwu_m, dtype=float), (N, 1))
    else:
        starts = np.asarray(starts_nwu_m, dtype=float).reshape(N, 3)
    sn = scenario.sensor_noise
    noise4 = (np.tile([sn["pos_m"], sn["vel_m_s"], sn["euler_rad"], sn["euler_rate_rad_s"]], (N, 1))
              if sensor_noise is None else np.asarray(sensor_noise, dtype=float).reshape(N, 4))
    return base, dscale, starts, noise4


def simulate_flights(controllers: Sequence[Any], plants: Sequence[VehicleParams], scenario: Scenario, *,
                     models: Sequence[VehicleParams] | None = None, starts_nwu_m: np.ndarray | None = None,
                     disturbance_scale: np.ndarray | None = None, noise_seed: Sequence[int] | None = None,
                     sensor_noise: np.ndarray | None = None, dt_s: float = 1e-3, control_dt_s: float | None = None,
                     duration_s: float | None = None, land_detector: LandDetectorConfig | None = None,
                     escape_m: float = 1e3, record_every: int | None = None,
                     record_columns: Sequence[int] | None = None,
                     sensing: Callable[[float, np.ndarray], tuple] | None = None,
                     sensors=None, sensing_preroll_s: float = PREROLL_S,
                     meta: Mapping[str, Any] | None = None) -> FlightsResult:
    """Fly N flights together; flight i is ``simulate(controllers[i], Plant(plants[i]), scenario_i, ...)``.

    - ``controllers``: N scalar controllers (the same object may repeat) whose gains and design the flights
      use: PTFSMC, PTTSMM or CascadePID, all of one kind, built for ``control_dt_s``. Per-flight gains =
      per-flight controllers (e.g. ``build_controller(name, model, dt, gains_i)``). Flights are flown in one
      batch per design (kind; for PTFSMC the fractional method, options and α; the step), results merged in
      the caller's order: gains other than α cost nothing, each distinct α is a batch of its own.
    - ``plants``: the N true vehicles; ``models`` the controllers' idea of them (allocation, land detector
      thrust; default: each controller's ``vehicle``).
    - ``starts_nwu_m`` (N, 3): each flight's start (default the scenario's), as ``scenario.replace(start_pos_nwu_m)``.
    - ``disturbance_scale`` (N,): factor on the scenario's disturbance (``scenario.disturbance_scale`` × it).
    - ``noise_seed`` (N,) and ``sensor_noise`` (N, 4): each flight's seed and 1-σ noise (pos, vel, euler,
      euler rate); defaults: seed 0 and the scenario's ``sensor_noise``.
    - ``record_every``: record every k-th sample (and the last) as simulate() does; None: no record (then
      the result carries only the outcome per flight). ``record_columns``: which of simulate()'s 41 row
      columns to keep (default all; :data:`METRIC_COLUMNS` is what compute_metrics needs, half the memory).
    - ``sensing(t_s, X) -> (pos, vel, euler, euler_rate, residual)``: what the controllers and the land detector
      see at each control tick, from the true state ``X`` (16, N); arrays (3, N) ×4 and (N,), NWU/FLU as
      :class:`~quadfo_mav.state.VehicleState`. Default: the truth plus each flight's seeded white noise. The
      seam for a sensor model and estimator (a function with a leading flight axis wraps with ``.T``).
    - ``sensors``: a :class:`~quadfo_mav.sensing.SensorConfig` whose profile is ``mocap`` or ``gps`` (one profile
      per call): the controllers and land detectors see that regime's estimate, each flight's noise from its own
      ``noise_seed``, as ``simulate(..., sensors=sensors, seed=noise_seed[i], sensing_preroll_s=...)`` flies it
      (pre-roll at rest, the scenario flown relative to the estimated start, :mod:`.sensing`); the record gets
      :data:`SENSED_COLUMNS` and the result ``origin_nwu_m`` and ``truth_offset_m``, so that ``series(i)`` is
      simulate()'s, estimate as the state and ``true_*`` beside it.
    """
    wall0 = time.perf_counter()
    n_flights = len(controllers)
    if sensing is not None and sensors is not None and sensors.profile != "perfect":
        raise ValueError("give a sensing function or a sensing profile (sensors), not both")
    if len(plants) != n_flights:
        raise ValueError(f"{len(plants)} plants for {n_flights} controllers")
    keys = [_group_key(c) for c in controllers]
    if len(set(keys)) > 1:  # one batch per controller design (kind, fractional design, step), merged back
        per_flight = dict(models=models, starts_nwu_m=starts_nwu_m, disturbance_scale=disturbance_scale,
                          noise_seed=noise_seed, sensor_noise=sensor_noise)
        common = dict(dt_s=dt_s, control_dt_s=control_dt_s, duration_s=duration_s, land_detector=land_detector,
                      escape_m=escape_m, record_every=record_every, record_columns=record_columns, meta=meta,
                      sensors=sensors, sensing_preroll_s=sensing_preroll_s)
        if sensing is not None:
            raise ValueError("a sensing function needs one controller design per call (it sees all N flights)")
        parts = []
        for key in dict.fromkeys(keys):
            idx = [i for i, k in enumerate(keys) if k == key]
            sub = {k: (None if v is None else [v[i] for i in idx] if isinstance(v, (list, tuple))
                       else np.asarray(v)[idx]) for k, v in per_flight.items()}
            parts.append((idx, simulate_flights([controllers[i] for i in idx], [plants[i] for i in idx], scenario,
                                                **sub, **common)))
        return _merge(parts, n_flights, time.perf_counter() - wall0)
    ctl_type = type(controllers[0])
    make_arrays, update = CONTROLLER_ARRAYS[ctl_type]
    duration = scenario.duration_s if duration_s is None else duration_s
    n, every = check_steps(dt_s, control_dt_s, duration)
    N = n_flights
    models = [c.vehicle for c in controllers] if models is None else list(models)
    base, dscale, starts, noise4 = per_flight_inputs(scenario, N, disturbance_scale, starts_nwu_m, sensor_noise)
    seeds = [0] * N if noise_seed is None else [int(s) for s in noise_seed]
    noise = _Noise(seeds, np.repeat(noise4, 3, axis=1))

    P = PlantArrays(plants, dt_s)
    C = make_arrays(controllers, N)
    A = AllocationArrays(models)
    X = np.zeros((16, N))
    X[4] = scenario.start_yaw_rad
    X[6], X[8], X[10] = starts[:, 0], starts[:, 1], np.maximum(starts[:, 2], 0.0)
    X[12:16] = P.lo
    regime, sense_every, origins, truth_offset = _sensing_start(sensors, seeds, plants, X, dt_s, sensing_preroll_s)
    R = _References(scenario, starts, origins)
    D = None if land_detector is None else LandArrays(land_detector, [m.mass_kg for m in models],
                                                      [m.gravity_m_s2 for m in models],
                                                      X[10].copy() if origins is None else origins[:, 2].copy())
    landed_at = np.full(N, np.nan)
    last_thrust = np.full(N, np.inf)
    idle = np.tile(P.lo, (4, 1))
    omega = idle.copy()
    ctrl_row = np.zeros((24, N))  # columns 16..40 of simulate()'s row
    alive = np.ones(N, dtype=bool)
    diverged_at = np.full(N, np.nan)
    diverged_i = np.full(N, n, dtype=np.int64)
    reason = [""] * N

    rec = rec_idx = None
    if record_every is not None:
        if isinstance(record_every, bool) or not isinstance(record_every, int) or record_every < 1:
            raise ValueError(f"record_every = {record_every!r} must be a whole number >= 1")
        rec_idx = np.arange(0, n, record_every)
        if rec_idx[-1] != n - 1:
            rec_idx = np.append(rec_idx, n - 1)
        ncol = _NCOL + (len(SENSED_COLUMNS) if regime is not None else 0)
        columns = tuple(range(ncol)) if record_columns is None else tuple(int(c) for c in record_columns)
        if any(not 0 <= c < ncol for c in columns):
            raise ValueError(f"record_columns {columns!r}: columns must lie in 0..{ncol - 1}")
        rec = np.empty((rec_idx.shape[0], len(columns), N))
        full = np.empty((ncol, N))
        keep = np.asarray(columns, dtype=np.intp)
        every_column = columns == tuple(range(ncol))
    else:
        columns = ()
    nrec = 0

    # --------------------------------------------------------------------------- the step, as stages
    if sensing is not None:  # the caller's sensor and estimator
        def sense(t: float) -> tuple:
            return sensing(t, X)
    else:
        def sense(t: float) -> tuple:
            """(pos, vel, euler, rate (3, N) each, residual (N,)): true state (plus the regime's estimate error)
            plus each flight's noise."""
            pos, vel, eul, rate = X[6:12:2], X[7:12:2], X[0:6:2], X[1:6:2]
            if regime is not None:
                e = regime.err
                pos, vel, eul, rate = pos + e[0:3], vel + e[3:6], eul + e[6:9], rate + e[9:12]
            if noise.noisy:
                w = noise.next()
                pos, vel, eul, rate = pos + w[0:3], vel + w[3:6], eul + w[6:9], rate + w[9:12]
            return pos, vel, eul, rate, X[12] - X[13] + X[14] - X[15]

    def control_tick(t: float) -> None:
        nonlocal omega, last_thrust
        meas = sense(t)
        ref = R.at(t)
        if D is not None:
            was = D.landed.copy()
            now = land_update(D, t, meas[0], meas[1], ref["pos"][2], ref["vel"][2], last_thrust)
            newly = now & ~was
            if newly.any():
                idx = np.flatnonzero(newly)
                C.reset(idx)  # forget what was integrated against the ground
                landed_at[idx] = np.where(np.isnan(landed_at[idx]), t, landed_at[idx])
            run = ~now
        else:
            run = np.ones(N, dtype=bool)
        all_run = bool(run.all())
        row = ctrl_row
        if not all_run and not run.any():  # all landed: no controller to step (their state is frozen)
            row[0:3] = meas[2]
            row[3:24] = 0.0
            row[8:12] = idle
            row[12:15] = meas[0] - ref["pos"]
            last_thrust = np.zeros(N)
            omega = idle
        else:
            out = update(C, meas, ref, run, all_run)
            w, clamped = allocate(A, out["thrust"], out["torque"])
            flags = out["flags"] | np.where(clamped, SAT_ROTOR, 0)
            row[0:3] = out["euler_sp"]
            row[3] = out["thrust"]
            row[4:7] = out["torque"]
            row[7] = flags
            row[8:12] = w
            row[12:18] = out["error"]
            row[18:24] = out["sigma"]
            last_thrust = out["thrust"]
            omega = w
            if not all_run:  # the landed: rotors idle, no command, the attitude asked is the vehicle's own
                ld = ~run
                row[0:3] = np.where(ld, meas[2], row[0:3])
                row[3:8] = np.where(ld, 0.0, row[3:8])
                row[8:12] = np.where(ld, idle, row[8:12])
                row[12:15] = np.where(ld, meas[0] - ref["pos"], row[12:15])
                row[15:24] = np.where(ld, 0.0, row[15:24])
                last_thrust = np.where(ld, 0.0, last_thrust)
                omega = np.where(ld, idle, w)
        if D is not None:
            landed_row[:] = ~run

    landed_row = np.zeros(N, dtype=bool)

    def diverge(mask: np.ndarray, i: int, why: str) -> None:
        idx = np.flatnonzero(mask & alive)
        alive[idx] = False
        diverged_at[idx] = i * dt_s
        diverged_i[idx] = i
        for j in idx.tolist():
            reason[j] = why

    dist = None
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"), threadpool_limits(1, user_api="blas"):
        for b0 in range(0, n, 8192):
            b1 = min(n, b0 + 8192)
            t_block = (np.arange(b0, b1) * dt_s).tolist()
            dist = base.disturbance_array(np.arange(b0, b1) * dt_s)  # (block, 6) of the unscaled profile
            for i, ti, di in zip(range(b0, b1), t_block, dist):
                if regime is not None and i % sense_every == 0:
                    regime_step(regime, X)
                if i % every == 0:
                    control_tick(ti)
                    bad = ~np.isfinite(omega).all(axis=0)
                    if bad.any():
                        diverge(bad, i, "ValueError: rotor speed command is not finite")
                if i % 100 == 0:
                    sx = X.sum(axis=0)
                    esc = ~(np.isfinite(sx) & (X[6] > -escape_m) & (X[6] < escape_m) & (X[8] > -escape_m)
                            & (X[8] < escape_m) & (X[10] < escape_m))
                    if esc.any():
                        diverge(esc, i, "state not finite or vehicle escaped")
                    if not alive.any():
                        break
                if rec is not None and (record_every == 1 or i % record_every == 0 or i == n - 1):
                    row = rec[nrec] if every_column else full
                    row[:16] = X
                    row[16:40] = ctrl_row
                    row[40] = landed_row
                    if regime is not None:
                        row[_NCOL:] = regime.err
                    if not every_column:
                        np.take(full, keep, axis=0, out=rec[nrec])
                    nrec += 1
                if i + 1 < n:
                    X = plant_step(P, X, omega, dscale * di[:, None])
            if not alive.any():
                break
    recorded = np.full(N, nrec, dtype=np.int64)
    if rec is not None:
        recorded = np.minimum(recorded, np.searchsorted(rec_idx, diverged_i, side="left"))
    info = {"dt_s": dt_s, "control_dt_s": dt_s * every, "duration_s": duration, "scenario": scenario.name,
            "step_times_s": [s for s in scenario.step_times_s if s < duration]}
    if D is not None:
        info["land_detector"] = land_detector.as_config()
    if record_every is not None and record_every > 1:
        info["recorded_every"] = record_every
    if regime is not None:
        info.update(sensors=sensors.profile, truth_reference="simulation (plant state)",
                    sensing_preroll_s=sensing_preroll_s)
    info.update(meta or {})
    return FlightsResult(n=N, t_s=None if rec is None else rec_idx[:nrec] * dt_s, record=rec, columns=columns,
                         recorded=recorded,
                         diverged_at_s=diverged_at, reason=reason,
                         landed_at_s=None if D is None else landed_at, wall_s=time.perf_counter() - wall0,
                         steps=n - 1, meta=info, origin_nwu_m=origins, truth_offset_m=truth_offset)
