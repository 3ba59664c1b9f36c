"""The stages of one step of :mod:`quadfo_mav.vector.engine`, compiled with numba, one flight at a time.

Each function is the per-flight form of the NumPy engine's array function of the same name, term by term in
the same order of operations (so each flight's arithmetic is the scalar reference's). They are pure: numbers
and parameter rows in, numbers out; the only exceptions are the stateful blocks (command filter, operator
bank, PID integrators, land detector), which read and write the flight's own state row given to them. No I/O,
no globals but constants. The order of one step is composed in one place: :func:`.jit_engine.fly_block`.

Parameter rows are float arrays whose fields sit at the offsets below (``*_``-prefixed constants), built in
:mod:`.jit_engine` from the scalar objects themselves (via the NumPy engine's array classes), so the three
implementations use the very same numbers. No fastmath: every rounding is IEEE's, as in the reference.

The operator bank (:func:`bank_history`, :func:`bank_commit`) reproduces the rounding of the BLAS products of
:class:`quadfo_mav.fractional.sums.ExpSum`: OpenBLAS (Haswell kernels, single thread) sums each element of a
product as one fused multiply-add chain in the order of the inner index, except the last row of a product with
an odd number of rows, which it sums in four interleaved chains (``k mod 4``) added as ``(c0 + c1) + (c2 + c3)``.
:func:`.jit_engine.check_bank_rounding` verifies this on the machine at hand, because the PTFSMC closed loop
amplifies any rounding difference (see the NumPy engine's docstring).
"""
from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, objmode, types
from numba.extending import intrinsic

from ..state import SAT_THRUST, SAT_TILT, SAT_TORQUE, SAT_VERTICAL

_JIT = dict(cache=True, error_model="numpy")  # numpy's float semantics: x/0 = inf, no exception
_PI = math.pi
_TWO_PI = 2.0 * math.pi
_FLUSH_BELOW = 1e-280


@intrinsic
def fma(typingctx, a, b, c):
    """a·b + c with one rounding (LLVM's llvm.fma.f64): the operation of a BLAS kernel's inner loop."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        f = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(f, args)
    return sig, codegen


@njit(**_JIT)
def clip(v, lim):
    """np.minimum(np.maximum(v, -lim), lim)."""
    if v < -lim:
        v = -lim
    if v > lim:
        v = lim
    return v


@njit(**_JIT)
def inside(v, lo, hi, default):
    """``v if lo < v < hi else default``."""
    return v if (v > lo and v < hi) else default


@njit(**_JIT)
def wrap(a):
    """(a + π) % 2π − π, Python's float remainder."""
    return (a + _PI) % _TWO_PI - _PI


# =========================================================================================== the plant
# plant parameter row: λ1..λ11, 1/Ixx, 1/Iyy, 1/Izz, 1/m, g, b, l·b, cd, Ω min, Ω max, lag, lag²
P_LAM, P_IIXX, P_IIYY, P_IIZZ, P_IM, P_G, P_B, P_LB, P_CD, P_LO, P_HI, P_LAG, P_LAG2 = (
    0, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22)
P_SIZE = 23


@njit(**_JIT)
def rotor_inputs(P, w0, w1, w2, w3):
    """(T/m, τφ/Ixx, τθ/Iyy, τψ/Izz, λ2 Ω̄, λ5 Ω̄) of four rotor speeds (engine._rotor_inputs)."""
    s1, s2, s3, s4 = w0 * w0, w1 * w1, w2 * w2, w3 * w3
    residual = w0 - w1 + w2 - w3
    return (P[P_B] * (s1 + s2 + s3 + s4) * P[P_IM], P[P_LB] * (s1 - s3) * P[P_IIXX], P[P_LB] * (s2 - s4) * P[P_IIYY],
            P[P_CD] * (s1 - s2 + s3 - s4) * P[P_IIZZ], P[P_LAM + 1] * residual, P[P_LAM + 4] * residual)


@njit(**_JIT)
def stage(P, y, u, d, k):
    """dy/dt of the 12 rigid-body states ``y`` into ``k`` (engine._stage)."""
    tm, u_phi, u_th, u_psi, gyro_phi, gyro_th = u
    dphi, dth, dpsi = y[1], y[3], y[5]
    vx, vy, vz = y[7], y[9], y[11]
    sphi, sth, spsi = math.sin(y[0]), math.sin(y[2]), math.sin(y[4])
    cphi, cth, cpsi = math.cos(y[0]), math.cos(y[2]), math.cos(y[4])
    for i in range(0, 12, 2):
        k[i] = y[i + 1]
    L = P_LAM
    k[1] = P[L + 0] * dth * dpsi + gyro_phi * dth + P[L + 2] * dphi * dphi + u_phi + d[3]
    k[3] = P[L + 3] * dphi * dpsi + gyro_th * dphi + P[L + 5] * dth * dth + u_th + d[4]
    k[5] = P[L + 6] * dphi * dth + P[L + 7] * dpsi * dpsi + u_psi + d[5]
    k[7] = P[L + 8] * vx + tm * (cphi * sth * cpsi + sphi * spsi) + d[0]
    k[9] = P[L + 9] * vy + tm * (cphi * sth * spsi - sphi * cpsi) + d[1]
    k[11] = P[L + 10] * vz + tm * cphi * cth - P[P_G] + d[2]


