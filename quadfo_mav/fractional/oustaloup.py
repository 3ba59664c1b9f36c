"""The paper's operator approximation: Xue's modified Oustaloup filter, discretised exactly for a fixed step.

Modified filter for s^r, 0 < r < 1, on [wb, wh] (Xue, Zhao & Chen, "A modified approximation method of
fractional order system", Proc. IEEE ICMA 2006, pp. 1043-1048; ``new_fod`` in Xue's FOTF toolbox, b = 10,
d = 9)::

    s^r ~ (d wh / b)^r * (d s^2 + b wh s) / (d (1-r) s^2 + b wh s + d r) * prod_{k=-N}^{N} (s + w'_k)/(s + w_k)
    w'_k = wb (wh/wb)^((k + N + (1-r)/2)/(2N+1)),   w_k = wb (wh/wb)^((k + N + (1+r)/2)/(2N+1))

The paper's "order 2" is N = 2 (2N+1 = 5 Oustaloup poles/zeros, 7 in all). D^a uses r = a. I^a = s^-a is
realised as (1/s) * s^(1-a), the CRONE way of keeping the filter stable (the modified filter itself needs
0 < r < 1): the filter's zero at s = 0 cancels the integrator exactly, so I^a is a stable, strictly proper
filter with a finite DC gain: it stops integrating below about wb.

All poles are real and distinct, so the filter is written in modal form D0 + sum_i r_i/(s + p_i) and
discretised with a first-order hold: exact for the piecewise-linear interpolant of the samples, the same
signal model as the L1 / trapezoid schemes of :mod:`.sumexp`, so what the accuracy table shows is the
filter's approximation error, not discretisation error. (A zero-order hold adds a half-sample lag; Tustin
warps frequency and needs prewarping at one chosen frequency.) Per mode that is the one-pole recursion of
:class:`.sumexp.ExpBank`. D operates on x - x(0) (Caputo start, no step response at t = 0).
"""

from __future__ import annotations

import numpy as np

from .sumexp import Channel, interval_weights

DEFAULT_N = 2
DEFAULT_BAND_RAD_S = (0.02, 100.0)
_B, _D = 10.0, 9.0


def modified_oustaloup_zpk(r: float, n: int, band: tuple[float, float]) -> tuple[np.ndarray, np.ndarray, float]:
    """Zeros, poles and gain of Xue's modified Oustaloup filter for s^r (0 < r < 1)."""
    wb, wh = band
    k = np.arange(-n, n + 1)
    m = 2 * n + 1
    zeros = -wb * (wh / wb) ** ((k + n + 0.5 * (1 - r)) / m)
    poles = -wb * (wh / wb) ** ((k + n + 0.5 * (1 + r)) / m)
    # (d s^2 + b wh s) / (d (1-r) s^2 + b wh s + d r): zeros 0, -b wh/d; two real poles (disc > 0 for 0<r<1).
    bw = _B * wh
    root = np.sqrt(bw * bw - 4.0 * _D * _D * r * (1.0 - r))
    extra_poles = [-(bw + root) / (2.0 * _D * (1.0 - r)), -2.0 * _D * r / (bw + root)]
    gain = (_D * wh / _B) ** r / (1.0 - r)
    return np.concatenate([zeros, [0.0, -bw / _D]]), np.concatenate([poles, extra_poles]), gain


def filter_zpk(kind: str, order: float, n: int, band: tuple[float, float]):
    """Continuous filter (zeros, poles, gain) used for D^order (s^a) or I^order ((1/s) s^(1-a), cancelled)."""
    if kind == "D":
        return modified_oustaloup_zpk(order, n, band)
    zeros, poles, gain = modified_oustaloup_zpk(1.0 - order, n, band)
    return zeros[zeros != 0.0], poles, gain


def modal_form(zeros: np.ndarray, poles: np.ndarray, gain: float) -> tuple[float, np.ndarray, np.ndarray]:
    """G(s) = d0 + sum_i res_i / (s - poles_i) for distinct real poles and len(zeros) <= len(poles)."""
    d0 = gain if len(zeros) == len(poles) else 0.0
    res = np.empty(len(poles))
    for i, p in enumerate(poles):
        others = np.delete(poles, i)
        res[i] = gain * np.prod(p - zeros) / np.prod(p - others)
    return d0, poles, res


def oustaloup_channel(kind: str, order: float, dt: float, n: int, band: tuple[float, float]) -> Channel:
    """One channel: the filter's modes, each integrated exactly against the piecewise-linear input."""
    d0, poles, res = modal_form(*filter_zpk(kind, order, n, band))
    rates = -poles
    decay = np.exp(-rates * dt)
    m_old, m_new = interval_weights(rates, dt)
    # y_n = d0 f_n + sum res (u + m_old f_{n-1} + m_new f_n), with u = decayed state before this interval.
    return Channel(
        decay,
        decay * m_old,
        decay * m_new,
        res,
        d0 + res @ m_new,
        res @ m_old,
        d0,
        kind == "D",
        ("oustaloup", kind, order),
    )
