"""The batched simulator compiled with numba (the optional ``fast`` extra): :func:`simulate_flights_jit`.

Same call and same result as :func:`quadfo_mav.vector.engine.simulate_flights` (the NumPy path, the default
and the tested reference of this one), flight for flight. The per-flight constants are the NumPy engine's own
(its array classes, built from the scalar objects), laid out as parameter rows for the compiled stages of
:mod:`.jit_stages`; :func:`fly_block` composes one step of every flight, in the NumPy pipeline's order, over a
block of samples (references, disturbances and noise are prepared per block in Python, as the NumPy engine
does). Python runs once per block of 8192 samples, so the cost is the arithmetic of one flight at a time.

Unlike the NumPy engine, the PTFSMC operator bank takes each flight's own fractional orders (α of the
position and attitude loops): flights of any α share a batch (a CMA-ES generation of G gain sets × S samples
is one call). Flights whose bank layout the compiled bank cannot round as the reference does
(:func:`bank_compiles`: some α pairs) are handed to the NumPy engine within the same call. Supported: PTFSMC
with ``sumexp`` operators, PTTSMM, the cascade PID (its attitude loop as the NumPy engine's
``attitude_loop_update``, inside the compiled PID stage), torque output, perfect sensing with seeded white noise.
Not compiled, refused with the reason (the NumPy engine flies them; ``--accel auto`` picks it and says why):
attitude output (``AutopilotAttitude``), the mocap and gps sensing regimes (``sensors``), a ``sensing`` function.
:func:`unsupported_reason` says why a call cannot be compiled.

The compiled functions are cached on disk by numba (``cache=True``: ``__pycache__`` beside the module, or
``NUMBA_CACHE_DIR``), so only the first run on a machine pays the compilation (:func:`warm_up` times it).
"""
from __future__ import annotations

import math
import time
import warnings
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from numba import njit
from threadpoolctl import threadpool_limits

from ..controllers.autopilot_attitude import AutopilotAttitude
from ..controllers.pid import CascadePID
from ..controllers.ptfsmc import ERROR_LIMIT, PTFSMC
from ..controllers.pttsmm import PTTSMM
from ..land_detector import LandDetectorConfig
from ..model import VehicleParams
from ..scenario import Scenario, _min_jerk
from ..simulate import _NCOL, check_steps
from ..state import SAT_ROTOR
from . import jit_stages as J
from .engine import (AllocationArrays, FilterArrays, FlightsResult, PIDArrays, PlantArrays, PTTSMMArrays,
                     ThrustVectorArrays, TorqueLimitArrays, _col, _merge, _References, per_flight_inputs,
                     simulate_flights)

__all__ = ["simulate_flights_jit", "unsupported_reason", "warm_up", "check_bank_rounding"]

assert ERROR_LIMIT == 1e3  # the value compiled into jit_stages (L)

_KIND = {PTFSMC: 0, PTTSMM: 1, CascadePID: 2}
_BLOCK = 8192
_REASONS = ("", "ValueError: rotor speed command is not finite", "state not finite or vehicle escaped")


