"""Fractional operators of order 0 < a < 1 at a fixed step dt (SPEC §4): pure, streaming, no I/O.

``I^a f(t) = 1/Gamma(a) int_0^t (t-s)^(a-1) f(s) ds`` (Riemann-Liouville) and ``D^a f = I^(1-a) f'`` (Caputo),
zero initial history. Three methods share one protocol:

- ``"sumexp"`` (default): L1 / product trapezoid with a sum-of-exponentials history kernel; the accuracy of
  full-memory product integration at bounded cost per step (:mod:`.sumexp`).
- ``"oustaloup"``: the paper's modified Oustaloup filter (order 2, 0.02-100 rad/s), exactly discretised
  (:mod:`.oustaloup`). Accurate only inside its band; see docs/fractional.md.
- ``"gl"``: Grünwald-Letnikov with optional short memory (:mod:`.grunwald`).

``make_operator`` builds a streaming bank (one ``step`` per sample, possibly mixing kinds and orders per
channel); ``make_operator_sum`` a bank whose channels are sums of operators on several inputs, stepped as
``history()`` / ``commit(x)`` (:mod:`.sums`); ``apply`` runs a whole signal.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from . import grunwald, oustaloup, sumexp, sums

METHODS = ("sumexp", "oustaloup", "gl")
KINDS = ("D", "I")
_OPTIONS = {
    "sumexp": {"tol": sumexp.DEFAULT_TOL, "horizon_s": sumexp.DEFAULT_HORIZON_S},
    "oustaloup": {"n": oustaloup.DEFAULT_N, "band_rad_s": oustaloup.DEFAULT_BAND_RAD_S},
    "gl": {"memory_s": None},
}

__all__ = ["METHODS", "KINDS", "FractionalOperator", "OperatorSum", "make_operator", "make_operator_sum", "apply"]


@runtime_checkable
class FractionalOperator(Protocol):
    """A bank of ``channels`` independent fractional operators fed one sample per step."""

    channels: int

    def step(self, x) -> np.ndarray:
        """Feed the samples x(t_n), shape (channels,); return the operators' values at t_n (new float64 array)."""

    def reset(self) -> None:
        """Return to the initial state (zero history)."""


@runtime_checkable
class OperatorSum(Protocol):
    """A bank of ``channels`` sums of fractional operators on ``inputs`` inputs, split as history + gain · x."""

    channels: int
    inputs: int
    gain: tuple[float, ...]
    """Per input, the coefficient of this step's x_n in y_n (it changes after the first sample)."""

    def history(self) -> np.ndarray:
        """The part of y_n fixed by the samples before x_n, shape (channels,) (new array; no side effect)."""

    def commit(self, x) -> None:
        """Feed x_n, shape (inputs,), and advance one step."""

    def step(self, x) -> np.ndarray:
        """``history()`` plus each channel's ``gain · x_n``, then ``commit(x)``; shape (channels,)."""

    def reset(self) -> None:
        """Return to the initial state (zero history)."""