@njit(**_JIT)
def plant_step(P, h, X, cmd, d, Y, work):
    """The plant state ``h = (dt, dt/2, dt/6)`` later into ``Y`` (16,), rotor commands ``cmd`` (4,) held
    (engine.plant_step with its ground contact). ``work``: (6, 12) scratch."""
    dt, h2, s6 = h
    c, e, w1 = work[5, 0:4], work[5, 4:8], work[5, 8:12]
    for r in range(4):
        v = cmd[r]
        v = v if v > P[P_LO] else P[P_LO]  # np.maximum, np.minimum
        c[r] = v if v < P[P_HI] else P[P_HI]
        e[r] = X[12 + r] - c[r]
    lag, lag2 = P[P_LAG], P[P_LAG2]
    for r in range(4):
        w1[r] = c[r] + e[r] * lag2
    u0 = rotor_inputs(P, X[12], X[13], X[14], X[15])
    uh = rotor_inputs(P, c[0] + e[0] * lag, c[1] + e[1] * lag, c[2] + e[2] * lag, c[3] + e[3] * lag)
    u1 = rotor_inputs(P, w1[0], w1[1], w1[2], w1[3])
    k1, k2, k3, k4, y = work[0], work[1], work[2], work[3], work[4]
    stage(P, X, u0, d, k1)
    for i in range(12):
        y[i] = X[i] + h2 * k1[i]
    stage(P, y, uh, d, k2)
    for i in range(12):
        y[i] = X[i] + h2 * k2[i]
    stage(P, y, uh, d, k3)
    for i in range(12):
        y[i] = X[i] + dt * k3[i]
    stage(P, y, u1, d, k4)
    for i in range(12):
        Y[i] = X[i] + s6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
    for r in range(4):
        Y[12 + r] = w1[r]
    if Y[10] <= 0.0:  # ground contact
        Y[10] = 0.0
        if Y[11] < 0.0:
            Y[11] = 0.0
        lift = P[P_LAM + 10] * Y[11] + u1[0] * math.cos(Y[0]) * math.cos(Y[2]) - P[P_G] + d[2]
        if lift <= 0.0:
            still = X[10] <= 0.0 and X[11] <= 0.0
            for j in (0, 1, 2, 3, 5, 7, 9, 11):
                Y[j] = 0.0
            if still:
                for j in (4, 6, 8):
                    Y[j] = X[j]


# ================================================================================= shared controller parts
# thrust-vector limits (5), torque limits (4), command filter constants (5), at an offset of a gains row
TV_UC_MIN, TV_TAN_TILT, TV_T_MIN, TV_T_MAX, TV_M = 0, 1, 2, 3, 4
TL_F_LO, TL_F_HI, TL_L, TL_YAW_K = 0, 1, 2, 3
F_H, F_W2, F_K2, F_VMAX, F_AMAX = 0, 1, 2, 3, 4


@njit(**_JIT)
def thrust_vector(G, o, ua, ub, uc, psi_d):
    """thrust_vector_limited: (T, φd, θd, flags, Ua', Ub', Uc') with the limits at ``G[o:o+5]``."""
    flags = 0
    if uc < G[o + TV_UC_MIN]:
        uc = G[o + TV_UC_MIN]
        flags |= SAT_VERTICAL
    h = math.sqrt(ua * ua + ub * ub)
    hmax = uc * G[o + TV_TAN_TILT]
    if h > hmax:
        s = hmax / h
        ua = ua * s
        ub = ub * s
        h = hmax
        flags |= SAT_TILT
    norm = math.sqrt(h * h + uc * uc)
    sp, cp = math.sin(psi_d), math.cos(psi_d)
    s_phi = (ua * sp - ub * cp) / norm
    phi_d = math.asin(min(max(s_phi, -1.0), 1.0))
    theta_d = math.atan2(ua * cp + ub * sp, uc)
    m = G[o + TV_M]
    thrust = m * norm
    if thrust > G[o + TV_T_MAX]:
        thrust = G[o + TV_T_MAX]
        flags |= SAT_THRUST
    elif thrust < G[o + TV_T_MIN]:
        thrust = G[o + TV_T_MIN]
        flags |= SAT_THRUST
    k = thrust / (m * norm)
    return thrust, phi_d, theta_d, flags, ua * k, ub * k, uc * k