# ============================================================================================ the step
@njit(**J._JIT)
def fly_block(i0, i1, n, every, record_every, kind, sub, h, dt_s, escape_m,
              X, P, A, G, Fs, Z, dscale, dist, ref_k, ref_s, starts, prev, delta, prev_yaw, dyaw, start_yaw,
              noise, noisy, tick0,
              tmpl, W, nzr, nnz, pick, npick, gcol, PQT, decay, kb, ngb, put, gstart, grun, S, st,
              blas, Wf, PQf, decf, dims, putf, SB,
              has_land, ld_cfg, ld_tmax, ld_ground, D, landed_at,
              omega, last_thrust, ctrl, landed_row, alive, div_i, reason, rec, rec_cols, record):
    """Advance every live flight from sample i0 to i1 (exclusive); one step of one flight, in order:

        at a control tick:  sense → land detector → controller → idle the landed → allocate (rotors held)
        every 100 samples:  divergence check
        every sample:       record (optional)
        every plant step:   plant (rotor lag, RK4, ground contact)
    """
    N = X.shape[0]
    meas = np.empty(13)
    ref = np.empty(12)
    d = np.empty(6)
    full = np.empty(41)
    Xn = np.empty(16)
    work = np.empty((6, 12))
    H = np.empty((4, S.shape[1]))
    tmp = np.empty(48)
    for j in range(N):
        if not alive[j]:
            continue
        x = X[j]
        row = ctrl[j]
        w = omega[j]
        t_ = tmpl[j]
        for i in range(i0, i1):
            t = i * dt_s
            if i % every == 0:
                m = i // every - tick0
                # ---- sense: the true state plus the flight's own noise
                meas[0], meas[1], meas[2] = x[6], x[8], x[10]
                meas[3], meas[4], meas[5] = x[7], x[9], x[11]
                meas[6], meas[7], meas[8] = x[0], x[2], x[4]
                meas[9], meas[10], meas[11] = x[1], x[3], x[5]
                if noisy:
                    for q in range(12):
                        meas[q] = meas[q] + noise[m, j, q]
                meas[12] = x[12] - x[13] + x[14] - x[15]
                # ---- reference of this tick (flights differ by their start)
                k = ref_k[m]
                if k < 0:
                    for q in range(3):
                        ref[q], ref[3 + q], ref[6 + q] = starts[j, q], 0.0, 0.0
                    ref[9], ref[10], ref[11] = start_yaw, 0.0, 0.0
                else:
                    s, ds, dds = ref_s[m, 0], ref_s[m, 1], ref_s[m, 2]
                    for q in range(3):
                        dq = delta[k, j, q]
                        ref[q], ref[3 + q], ref[6 + q] = prev[k, j, q] + s * dq, ds * dq, dds * dq
                    dy = dyaw[k]
                    ref[9], ref[10], ref[11] = prev_yaw[k] + dy * s, dy * ds, dy * dds
                # ---- land detector
                run = True
                if has_land:
                    was = D[j, 0] != 0.0
                    now = J.land_update(ld_cfg, ld_tmax[j], ld_ground[j], D[j], t, meas[2], meas[3], meas[4],
                                        meas[5], ref[2], ref[5], last_thrust[j])
                    if now and not was:  # forget what was integrated against the ground
                        Fs[j, :] = 0.0
                        Z[j, :] = 0.0
                        if kind == 0:
                            S[j] = 0.0
                            SB[j] = 0.0
                            st[j, 0], st[j, 1] = 0, 0
                        if math.isnan(landed_at[j]):
                            landed_at[j] = t
                    run = not now
                    landed_row[j] = now
                # ---- controller, or idle rotors for the landed
                if run:
                    if kind == 0:
                        J.ptfsmc_update(G[j], sub, Fs[j], W[t_], nzr[t_], nnz[t_], pick[t_], npick[t_], gcol[t_],
                                        PQT[t_], decay[t_], kb[t_], ngb[t_], put[t_], gstart[t_], grun[t_], S[j], st[j], H,
                                        tmp, meas, ref, row, blas[t_], Wf[t_], PQf[t_], decf[t_], dims[t_], putf[t_],
                                        SB[j])
                    elif kind == 1:
                        J.pttsmm_update(G[j], sub, Fs[j], meas, ref, row)
                    else:
                        J.pid_update(G[j], Z[j], meas, ref, row)
                    clamped = J.allocate(A[j], row[3], row[4], row[5], row[6], w)
                    if clamped:
                        row[7] = float(int(row[7]) | SAT_ROTOR)
                    for q in range(4):
                        row[8 + q] = w[q]
                    last_thrust[j] = row[3]
                else:
                    row[0], row[1], row[2] = meas[6], meas[7], meas[8]
                    for q in range(3, 24):
                        row[q] = 0.0
                    for q in range(4):
                        w[q] = P[j, J.P_LO]
                        row[8 + q] = w[q]
                    for q in range(3):
                        row[12 + q] = meas[q] - ref[q]
                    last_thrust[j] = 0.0
                if not (np.isfinite(w[0]) and np.isfinite(w[1]) and np.isfinite(w[2]) and np.isfinite(w[3])):
                    alive[j], div_i[j], reason[j] = False, i, 1
                    break
            # ---- divergence check
            if i % 100 == 0:
                sx = 0.0
                for q in range(16):
                    sx += x[q]
                if not (np.isfinite(sx) and x[6] > -escape_m and x[6] < escape_m and x[8] > -escape_m
                        and x[8] < escape_m and x[10] < escape_m):
                    alive[j], div_i[j], reason[j] = False, i, 2
                    break
            # ---- record
            if record and (record_every == 1 or i % record_every == 0 or i == n - 1):
                r = i // record_every if i % record_every == 0 else rec.shape[0] - 1
                for q in range(16):
                    full[q] = x[q]
                for q in range(24):
                    full[16 + q] = row[q]
                full[40] = 1.0 if landed_row[j] else 0.0
                for q in range(rec_cols.shape[0]):
                    rec[r, q, j] = full[rec_cols[q]]
            # ---- plant
            if i + 1 < n:
                for q in range(6):
                    d[q] = dscale[j] * dist[i - i0, q]
                J.plant_step(P[j], h, x, w, d, Xn, work)
                for q in range(16):
                    x[q] = Xn[q]