def _as_list(value) -> list | None:
    """The per-channel entries of a sequence argument, or None for a scalar."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        return None
    return np.asarray(value).tolist() if isinstance(value, np.ndarray) else list(value)


def _validate(kind, order, dt, method, channels, options) -> tuple[list[str], list[float], float, dict]:
    if method not in METHODS:
        raise ValueError(f"method={method!r} is unknown; allowed: {', '.join(METHODS)}")
    if isinstance(channels, bool) or not isinstance(channels, (int, np.integer)) or channels < 1:
        raise ValueError(f"channels={channels!r} must be a positive integer")
    n = int(channels)
    kinds, orders = _as_list(kind), _as_list(order)
    for name, seq in (("kind", kinds), ("order", orders)):
        if seq is not None:
            if not seq or n not in (1, len(seq)):
                raise ValueError(f"{name} has {len(seq)} entries but {n} channels are implied (channels={channels})")
            n = len(seq)
    if kinds is not None and orders is not None and len(kinds) != len(orders):
        raise ValueError(f"kind has {len(kinds)} entries but order has {len(orders)}")
    kinds = kinds if kinds is not None else [kind] * n
    orders = orders if orders is not None else [order] * n
    for k in kinds:
        if k not in KINDS:
            raise ValueError(f"kind={k!r} is unknown; allowed: 'D' (Caputo derivative), 'I' (RL integral)")
    checked = []
    for a in orders:
        if isinstance(a, bool) or not isinstance(a, (int, float, np.integer, np.floating)):
            raise ValueError(f"order={a!r} must be a real number in (0, 1)")
        if not 0.0 < float(a) < 1.0:
            raise ValueError(f"order={a!r} is outside (0, 1)")
        checked.append(float(a))
    if isinstance(dt, bool) or not isinstance(dt, (int, float, np.integer, np.floating)):
        raise ValueError(f"dt={dt!r} must be a positive real number")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt={dt!r} must be finite and > 0")
    allowed = _OPTIONS[method]
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        names = ", ".join(allowed)
        raise ValueError(f"option(s) {', '.join(unknown)} not accepted by method={method!r}; allowed: {names}")
    opts = {**allowed, **options}
    if method == "sumexp":
        tol, horizon = opts["tol"], opts["horizon_s"]
        if not (isinstance(tol, (int, float)) and 1e-14 <= tol <= 1e-2):
            raise ValueError(f"tol={tol!r} is outside [1e-14, 1e-2]")
        if not (isinstance(horizon, (int, float)) and math.isfinite(horizon) and horizon > 10 * dt):
            raise ValueError(f"horizon_s={horizon!r} must be finite and > 10*dt = {10 * dt}")
    elif method == "oustaloup":
        n_ord, band = opts["n"], opts["band_rad_s"]
        if isinstance(n_ord, bool) or not isinstance(n_ord, (int, np.integer)) or not 1 <= n_ord <= 20:
            raise ValueError(f"n={n_ord!r} is outside the integers 1..20")
        try:
            wb, wh = (float(v) for v in band)
        except (TypeError, ValueError):
            raise ValueError(f"band_rad_s={band!r} must be a pair (w_low, w_high) in rad/s") from None
        if not (0 < wb < wh and math.isfinite(wh)):
            raise ValueError(f"band_rad_s={band!r} must satisfy 0 < w_low < w_high < inf")
        opts["band_rad_s"] = (wb, wh)
    else:
        mem = opts["memory_s"]
        if mem is not None and not (isinstance(mem, (int, float)) and math.isfinite(mem) and mem >= dt):
            raise ValueError(f"memory_s={mem!r} must be None (full memory) or a finite length >= dt = {dt} s")
    return kinds, checked, float(dt), opts


def make_operator(kind, order, dt, method="sumexp", channels=1, **options) -> FractionalOperator:
    """Streaming bank of fractional operators.

    ``kind`` ('D' or 'I') and ``order`` (in (0, 1)) are scalars or per-channel sequences; a sequence fixes
    the number of channels (``channels`` may then be left at 1 or must match). Options by method:
    sumexp: ``tol`` (kernel relative error, default 1e-10), ``horizon_s`` (history span kept to ``tol``,
    default 86400 s; older history fades); oustaloup: ``n`` (2n+1 poles/zeros, default 2),
    ``band_rad_s`` (default (0.02, 100)); gl: ``memory_s`` (None = full memory, growing cost).
    """
    kinds, orders, dt, opts = _validate(kind, order, dt, method, channels, options)
    if method == "gl":
        return grunwald.GLBank(kinds, orders, dt, opts["memory_s"])
    return sumexp.ExpBank(_designs(kinds, orders, dt, method, opts))


def _designs(kinds, orders, dt, method, opts) -> list[sumexp.Channel]:
    """The one-pole-recursion design of each (kind, order), one per distinct pair (sumexp, oustaloup)."""
    unique = {}
    for k, a in dict.fromkeys(zip(kinds, orders)):
        if method == "sumexp":
            unique[k, a] = sumexp.sumexp_channel(k, a, dt, opts["tol"], opts["horizon_s"])
        else:
            unique[k, a] = oustaloup.oustaloup_channel(k, a, dt, opts["n"], opts["band_rad_s"])
    return [unique[key] for key in zip(kinds, orders)]


def make_operator_sum(kind, order, channel, dt, method="sumexp", **options) -> OperatorSum:
    """Streaming bank of sums: ``y_c = sum_{i: channel[i] = c} op_i[x_i]``, ``op_i`` of ``kind[i]``, ``order[i]``.

    ``channel`` (a sequence of non-negative integers, every channel 0..max used) fixes the number of inputs;
    ``kind`` and ``order`` are scalars or per-input sequences; options as :func:`make_operator`. Each term gives
    the same values as its own :func:`make_operator` channel (to rounding); see :class:`OperatorSum` and
    :mod:`.sums`.
    """
    chans = _as_list(channel)
    if not chans or any(isinstance(c, bool) or not isinstance(c, (int, np.integer)) or c < 0 for c in chans):
        raise ValueError(f"channel={channel!r} must be a non-empty sequence of non-negative integers")
    chans = [int(c) for c in chans]
    missing = sorted(set(range(max(chans) + 1)) - set(chans))
    if missing:
        raise ValueError(f"channel={channel!r} leaves channel(s) {missing} without a term")
    for name, value in (("kind", kind), ("order", order)):
        seq = _as_list(value)
        if seq is not None and len(seq) != len(chans):
            raise ValueError(f"{name} has {len(seq)} entries but channel has {len(chans)} (one per input)")
    kinds, orders, dt, opts = _validate(kind, order, dt, method, len(chans), options)
    if method == "gl":
        return sums.GLSum(grunwald.GLBank(kinds, orders, dt, opts["memory_s"]), chans)
    return sums.ExpSum(_designs(kinds, orders, dt, method, opts), chans)


def apply(kind, order, signal, dt, method="sumexp", **options) -> np.ndarray:
    """The operator applied to a whole sampled signal, shape (n,) or (n, channels); same values as streaming."""
    x = np.asarray(signal, dtype=float)
    if x.ndim not in (1, 2):
        raise ValueError(f"signal has shape {x.shape}; expected (n,) or (n, channels)")
    if not np.all(np.isfinite(x)):
        raise ValueError("signal contains non-finite values")
    x2 = x.reshape(x.shape[0], -1)
    op = make_operator(kind, order, dt, method=method, channels=x2.shape[1], **options)
    if op.channels != x2.shape[1]:
        raise ValueError(f"signal has {x2.shape[1]} channels but kind/order describe {op.channels}")
    y = op.run(x2)
    return y.reshape(x.shape)