@njit(**_JIT)
def clamp_torque(G, o, thrust, tx, ty, tz):
    """torque_limits' clamp with the limits at ``G[o:o+4]``: (tx, ty, tz, saturated)."""
    f_lo, f_hi, l, yaw_k = G[o + TL_F_LO], G[o + TL_F_HI], G[o + TL_L], G[o + TL_YAW_K]
    r = 0.5 * thrust - 2.0 * f_lo
    r2 = 2.0 * f_hi - 0.5 * thrust
    if r2 < r:
        r = r2
    r = l * (r if r > 0.0 else 0.0)
    sat = tx > r or tx < -r or ty > r or ty < -r
    tx = r if tx > r else (-r if tx < -r else tx)
    ty = r if ty > r else (-r if ty < -r else ty)
    ax, ay = abs(tx) / l, abs(ty) / l
    y_lo = 2.0 * (2.0 * f_lo + ax) - thrust
    y2 = thrust - 2.0 * (2.0 * f_hi - ay)
    if y2 > y_lo:
        y_lo = y2
    y_hi = 2.0 * (2.0 * f_hi - ax) - thrust
    y2 = thrust - 2.0 * (2.0 * f_lo + ay)
    if y2 < y_hi:
        y_hi = y2
    y = tz * yaw_k
    above, below = y > y_hi, y < y_lo
    if above:
        tz = (0.0 if 0.0 > y_hi else y_hi) / yaw_k
    elif below:
        tz = (0.0 if 0.0 < y_lo else y_lo) / yaw_k
    return tx, ty, tz, sat or above or below


# command filter state row: x0, x1, v0, v1, started
@njit(**_JIT)
def filter_peek(F, u0, u1):
    """CommandFilter.peek2: (x0, v0, x1, v1); starts the filter at (u0, u1) on its first call."""
    if F[4] == 0.0:
        F[0], F[1] = u0, u1
        F[4] = 1.0
    return F[0], F[2], F[1], F[3]


@njit(**_JIT)
def filter_advance(G, o, sub, F, u0, u1):
    """CommandFilter.advance2 (constants at ``G[o:o+5]``): the first sub-step's accelerations; F advances."""
    dt, w2, k2, vmax, amax = G[o + F_H], G[o + F_W2], G[o + F_K2], G[o + F_VMAX], G[o + F_AMAX]
    first0 = first1 = 0.0
    for c in range(2):
        u = u0 if c == 0 else u1
        x, v = F[c], F[2 + c]
        for k in range(sub):
            a = w2 * (u - x) - k2 * v
            a = min(max(a, -amax), amax)
            v1 = v + a * dt
            if v1 > vmax:
                a = (vmax - v) / dt
                v1 = vmax
            elif v1 < -vmax:
                a = (-vmax - v) / dt
                v1 = -vmax
            x = x + (v + 0.5 * a * dt) * dt
            v = v1
            if k == 0:
                if c == 0:
                    first0 = a
                else:
                    first1 = a
        F[c], F[2 + c] = x, v
    return first0, first1


# ==================================================================================== fractional operators
# The bank's state per flight is ExpSum's matrix S transposed, ``S[column, row]``: rows 0..k are the
# exponentials, then the kk input slots. Column-major because the update runs down the rows of a column.
@njit(**_JIT)
def picked_channels(H, pick, npick, hs):
    """Each channel's value from the history products ``H``: its one or two picked entries (ExpSum.history's
    gather), into ``hs``."""
    for c in range(hs.shape[0]):
        v = H[pick[c, 0, 0], pick[c, 0, 1]]
        if npick[c] == 2:
            v = v + H[pick[c, 1, 0], pick[c, 1, 1]]
        hs[c] = v


@njit(**_JIT)
def bank_history(W, nzr, nnz, pick, npick, gcol, S, slot, H, hs):
    """ExpSum.history into ``hs`` (channels,): per channel its column's group row of ``W[slot] @ S`` (one or two
    entries, summed). ``nzr[p, g, :nnz[p, g]]``: the rows where ``W[p, g]`` is non-zero, ascending (the others
    add exact zeros to the chain); group g's columns are ``gcol[g, 0]:gcol[g, 1]`` (its rows are zero in the
    others). Each element is one FMA chain in row order, the BLAS kernel's for an even number of groups
    (checked by the caller); four columns' chains run side by side. ``H``: (groups, columns) scratch."""
    for g in range(nnz.shape[1]):
        c1 = gcol[g, 1]
        nz = nnz[slot, g]
        for c in range(gcol[g, 0], c1, 4):
            a0 = a1 = a2 = a3 = 0.0
            i1, i2, i3 = min(c + 1, c1 - 1), min(c + 2, c1 - 1), min(c + 3, c1 - 1)
            for t in range(nz):
                r = nzr[slot, g, t]
                w = W[slot, g, r]
                a0 = fma(w, S[c, r], a0)
                a1 = fma(w, S[i1, r], a1)
                a2 = fma(w, S[i2, r], a2)
                a3 = fma(w, S[i3, r], a3)
            H[g, c] = a0
            H[g, i1] = a1
            H[g, i2] = a2
            H[g, i3] = a3
    picked_channels(H, pick, npick, hs)