# ============================================================================ the operator bank's layout
@njit(**J._JIT)
def _dot_rule(A, B):
    """A @ B with the summation order assumed of the BLAS kernel (jit_stages module docstring)."""
    M, K = A.shape
    out = np.empty((M, B.shape[1]))
    for i in range(M):
        for c in range(B.shape[1]):
            if i == M - 1 and M % 2 == 1 and K % 4 == 0:
                a = np.zeros(4)
                for q in range(K):
                    a[q % 4] = J.fma(A[i, q], B[q, c], a[q % 4])
                out[i, c] = (a[0] + a[1]) + (a[2] + a[3])
            else:
                acc = 0.0
                for q in range(K):
                    acc = J.fma(A[i, q], B[q, c], acc)
                out[i, c] = acc
    return out


_ROUNDING_OK: dict = {}
_BLAS_SHAPES = ((5, 103, 15), (5, 113, 15), (6, 101, 18), (87, 20, 15), (75, 12, 18))
"""Products of the BLAS bank form (history: groups × rows @ rows × columns; update: exponentials × slots @
slots × columns) for layouts of 5 and 6 groups."""


@njit(**J._JIT)
def _numba_dot(a, b):
    return np.dot(a, b)


def check_bank_rounding(shapes=((2, 87, 12), (75, 8, 12), (4, 90, 12), (73, 16, 12)), trials: int = 3) -> bool:
    """Whether this machine's BLAS (numpy's, one thread) rounds the operator bank's products as the compiled
    bank does: as the FMA chains, and as numba's own BLAS (the BLAS form); on False the compiled path still
    runs, equal to the NumPy path only to rounding."""
    from threadpoolctl import threadpool_limits

    key = tuple(shapes)
    if key not in _ROUNDING_OK:
        rng = np.random.default_rng(0)
        ok = True
        with threadpool_limits(1, user_api="blas"):
            for m, k, c in shapes:
                for _ in range(trials):
                    a, b = rng.standard_normal((m, k)), rng.standard_normal((k, c))
                    ok &= bool(np.array_equal(np.dot(a, b), _dot_rule(a, b)))
            for m, k, c in _BLAS_SHAPES:  # the BLAS form: numba's BLAS (scipy's) against numpy's
                for _ in range(trials):
                    a, b = rng.standard_normal((m, k)), rng.standard_normal((k, c))
                    ok &= bool(np.array_equal(np.dot(a, b), _numba_dot(a, b)))
        _ROUNDING_OK[key] = ok
        if not ok:
            warnings.warn("this machine's BLAS rounds the PTFSMC operator products unlike the compiled bank: "
                          "--accel numba results equal the NumPy path's only to rounding", RuntimeWarning)
    return _ROUNDING_OK[key]


def bank_compiles(t) -> bool:
    """Whether the compiled FMA chains reproduce ExpSum ``t``'s rounding: sumexp without Caputo starts, two slots
    per term and at most two terms per column (the four-slot chain of jit_stages.bank_commit), and an even number
    of operator groups (the history product's rows; an odd last row sums in another order, not reproduced). Odd
    counts happen where the kernels of I^α and D^(1−α) of one α differ in their last bits, which splits σ's
    columns (measured: α = (0.3531, 0.5855) at 2 ms gives 5 groups)."""
    if not hasattr(t, "_w_slot") or t._any_caputo:
        return False
    ng, kk = t._hist.shape[0], t._pq_slot[0].shape[1]
    return ng % 2 == 0 and ng <= 4 and kk == 4 * ng


def bank_form(t) -> str | None:
    """How the compiled path runs ExpSum ``t``: 'chain' (:func:`bank_compiles`: its own FMA chains, fastest),
    'blas' (any other sumexp bank without Caputo starts: the same two BLAS products as ExpSum, through numba's
    BLAS, which :func:`check_bank_rounding` checks rounds as numpy's), or None (no compiled form: the NumPy
    engine flies it)."""
    if bank_compiles(t):
        return "chain"
    if hasattr(t, "_w_slot") and not t._any_caputo:
        return "blas"
    return None