@njit(**_JIT)
def bank_commit(x, PQT, decay, k, ng, put, S, st):
    """ExpSum.commit: feed ``x`` (inputs,) and advance. ``st`` = [slot, count]; ``k`` exponential rows, then the
    slots: four per group (two terms × two samples; other groups' slots are zero in a column), group g's at
    ``k + 4g``, ``ng`` groups of equal width; ``put[slot, i]`` = (row, column) of input i; ``PQT[slot]`` is ExpSum's ``PQ[slot]`` transposed.

    ``U <- E * U + PQ[slot] @ slots``, each element summed as the BLAS kernel does (module docstring): one FMA
    chain over the column's four slots in order (the other groups' exact zeros dropped), or, for the last row
    of an odd row count, the four products in four chains added as (c0 + c1) + (c2 + c3)."""
    slot = st[0]
    for i in range(x.shape[0]):
        S[put[slot, i, 1], put[slot, i, 0]] = x[i]
    st[0] = 1 - slot
    if st[1] == 0:
        st[1] = 1
        return
    pqt = PQT[slot]
    C = S.shape[0]
    cm = C // ng
    rows = k - 1 if k % 2 == 1 else k
    for col in range(C):
        q0 = 4 * (col // cm)
        u = S[col]
        e = decay[col]
        v0, v1, v2, v3 = u[k + q0], u[k + q0 + 1], u[k + q0 + 2], u[k + q0 + 3]
        p0, p1, p2, p3 = pqt[q0], pqt[q0 + 1], pqt[q0 + 2], pqt[q0 + 3]
        for r in range(rows):
            u[r] = u[r] * e[r] + fma(p3[r], v3, fma(p2[r], v2, fma(p1[r], v1, p0[r] * v0)))
        if rows < k:
            r = rows
            u[r] = u[r] * e[r] + ((p0[r] * v0 + p1[r] * v1) + (p2[r] * v2 + p3[r] * v3))
    st[1] += 1
    if (st[1] & 255) == 0:
        for col in range(C):
            for r in range(k):
                if abs(S[col, r]) < _FLUSH_BELOW:
                    S[col, r] = 0.0


# The same bank on numba's own BLAS (scipy's OpenBLAS; jit_engine.check_bank_rounding checks that it rounds
# as numpy's): for layouts whose products the chains above do not reproduce (an odd number of operator groups,
# one term per column). The flight's state is ExpSum's S itself, row-major, flat (``Sf[:R * C]``); W, PQ and
# the decays are the template's, flat, cut to its own shapes, so each product is ExpSum's, call for call.
@njit(**_JIT)
def blas_history(Wf, dims, slot, Sf, pick, npick, hs):
    """ExpSum.history into ``hs``: ``W[slot] @ S`` as ExpSum computes it, then each channel's picked entries.
    ``dims`` = (k, kk, R, C, groups)."""
    R, C, ng = dims[2], dims[3], dims[4]
    H = np.dot(Wf[slot, :ng * R].reshape((ng, R)), Sf[:R * C].reshape((R, C)))
    picked_channels(H, pick, npick, hs)


@njit(**_JIT)
def blas_commit(x, PQf, decf, dims, putf, Sf, st):
    """ExpSum.commit without Caputo starts: ``x`` into the slot rows, then ``U <- U * E + PQ[slot] @ slots``
    (ExpSum's ``u *= decay; u += PQ @ slots``: two roundings per element). ``putf[slot, i]``: flat index of
    input i in S."""
    slot = st[0]
    for i in range(x.shape[0]):
        Sf[putf[slot, i]] = x[i]
    st[0] = 1 - slot
    if st[1] == 0:
        st[1] = 1
        return
    k, kk, R, C = dims[0], dims[1], dims[2], dims[3]
    S = Sf[:R * C].reshape((R, C))
    tmp = np.dot(PQf[slot, :k * kk].reshape((k, kk)), S[k:k + kk])
    for r in range(k):
        for c in range(C):
            S[r, c] = S[r, c] * decf[r * C + c] + tmp[r, c]
    st[1] += 1
    if (st[1] & 255) == 0:
        for q in range(k * C):
            if abs(Sf[q]) < _FLUSH_BELOW:
                Sf[q] = 0.0


# ================================================================================================ PTFSMC
# gains row of the sliding-mode controllers: λ (11), 1/b (3), arm, g, thrust-vector (5), torque (4), filter (5)
SM_LAM, SM_IB, SM_ARM, SM_G, SM_TV, SM_TL, SM_F = 0, 11, 14, 15, 16, 21, 25
SM_SIZE = 30
# PTFSMC's per channel (x, y, z, φ, θ, ψ): γ, k_c, 1−q, 1+q, k_s, 1−qs, 1+qs, h
FS_GAM, FS_KC, FS_P1, FS_P2, FS_KS, FS_S1, FS_S2, FS_H = (SM_SIZE + 6 * i for i in range(8))
FS_SIZE = SM_SIZE + 48


@njit(**_JIT)
def ptfsmc_update(G, sub, F, W, nzr, nnz, pick, npick, gcol, PQT, decay, k, ng, put, start, running, S, st, H,
                  tmp, meas, ref, out, blas, Wf, PQf, decf, dims, putf, Sf):
    """PTFSMC.update for one flight (engine.ptfsmc_update); writes the control row ``out`` (24,).
    ``H`` (4, columns), ``tmp`` (48,): scratch. ``blas``: the bank on BLAS (``Wf`` .. ``Sf``: blas_history,
    blas_commit), else on the FMA chains (``W`` .. ``S``)."""
    L = 1e3  # quadfo_mav.controllers.ptfsmc.ERROR_LIMIT (checked at import of jit_engine)
    pos, vel, eul, rate, om = meas[0:3], meas[3:6], meas[6:9], meas[9:12], meas[12]
    psi_d = inside(ref[9], -L, L, 0.0)
    phi, theta, psi = eul[0], eul[1], eul[2]
    phi_d, dphi_d, theta_d, dtheta_d = filter_peek(F, inside(phi, -1.6, 1.6, 0.0), inside(theta, -1.6, 1.6, 0.0))
    e, de, hs, x, v = tmp[0:6], tmp[6:12], tmp[12:24], tmp[24:42], tmp[42:48]
    for i in range(3):
        e[i] = pos[i] - ref[i]
        de[i] = vel[i] - ref[3 + i]
    e[3], e[4], e5 = phi - phi_d, theta - theta_d, psi - psi_d
    de[3], de[4], de[5] = rate[0] - dphi_d, rate[1] - dtheta_d, rate[2] - ref[10]
    for i in range(5):
        e[i] = clip(e[i], L)
    e[5] = wrap(e5) if (e5 > -L and e5 < L) else 0.0
    for i in range(6):
        de[i] = clip(de[i], L)

    if blas:
        blas_history(Wf, dims, st[0], Sf, pick, npick, hs)
    else:
        bank_history(W, nzr, nnz, pick, npick, gcol, S, st[0], H, hs)
    gain = start if st[1] == 0 else running
    f, g, w = x[0:6], x[6:12], x[12:18]
    for c in range(6):
        a = abs(e[c])
        f[c] = math.copysign(G[FS_KC + c] * (a ** G[FS_P1 + c] + a ** G[FS_P2 + c]), e[c])
        g[c] = G[FS_GAM + c] * e[c] + de[c]
        sig = hs[c] + gain[c] * f[c] + gain[6 + c] * g[c]
        out[18 + c] = sig
        a = abs(sig)
        w[c] = math.copysign(G[FS_KS + c] * (a ** G[FS_S1 + c] + a ** G[FS_S2 + c]) + G[FS_H + c], sig) \
            if a > 0.0 else 0.0
        v[c] = hs[6 + c] + gain[12 + c] * w[c]
    if blas:
        blas_commit(x, PQf, decf, dims, putf, Sf, st)
    else:
        bank_commit(x, PQT, decay, k, ng, put, S, st)

    lam = G[SM_LAM:SM_LAM + 11]
    gam = G[FS_GAM:FS_GAM + 6]
    vc0, vc1, vc2 = clip(vel[0], L), clip(vel[1], L), clip(vel[2], L)
    acc0, acc1, acc2 = clip(ref[6], L), clip(ref[7], L), clip(ref[8], L)
    ua = acc0 - lam[8] * vc0 - gam[0] * de[0] - f[0] - v[0]
    ub = acc1 - lam[9] * vc1 - gam[1] * de[1] - f[1] - v[1]
    uc = acc2 + G[SM_G] - lam[10] * vc2 - gam[2] * de[2] - f[2] - v[2]
    thrust, phi_raw, theta_raw, flags, _, _, _ = thrust_vector(G, SM_TV, ua, ub, uc, psi_d)
    ddphi_d, ddtheta_d = filter_advance(G, SM_F, sub, F, phi_raw, theta_raw)

    om = inside(om, -1e5, 1e5, 0.0)
    dp, dt_, dy_ = clip(rate[0], L), clip(rate[1], L), clip(rate[2], L)
    ydd = clip(ref[11], L)
    ib = G[SM_IB:SM_IB + 3]
    tau_phi = ib[0] * (ddphi_d - lam[0] * dt_ * dy_ - lam[1] * om * dt_ - lam[2] * dp * dp - gam[3] * de[3] - f[3]
                       - v[3])
    tau_theta = ib[1] * (ddtheta_d - lam[3] * dp * dy_ - lam[4] * om * dp - lam[5] * dt_ * dt_ - gam[4] * de[4]
                         - f[4] - v[4])
    tau_psi = ib[2] * (ydd - lam[6] * dp * dt_ - lam[7] * dy_ * dy_ - gam[5] * de[5] - f[5] - v[5])
    arm = G[SM_ARM]
    tx, ty, tz, sat = clamp_torque(G, SM_TL, thrust, arm * tau_phi, arm * tau_theta, tau_psi)
    if sat:
        flags |= SAT_TORQUE
    out[0], out[1], out[2], out[3] = phi_d, theta_d, psi_d, thrust
    out[4], out[5], out[6], out[7] = tx, ty, tz, flags
    for i in range(6):
        out[12 + i] = e[i]


# ================================================================================================ PTTSMM
# per loop (position, attitude): q, kc, p1, p2, dp1, dp2, eps, ca, cc, ks, ps1, ps2, ib; then k per channel
TS_LP, TS_LA, TS_K = SM_SIZE, SM_SIZE + 13, SM_SIZE + 26
TS_SIZE = SM_SIZE + 32
LAW_FIELDS = ("q", "kc", "p1", "p2", "dp1", "dp2", "eps", "ca", "cc", "ks", "ps1", "ps2", "ib")


@njit(**_JIT)
def pttsmm_terms(G, o, e, de, k):
    """_Law.terms for one channel (law at ``G[o:o+13]``): (s, Φ'(e) ė + Φs(s) + k sign s)."""
    q, kc, p1, p2, dp1, dp2, eps = G[o], G[o + 1], G[o + 2], G[o + 3], G[o + 4], G[o + 5], G[o + 6]
    ca, cc, ks, ps1, ps2, ib = G[o + 7], G[o + 8], G[o + 9], G[o + 10], G[o + 11], G[o + 12]
    a = abs(e)
    if a < eps:
        f = e * (ca + cc * e * e)
        df = ca + 3.0 * cc * e * e
    else:
        aq = a ** q
        f = math.copysign(kc * (a ** p1 + a ** p2), e)
        df = dp1 / aq + dp2 * aq
    s = de + f
    b = abs(s)
    kb = b * ib
    r = math.copysign(ks * (b ** ps1 + b ** ps2) + (k if kb >= 1.0 else k * kb), s) if b > 0.0 else 0.0
    return s, df * de + r


@njit(**_JIT)
def pttsmm_update(G, sub, F, meas, ref, out):
    """PTTSMM.update for one flight (engine.pttsmm_update); writes the control row ``out`` (24,)."""
    L = 1e3
    pos, vel, eul, rate, om = meas[0:3], meas[3:6], meas[6:9], meas[9:12], meas[12]
    lam = G[SM_LAM:SM_LAM + 11]
    w_p = np.empty(3)
    for i in range(3):
        s, w_p[i] = pttsmm_terms(G, TS_LP, clip(pos[i] - ref[i], L), clip(vel[i] - ref[3 + i], L), G[TS_K + i])
        out[12 + i] = clip(pos[i] - ref[i], L)
        out[18 + i] = s
    ua = clip(ref[6], L) - lam[8] * clip(vel[0], L) - w_p[0]
    ub = clip(ref[7], L) - lam[9] * clip(vel[1], L) - w_p[1]
    uc = clip(ref[8], L) + G[SM_G] - lam[10] * clip(vel[2], L) - w_p[2]
    psi_d = inside(ref[9], -L, L, 0.0)
    thrust, phi_raw, theta_raw, flags, _, _, _ = thrust_vector(G, SM_TV, ua, ub, uc, psi_d)
    phi, theta, psi = eul[0], eul[1], eul[2]
    phi_d, dphi_d, theta_d, dtheta_d = filter_peek(F, inside(phi, -1.6, 1.6, 0.0), inside(theta, -1.6, 1.6, 0.0))
    ddphi_d, ddtheta_d = filter_advance(G, SM_F, sub, F, phi_raw, theta_raw)
    dp, dt_, dy_ = clip(rate[0], L), clip(rate[1], L), clip(rate[2], L)
    e5 = psi - psi_d
    e_a = (clip(phi - phi_d, L), clip(theta - theta_d, L), wrap(e5) if (e5 > -L and e5 < L) else 0.0)
    de_a = (clip(dp - dphi_d, L), clip(dt_ - dtheta_d, L), clip(dy_ - ref[10], L))
    w_a = np.empty(3)
    for i in range(3):
        s, w_a[i] = pttsmm_terms(G, TS_LA, e_a[i], de_a[i], G[TS_K + 3 + i])
        out[15 + i] = e_a[i]
        out[21 + i] = s
    om = inside(om, -1e5, 1e5, 0.0)
    ib = G[SM_IB:SM_IB + 3]
    tau_phi = ib[0] * (ddphi_d - lam[0] * dt_ * dy_ - lam[1] * om * dt_ - lam[2] * dp * dp - w_a[0])
    tau_theta = ib[1] * (ddtheta_d - lam[3] * dp * dy_ - lam[4] * om * dp - lam[5] * dt_ * dt_ - w_a[1])
    tau_psi = ib[2] * (clip(ref[11], L) - lam[6] * dp * dt_ - lam[7] * dy_ * dy_ - w_a[2])
    arm = G[SM_ARM]
    tx, ty, tz, sat = clamp_torque(G, SM_TL, thrust, arm * tau_phi, arm * tau_theta, tau_psi)
    if sat:
        flags |= SAT_TORQUE
    out[0], out[1], out[2], out[3] = phi_d, theta_d, psi_d, thrust
    out[4], out[5], out[6], out[7] = tx, ty, tz, flags


# =================================================================================================== PID
PD_DT, PD_P_POS, PD_VMAX_XY, PD_VMAX_UP, PD_VMAX_DN = 0, 1, 4, 5, 6
PD_V_KP, PD_V_KI, PD_V_KD, PD_V_LIM, PD_V_KF, PD_G, PD_TV = 7, 10, 13, 16, 19, 20, 21
PD_P_ATT, PD_RATE_MAX, PD_R_KP, PD_R_KI, PD_R_KD, PD_R_LIM, PD_R_KF = 26, 29, 32, 35, 38, 41, 44
PD_SCALE, PD_WEIGHT, PD_T_MAX, PD_T_MIN, PD_TL = 45, 48, 49, 50, 51
PD_SIZE = 55
# PID state row: v_int, v_prev, v_dot, r_int, r_prev, r_dot, sat_sign (3 each), started
PS_V_INT, PS_V_PREV, PS_V_DOT, PS_R_INT, PS_R_PREV, PS_R_DOT, PS_SAT, PS_STARTED = 0, 3, 6, 9, 12, 15, 18, 21
PS_SIZE = 22


@njit(**_JIT)
def finite(v, default):
    """``v if -1e9 < v < 1e9 else default`` (quadfo_mav.controllers.pid._finite)."""
    return v if (v > -1e9 and v < 1e9) else default


@njit(**_JIT)
def hypot_exact(a, b):
    """CPython's math.hypot (the scalar controller's), which libm's hypot may miss by an ulp."""
    with objmode(h="float64"):
        h = math.hypot(a, b)
    return h


@njit(**_JIT)
def pid_update(G, Z, meas, ref, out):
    """CascadePID.update for one flight (engine.pid_update); state row ``Z``; writes ``out`` (24,)."""
    pos, vel, eul, rate = meas[0:3], meas[3:6], meas[6:9], meas[9:12]
    v = np.empty(3)
    for i in range(3):
        v[i] = G[PD_P_POS + i] * finite(ref[i] - pos[i], 0.0) + finite(ref[3 + i], 0.0)
    vmax = G[PD_VMAX_XY]
    h = np.hypot(v[0], v[1])
    if h > vmax * (1.0 - 1e-12):
        h = hypot_exact(v[0], v[1])
    if h > vmax:
        k = vmax / h
        v[0] = v[0] * k
        v[1] = v[1] * k
    v[2] = G[PD_VMAX_UP] if v[2] > G[PD_VMAX_UP] else (-G[PD_VMAX_DN] if v[2] < -G[PD_VMAX_DN] else v[2])
    dt = G[PD_DT]
    first = Z[PS_STARTED] == 0.0
    velf = np.empty(3)
    e = np.empty(3)
    v_dot = np.empty(3)
    acc = np.empty(3)
    for i in range(3):
        velf[i] = finite(vel[i], 0.0)
        vprev = velf[i] if first else Z[PS_V_PREV + i]
        e[i] = finite(v[i], 0.0) - velf[i]
        vd = Z[PS_V_DOT + i]
        v_dot[i] = vd + G[PD_V_KF] * ((velf[i] - vprev) / dt - vd)
        acc[i] = G[PD_V_KP + i] * e[i] + Z[PS_V_INT + i] - G[PD_V_KD + i] * v_dot[i] + finite(ref[6 + i], 0.0)
    g = G[PD_G]
    thrust, phi_d, theta_d, flags, ua, ub, uc = thrust_vector(G, PD_TV, acc[0], acc[1], acc[2] + g, ref[9])
    for i in range(2):
        produced = ua if i == 0 else ub
        kp = G[PD_V_KP + i]
        ei = e[i] - (2.0 / kp) * (acc[i] - produced) if kp > 0.0 else e[i]
        vi = Z[PS_V_INT + i] + G[PD_V_KI + i] * ei * dt
        lim = G[PD_V_LIM + i]
        Z[PS_V_INT + i] = lim if vi > lim else (-lim if vi < -lim else vi)
    vert_sat = (flags & (SAT_THRUST | SAT_VERTICAL)) != 0
    pushes_up = e[2] > 0.0
    at_max = uc < acc[2] + g
    if not (vert_sat and (pushes_up == at_max)):
        vi = Z[PS_V_INT + 2] + G[PD_V_KI + 2] * e[2] * dt
        lim = G[PD_V_LIM + 2]
        Z[PS_V_INT + 2] = lim if vi > lim else (-lim if vi < -lim else vi)
    for i in range(3):
        Z[PS_V_DOT + i] = v_dot[i]
        Z[PS_V_PREV + i] = velf[i]
    yaw_sp = ref[9]
    phi, theta, psi = eul[0], eul[1], eul[2]
    ea = (phi_d - phi, theta_d - theta, wrap(yaw_sp - psi))
    t = np.empty(3)
    for i in range(3):
        r = G[PD_P_ATT + i] * finite(ea[i], 0.0)
        r += ref[10] if i == 2 else 0.0
        rm = G[PD_RATE_MAX + i]
        r = rm if r > rm else (-rm if r < -rm else r)
        meas_r = finite(rate[i], 0.0)
        rprev = meas_r if first else Z[PS_R_PREV + i]
        er = finite(r, 0.0) - meas_r
        rd = Z[PS_R_DOT + i]
        r_dot = rd + G[PD_R_KF] * ((meas_r - rprev) / dt - rd)
        s = Z[PS_SAT + i]
        frozen = s != 0.0 and ((er > 0.0) == (s > 0.0))
        ri = Z[PS_R_INT + i] + G[PD_R_KI + i] * er * dt
        lim = G[PD_R_LIM + i]
        ri = lim if ri > lim else (-lim if ri < -lim else ri)
        r_int = Z[PS_R_INT + i] if frozen else ri
        u = G[PD_R_KP + i] * er + r_int - G[PD_R_KD + i] * r_dot
        t[i] = u * G[PD_SCALE + i]
        Z[PS_R_INT + i], Z[PS_R_DOT + i], Z[PS_R_PREV + i] = r_int, r_dot, meas_r
    th = finite(thrust, G[PD_WEIGHT])
    th = G[PD_T_MAX] if th > G[PD_T_MAX] else (G[PD_T_MIN] if th < G[PD_T_MIN] else th)
    cx, cy, cz, sat = clamp_torque(G, PD_TL, th, t[0], t[1], t[2])
    cc = (cx, cy, cz)
    for i in range(3):
        Z[PS_SAT + i] = 0.0 if cc[i] == t[i] else (1.0 if t[i] > cc[i] else -1.0)
    Z[PS_STARTED] = 1.0
    if sat:
        flags |= SAT_TORQUE
    out[0], out[1], out[2], out[3] = phi_d, theta_d, yaw_sp, th
    out[4], out[5], out[6], out[7] = cx, cy, cz, flags
    for i in range(3):
        out[12 + i] = pos[i] - ref[i]
    out[15], out[16], out[17] = phi - phi_d, theta - theta_d, wrap(psi - yaw_sp)
    for i in range(6):
        out[18 + i] = 0.0


# ==================================================================================== allocation, detector
A_B, A_L, A_CD, A_LO, A_HI, A_F_LO, A_F_HI = 0, 1, 2, 3, 4, 5, 6
A_SIZE = 7


@njit(**_JIT)
def allocate(A, thrust, tx, ty, tz, w):
    """model.allocate: rotor speed commands into ``w`` (4,); whether a rotor was clamped."""
    b = A[A_B]
    yaw_split = tz * b / A[A_CD]
    s13 = 0.5 * (thrust + yaw_split)
    s24 = 0.5 * (thrust - yaw_split)
    fx, fy = tx / A[A_L], ty / A[A_L]
    clamped = False
    for r in range(4):
        if r == 0:
            f = 0.5 * (s13 + fx)
        elif r == 1:
            f = 0.5 * (s24 + fy)
        elif r == 2:
            f = 0.5 * (s13 - fx)
        else:
            f = 0.5 * (s24 - fy)
        if f < A[A_F_LO]:
            w[r] = A[A_LO]
            clamped = True
        elif f > A[A_F_HI]:
            w[r] = A[A_HI]
            clamped = True
        else:
            w[r] = math.sqrt(f / b)
    return clamped


# land detector configuration row: ref max height, ref max climb, max height, max climb rate, max horizontal
# speed, hold; per flight: thrust limit, ground height; state: landed, since
LD_REF_H, LD_REF_CLIMB, LD_H, LD_CLIMB, LD_HORIZ, LD_HOLD = 0, 1, 2, 3, 4, 5


@njit(**_JIT)
def land_update(cfg, thrust_max, ground, D, t, pz, vx, vy, vz, ref_z, ref_vz, thrust):
    """LandDetector.update: landed now? ``D`` = [landed, since] (since: NaN when not a candidate)."""
    ref_on = (ref_z - ground <= cfg[LD_REF_H]) and (ref_vz <= cfg[LD_REF_CLIMB])
    ok = (pz - ground <= cfg[LD_H] and abs(vz) <= cfg[LD_CLIMB] and np.hypot(vx, vy) <= cfg[LD_HORIZ]
          and thrust <= thrust_max)
    landed = D[0] != 0.0
    keep = landed and ref_on
    cand = ref_on and not landed and ok
    since = (t if math.isnan(D[1]) else D[1]) if cand else np.nan
    if keep:
        since = D[1]
    newly = cand and (t - since >= cfg[LD_HOLD] - 1e-9)
    D[1] = since
    now = keep or newly
    D[0] = 1.0 if now else 0.0
    return now