def _bank_layout(ctrls: Sequence[PTFSMC]) -> tuple:
    """Every distinct operator bank of the flights (one per pair of α), padded to common shapes, and each
    flight's index into them."""
    templates: dict = {}
    tmpl = np.empty(len(ctrls), dtype=np.int64)
    for i, c in enumerate(ctrls):
        key = (c.gains["position"]["alpha"], c.gains["attitude"]["alpha"])
        tmpl[i] = templates.setdefault(key, (len(templates), c._ops))[0]
    ops = [o for _, o in templates.values()]
    forms = [bank_form(t) for t in ops]
    if None in forms:
        raise ValueError("no compiled form of these PTFSMC operators (sumexp banks without Caputo starts)")
    chain = [t for t, f in zip(ops, forms) if f == "chain"] or ops[:0]
    if any(t.inputs != 18 or t.channels != 12 for t in ops):
        raise ValueError("PTFSMC operator banks of another layout than 18 inputs, 12 channels")
    C = chain[0]._s.shape[1] if chain else 1
    if any(t._s.shape[1] != C for t in chain):
        raise ValueError("PTFSMC operator banks of different layouts cannot share a compiled batch")
    T = len(ops)
    R = max((t._s.shape[0] for t in chain), default=1)
    K = max((t._u.shape[0] for t in chain), default=1)
    KK = max((t._pq_slot[0].shape[1] for t in chain), default=1)
    NG = max((t._hist.shape[0] for t in chain), default=1)
    # the BLAS form's arrays: each template's own matrices, flat (jit_stages.blas_history, blas_commit)
    blas = np.array([f == "blas" for f in forms], dtype=np.bool_)
    dims = np.zeros((T, 5), dtype=np.int64)
    for ti, t in enumerate(ops):
        dims[ti] = t._u.shape[0], t._pq_slot[0].shape[1], t._s.shape[0], t._s.shape[1], t._hist.shape[0]
    bt = [ti for ti in range(T) if blas[ti]]
    nw = max([int(dims[ti, 4] * dims[ti, 2]) for ti in bt], default=1)
    npq = max([int(dims[ti, 0] * dims[ti, 1]) for ti in bt], default=1)
    nkc = max([int(dims[ti, 0] * dims[ti, 3]) for ti in bt], default=1)
    nsb = max([int(dims[ti, 2] * dims[ti, 3]) for ti in bt], default=1)
    Wf, PQf = np.zeros((T, 2, nw)), np.zeros((T, 2, npq))
    decf = np.zeros((T, nkc))
    putf = np.zeros((T, 2, 18), dtype=np.int64)
    for ti in bt:
        t = ops[ti]
        for p in (0, 1):
            Wf[ti, p, :t._w_slot[p].size] = t._w_slot[p].ravel()
            PQf[ti, p, :t._pq_slot[p].size] = t._pq_slot[p].ravel()
            putf[ti, p] = t._put_slot[p]
        decf[ti, :t._decay.size] = t._decay.ravel()
    W = np.zeros((T, 2, NG, R))
    nzr = np.zeros((T, 2, NG, R), dtype=np.int64)
    nnz = np.zeros((T, 2, NG), dtype=np.int64)
    pick = np.zeros((T, 12, 2, 2), dtype=np.int64)
    npick = np.zeros((T, 12), dtype=np.int64)
    PQ = np.zeros((T, 2, K, KK))
    decay = np.zeros((T, C, K))
    kb = np.zeros(T, dtype=np.int64)
    ngb = np.zeros(T, dtype=np.int64)
    put = np.zeros((T, 2, 18, 2), dtype=np.int64)
    gcol = np.zeros((T, NG, 2), dtype=np.int64)  # group g's columns
    gstart = np.zeros((T, 18))
    grun = np.zeros((T, 18))
    for ti, t in enumerate(ops):
        _channel_picks(t, pick, npick, ti)
        if blas[ti]:
            continue
        r, k = t._s.shape[0], t._u.shape[0]
        ng, kk = t._hist.shape[0], t._pq_slot[0].shape[1]
        kb[ti], ngb[ti] = k, ng
        for p in (0, 1):
            W[ti, p, :ng, :r] = t._w_slot[p]
            PQ[ti, p, :k, :kk] = t._pq_slot[p]
            for g in range(ng):
                nz = np.flatnonzero(t._w_slot[p][g])
                nzr[ti, p, g, :nz.size] = nz
                nnz[ti, p, g] = nz.size
            rows, cols = np.unravel_index(np.asarray(t._put_slot[p]), t._s.shape)
            put[ti, p, :, 0], put[ti, p, :, 1] = rows, cols
        decay[ti, :, :k] = t._decay.T
        cm = C // ng
        for g in range(ng):
            gcol[ti, g] = g * cm, (g + 1) * cm
        if ng > 4:
            raise ValueError("no compiled form of more than 4 operator groups (scratch rows)")
    for ti, t in enumerate(ops):
        gstart[ti], grun[ti] = t._start, t._running
    PQT = np.ascontiguousarray(PQ.transpose(0, 1, 3, 2))
    return (tmpl, (W, nzr, nnz, pick, npick, gcol, PQT, decay, kb, ngb, put, gstart, grun),
            (blas, Wf, PQf, decf, dims, putf), (R, C, nsb))


def _channel_picks(t, pick, npick, ti: int) -> None:
    """Each channel's one or two (group, column) entries of ExpSum ``t``'s history matrix (its ``_mix``)."""
    ng, C = t._hist.shape[0], t._s.shape[1]
    cols_h = t._hist.shape[1]
    for c in range(12):
        ent = [(int(j) // cols_h, int(j) % cols_h) for j in np.flatnonzero(t._mix[c])]
        if not 1 <= len(ent) <= 2:
            raise ValueError("operator layout: a channel of more than two columns")
        npick[ti, c] = len(ent)
        for e, (g, at) in enumerate(ent):
            if not g * (C // ng) <= at < (g + 1) * (C // ng):
                raise ValueError("operator layout: a channel reads another group's column")
            pick[ti, c, e] = (g, at)


# ========================================================================================= gains rows
def _sliding_mode_rows(ctrls, n: int) -> tuple[np.ndarray, FilterArrays]:
    """The sliding-mode controllers' shared gains row (jit_stages.SM_*) per flight."""
    Gs = np.zeros((n, J.SM_SIZE))
    Gs[:, J.SM_LAM:J.SM_LAM + 11] = [c._lam for c in ctrls]
    Gs[:, J.SM_IB:J.SM_IB + 3] = [c._ib for c in ctrls]
    Gs[:, J.SM_ARM] = [c._arm for c in ctrls]
    Gs[:, J.SM_G] = [c._g for c in ctrls]
    tv = ThrustVectorArrays([c._tv_limits for c in ctrls], [c._m for c in ctrls])
    Gs[:, J.SM_TV:J.SM_TV + 5] = np.column_stack([tv.uc_min, tv.tan_tilt, tv.t_min, tv.t_max, tv.m])
    tl = TorqueLimitArrays([c.vehicle for c in ctrls])
    Gs[:, J.SM_TL:J.SM_TL + 4] = np.column_stack([tl.f_lo, tl.f_hi, tl.l, tl.yaw_k])
    f = FilterArrays([c._filter for c in ctrls], n)
    Gs[:, J.SM_F:J.SM_F + 5] = np.column_stack([f.h, f.w2, f.k2, f.vmax, f.amax])
    return Gs, f


def _ptfsmc_rows(ctrls, n):
    Gs, f = _sliding_mode_rows(ctrls, n)
    G = np.zeros((n, J.FS_SIZE))
    G[:, :J.SM_SIZE] = Gs
    for i, c in enumerate(ctrls):
        kp, ka = c._kp, c._ka
        for q, o in enumerate((J.FS_GAM, J.FS_KC, J.FS_P1, J.FS_P2, J.FS_KS, J.FS_S1, J.FS_S2)):
            G[i, o:o + 3] = kp[q]
            G[i, o + 3:o + 6] = ka[q]
        G[i, J.FS_H:J.FS_H + 6] = c.switching_gain
    return G, f.sub, 0


def _pttsmm_rows(ctrls, n):
    Gs, f = _sliding_mode_rows(ctrls, n)
    a = PTTSMMArrays(ctrls, n)
    G = np.zeros((n, J.TS_SIZE))
    G[:, :J.SM_SIZE] = Gs
    for o, law in ((J.TS_LP, a.lp), (J.TS_LA, a.la)):
        for q, name in enumerate(J.LAW_FIELDS):
            G[:, o + q] = law[name]
    G[:, J.TS_K:J.TS_K + 3] = a.kpos.T
    G[:, J.TS_K + 3:J.TS_K + 6] = a.katt.T
    return G, f.sub, 0


def _pid_rows(ctrls, n):
    a = PIDArrays(ctrls, n)
    r = a.attitude  # the attitude P + rate PID (engine.AttitudeLoopArrays, engine.attitude_loop_update)
    if not np.array_equal(r.dt, a.dt):
        raise ValueError("no compiled form of a cascade PID whose attitude loop runs at another step")
    G = np.zeros((n, J.PD_SIZE))
    G[:, J.PD_DT] = a.dt
    G[:, J.PD_P_POS:J.PD_P_POS + 3] = a.p_pos.T
    G[:, J.PD_VMAX_XY], G[:, J.PD_VMAX_UP], G[:, J.PD_VMAX_DN] = a.vmax_xy, a.vmax_up, a.vmax_dn
    for o, v in ((J.PD_V_KP, a.v_kp), (J.PD_V_KI, a.v_ki), (J.PD_V_KD, a.v_kd), (J.PD_V_LIM, a.v_lim),
                 (J.PD_P_ATT, r.p_att), (J.PD_RATE_MAX, r.rate_max), (J.PD_R_KP, r.r_kp), (J.PD_R_KI, r.r_ki),
                 (J.PD_R_KD, r.r_kd), (J.PD_R_LIM, r.r_lim), (J.PD_SCALE, r.scale)):
        G[:, o:o + 3] = v.T
    G[:, J.PD_V_KF], G[:, J.PD_G], G[:, J.PD_R_KF] = a.v_kf, a.g, r.r_kf
    G[:, J.PD_TV:J.PD_TV + 5] = np.column_stack([a.tv.uc_min, a.tv.tan_tilt, a.tv.t_min, a.tv.t_max, a.tv.m])
    G[:, J.PD_WEIGHT], G[:, J.PD_T_MAX], G[:, J.PD_T_MIN] = r.weight, r.t_max, r.t_min
    G[:, J.PD_TL:J.PD_TL + 4] = np.column_stack([r.tl.f_lo, r.tl.f_hi, r.tl.l, r.tl.yaw_k])
    return G, 1, 2


_ROWS: dict[type, Callable] = {PTFSMC: _ptfsmc_rows, PTTSMM: _pttsmm_rows, CascadePID: _pid_rows}


def _group_key(c) -> tuple:
    """Flights of one compiled batch: one kind, step and (PTFSMC) operator method and options; α may differ.
    PTFSMC flights whose bank has no compiled form (:func:`bank_form`) are keyed for the NumPy engine."""
    if isinstance(c, PTFSMC):
        if bank_form(c._ops) is None:
            return ("numpy",)
        return ("ptfsmc", c.fractional_method, repr(c.fractional_options), c.dt_s)
    if isinstance(c, PTTSMM):
        return ("pttsmm", c.dt_s, c._filter._sub)
    if isinstance(c, CascadePID):
        return ("pid", c.dt_s)
    raise TypeError(f"no compiled form of controller {type(c).__name__}")


def unsupported_reason(controllers: Sequence[Any], sensing=None, sensors=None) -> str | None:
    """Why :func:`simulate_flights_jit` cannot fly these flights (None: it can). Not compiled (the NumPy engine
    flies them): a caller's sensing function, the mocap and gps sensing regimes (``sensors``, engine's
    :mod:`.sensing`), attitude output (``AutopilotAttitude``, engine's ``attitude_loop_update``)."""
    if sensing is not None:
        return "a sensing function (the compiled path has perfect sensing with white noise)"
    profile = getattr(sensors, "profile", "perfect")
    if profile != "perfect":
        return f"sensing profile {profile!r} (the compiled path has perfect sensing with white noise)"
    for c in controllers:
        if isinstance(c, AutopilotAttitude):
            return "attitude output (the compiled path flies the controllers' own torque law)"
        if type(c) not in _KIND:
            return f"controller {type(c).__name__}"
        if isinstance(c, PTFSMC) and c.fractional_method != "sumexp":
            return f"PTFSMC with {c.fractional_method!r} operators (the compiled bank is sumexp's)"
    return None


# ========================================================================================= the simulation
def _reference_ticks(R: _References, times: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """(segment k per tick, (s, ds, dds) per tick): what _References.at evaluates, for the compiled step."""
    import bisect

    sc = R.sc
    k = np.empty(len(times), dtype=np.int64)
    s = np.zeros((len(times), 3))
    for m, t in enumerate(times):
        kk = bisect.bisect_right(R.times, t) - 1 if R.times else -1
        k[m] = kk
        if kk < 0:
            continue
        if sc.transition == "min_jerk":
            T = sc.transition_s
            a, b, c = _min_jerk(min((t - R.times[kk]) / T, 1.0))
            s[m] = a, b / T, c / (T * T)
        else:
            s[m] = 1.0, 0.0, 0.0
    return k, s


def simulate_flights_jit(controllers: Sequence[Any], plants: Sequence[VehicleParams], scenario: Scenario, *,
                         models: Sequence[VehicleParams] | None = None, starts_nwu_m: np.ndarray | None = None,
                         disturbance_scale: np.ndarray | None = None, noise_seed: Sequence[int] | None = None,
                         sensor_noise: np.ndarray | None = None, dt_s: float = 1e-3,
                         control_dt_s: float | None = None, duration_s: float | None = None,
                         land_detector: LandDetectorConfig | None = None, escape_m: float = 1e3,
                         record_every: int | None = None, record_columns: Sequence[int] | None = None,
                         sensing: Callable | None = None, sensors=None, sensing_preroll_s: float | None = None,
                         meta: Mapping[str, Any] | None = None) -> FlightsResult:
    """:func:`quadfo_mav.vector.engine.simulate_flights`, compiled (see there for every argument); ``sensors``
    only perfect (:func:`unsupported_reason`), ``sensing_preroll_s`` then unused."""
    wall0 = time.perf_counter()
    why = unsupported_reason(controllers, sensing, sensors)
    if why:
        raise ValueError(f"no compiled form of {why}: use the NumPy engine")
    n_flights = len(controllers)
    if len(plants) != n_flights:
        raise ValueError(f"{len(plants)} plants for {n_flights} controllers")
    keys = [_group_key(c) for c in controllers]
    if len(set(keys)) > 1:
        per_flight = dict(models=models, starts_nwu_m=starts_nwu_m, disturbance_scale=disturbance_scale,
                          noise_seed=noise_seed, sensor_noise=sensor_noise)
        common = dict(dt_s=dt_s, control_dt_s=control_dt_s, duration_s=duration_s, land_detector=land_detector,
                      escape_m=escape_m, record_every=record_every, record_columns=record_columns, meta=meta)
        parts = []
        for key in dict.fromkeys(keys):
            idx = [i for i, k in enumerate(keys) if k == key]
            sub = {k: (None if v is None else [v[i] for i in idx] if isinstance(v, (list, tuple))
                       else np.asarray(v)[idx]) for k, v in per_flight.items()}
            fly = simulate_flights if key == ("numpy",) else simulate_flights_jit
            parts.append((idx, fly([controllers[i] for i in idx], [plants[i] for i in idx], scenario, **sub,
                                   **common)))
        return _merge(parts, n_flights, time.perf_counter() - wall0)
    if keys[0] == ("numpy",):  # banks the compiled path cannot round as the reference does
        return simulate_flights(controllers, plants, scenario, models=models, starts_nwu_m=starts_nwu_m,
                                disturbance_scale=disturbance_scale, noise_seed=noise_seed, sensor_noise=sensor_noise,
                                dt_s=dt_s, control_dt_s=control_dt_s, duration_s=duration_s,
                                land_detector=land_detector, escape_m=escape_m, record_every=record_every,
                                record_columns=record_columns, meta=meta)
    N = n_flights
    kind = _KIND[type(controllers[0])]
    duration = scenario.duration_s if duration_s is None else duration_s
    n, every = check_steps(dt_s, control_dt_s, duration)
    models = [c.vehicle for c in controllers] if models is None else list(models)
    base, dscale, starts, noise4 = per_flight_inputs(scenario, N, disturbance_scale, starts_nwu_m, sensor_noise)
    scale = np.repeat(noise4, 3, axis=1)
    noisy = bool(np.any(scale > 0.0))
    rngs = [np.random.default_rng(int(s)) for s in ([0] * N if noise_seed is None else noise_seed)]

    PA = PlantArrays(plants, dt_s)
    P = np.column_stack([PA.l1, PA.l2, PA.l3, PA.l4, PA.l5, PA.l6, PA.l7, PA.l8, PA.l9, PA.l10, PA.l11, PA.iixx,
                         PA.iiyy, PA.iizz, PA.im, PA.g, PA.b, PA.lb, PA.cd, PA.lo, PA.hi, PA.lag, PA.lag2])
    AA = AllocationArrays(models)
    A = np.column_stack([AA.b, AA.l, AA.cd, AA.lo, AA.hi, AA.f_lo, AA.f_hi])
    G, sub, _ = _ROWS[type(controllers[0])](controllers, N)
    Fs = np.zeros((N, 5))
    Z = np.zeros((N, J.PS_SIZE))
    if kind == 0:
        check_bank_rounding()
        tmpl, bank, bank_blas, (R, C, nsb) = _bank_layout(controllers)
        S = np.zeros((N, C, R))  # ExpSum's S transposed, per flight (the FMA chains)
        SB = np.zeros((N, nsb))  # ExpSum's S, flat, per flight (the BLAS form)
    else:
        tmpl = np.zeros(N, dtype=np.int64)
        bank = (np.zeros((1, 2, 1, 1)), np.zeros((1, 2, 1, 1), dtype=np.int64), np.zeros((1, 2, 1), dtype=np.int64),
                np.zeros((1, 12, 2, 2), dtype=np.int64), np.zeros((1, 12), dtype=np.int64),
                np.zeros((1, 1, 2), dtype=np.int64), np.zeros((1, 2, 1, 1)), np.zeros((1, 1, 1)),
                np.zeros(1, dtype=np.int64), np.ones(1, dtype=np.int64),
                np.zeros((1, 2, 18, 2), dtype=np.int64), np.zeros((1, 18)), np.zeros((1, 18)))
        S = np.zeros((N, 1, 1))
        bank_blas = (np.zeros(1, dtype=np.bool_), np.zeros((1, 2, 1)), np.zeros((1, 2, 1)), np.zeros((1, 1)),
                     np.zeros((1, 5), dtype=np.int64), np.zeros((1, 2, 18), dtype=np.int64))
        SB = np.zeros((N, 1))
    st = np.zeros((N, 2), dtype=np.int64)
    Rf = _References(scenario, starts)
    W_ = len(Rf.times)
    prev = np.ascontiguousarray(Rf.prev.transpose(0, 2, 1)) if W_ else np.zeros((1, N, 3))
    delta = np.ascontiguousarray(Rf.delta.transpose(0, 2, 1)) if W_ else np.zeros((1, N, 3))
    prev_yaw = Rf.prev_yaw if W_ else np.zeros(1)
    dyaw = Rf.dyaw if W_ else np.zeros(1)

    X = np.zeros((N, 16))
    X[:, 4] = scenario.start_yaw_rad
    X[:, 6], X[:, 8], X[:, 10] = starts[:, 0], starts[:, 1], np.maximum(starts[:, 2], 0.0)
    X[:, 12:16] = PA.lo[:, None]
    has_land = land_detector is not None
    lc = land_detector or LandDetectorConfig()
    ld_cfg = np.array([lc.ref_max_height_m, lc.ref_max_climb_m_s, lc.max_height_m, lc.max_climb_rate_m_s,
                       lc.max_horizontal_speed_m_s, lc.hold_s])
    ld_tmax = lc.max_thrust_weight_ratio * _col([m.mass_kg for m in models]) * _col([m.gravity_m_s2 for m in models])
    ld_ground = X[:, 10].copy()
    D = np.zeros((N, 2))
    D[:, 1] = np.nan
    landed_at = np.full(N, np.nan)
    omega = np.tile(PA.lo[:, None], (1, 4))
    last_thrust = np.full(N, np.inf)
    ctrl = np.zeros((N, 24))
    landed_row = np.zeros(N, dtype=np.bool_)
    alive = np.ones(N, dtype=np.bool_)
    div_i = np.full(N, n, dtype=np.int64)
    reason = np.zeros(N, dtype=np.int64)

    record = record_every is not None
    if record:
        if isinstance(record_every, bool) or not isinstance(record_every, int) or record_every < 1:
            raise ValueError(f"record_every = {record_every!r} must be a whole number >= 1")
        rec_idx = np.arange(0, n, record_every)
        if rec_idx[-1] != n - 1:
            rec_idx = np.append(rec_idx, n - 1)
        columns = tuple(range(_NCOL)) if record_columns is None else tuple(int(c) for c in record_columns)
        if any(not 0 <= c < _NCOL for c in columns):
            raise ValueError(f"record_columns {columns!r}: columns must lie in 0..{_NCOL - 1}")
        rec = np.empty((rec_idx.shape[0], len(columns), N))
        rec_cols = np.asarray(columns, dtype=np.int64)
    else:
        columns = ()
        rec = np.zeros((1, 1, 1))
        rec_cols = np.zeros(1, dtype=np.int64)
        rec_idx = np.zeros(0, dtype=np.int64)
    h = (dt_s, 0.5 * dt_s, dt_s / 6.0)
    with threadpool_limits(1, user_api="blas"):  # the BLAS bank form rounds as ExpSum's on one thread
        for b0 in range(0, n, _BLOCK):
            if not alive.any():
                break
            b1 = min(n, b0 + _BLOCK)
            dist = np.ascontiguousarray(base.disturbance_array(np.arange(b0, b1) * dt_s))
            tick0 = -(-b0 // every)
            ticks = (np.arange(tick0 * every, b1, every) * dt_s).tolist()
            ref_k, ref_s = _reference_ticks(Rf, ticks)
            if noisy:
                noise = np.stack([r.standard_normal((len(ticks), 12)) * s for r, s in zip(rngs, scale)], axis=1)
            else:
                noise = np.zeros((1, 1, 12))
            fly_block(b0, b1, n, every, record_every or 1, kind, sub, h, dt_s, escape_m,
                      X, P, A, G, Fs, Z, dscale, dist, ref_k, ref_s, starts, prev, delta, prev_yaw, dyaw,
                      float(scenario.start_yaw_rad), noise, noisy, tick0, tmpl, *bank, S, st, *bank_blas, SB,
                      has_land, ld_cfg, ld_tmax, ld_ground, D, landed_at,
                      omega, last_thrust, ctrl, landed_row, alive, div_i, reason, rec, rec_cols, record)
    diverged_at = np.where(alive, np.nan, div_i * dt_s)
    if record:
        recorded = np.searchsorted(rec_idx, div_i, side="left").astype(np.int64)
        nrec = rec_idx.shape[0] if alive.any() else int(recorded.max())
    else:
        recorded = np.zeros(N, dtype=np.int64)
        nrec = 0
    info = {"dt_s": dt_s, "control_dt_s": dt_s * every, "duration_s": duration, "scenario": scenario.name,
            "step_times_s": [s for s in scenario.step_times_s if s < duration]}
    if has_land:
        info["land_detector"] = land_detector.as_config()
    if record and record_every > 1:
        info["recorded_every"] = record_every
    info.update(meta or {})
    return FlightsResult(n=N, t_s=rec_idx[:nrec] * dt_s if record else None, record=rec if record else None,
                         columns=columns, recorded=recorded, diverged_at_s=diverged_at,
                         reason=[_REASONS[r] for r in reason.tolist()],
                         landed_at_s=landed_at if has_land else None, wall_s=time.perf_counter() - wall0,
                         steps=n - 1, meta=info)


def warm_up() -> float:
    """Compile (or load from numba's on-disk cache) every compiled function: one short flight of each
    controller kind. Returns the seconds it took (the JIT cost a run pays at its start)."""
    from ..experiment import prepare

    t0 = time.perf_counter()
    exp = prepare(controllers=["ptfsmc", "pttsmm", "pid"], duration_s=0.01)
    for name in ("ptfsmc", "pttsmm", "pid"):
        c = exp.build(name)
        simulate_flights_jit([c], [exp.vehicle], exp.scenario, land_detector=exp.land_detector, record_every=1)
    return time.perf_counter() - t0
