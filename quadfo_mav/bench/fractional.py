"""µs per sample per channel of each fractional method, at a given length of history, with its accuracy.

What is measured: a bank of 24 channels (the controller runs about that many operators per tick) built by
:func:`quadfo_mav.fractional.make_operator` at 1 kHz, fed one sample per ``step``. The bank mixes both
kinds and all four orders of the accuracy tests, on power-law inputs whose fractional derivative and
integral are known in closed form (SPEC §4)::

    channel = (kind, order, beta) for kind in (D, I), order in (0.2, 0.4, 0.6, 0.8), beta in (0.5, 1, 2)
    x(t) = t^beta,  D^a t^b = G(b+1)/G(b+1-a) t^(b-a),  I^a t^b = G(b+1)/G(b+1+a) t^(b+a)

The operator is first streamed from t = 0 up to the history length T (untimed: that is how it gets its
history; for full-memory GL it is also the only way), then ``items`` further steps are timed per repeat.
Short histories are re-streamed from zero before every repeat, so every repeat measures the same window;
long ones are streamed once and the repeats follow one another (the window they cover is reported). The
figure is the per-step time divided by the number of channels.

Accuracy is read at t = T from the streamed output: the relative error ``|y(T) - ref(T)| / |ref(T)|`` (the
worst channel of each kind), and the error relative to the reference's peak over (0, T] (the measure of the
control-core tests), over the channels whose reference is bounded near t = 0 (not D^a t^b with b < a).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .timing import Timing

RATE_HZ = 1000.0
DT = 1.0 / RATE_HZ
KINDS = ("D", "I")
ORDERS = (0.2, 0.4, 0.6, 0.8)
BETAS = (0.5, 1.0, 2.0)
CHANNEL_SPEC = tuple((k, a, b) for k in KINDS for a in ORDERS for b in BETAS)  # 24 channels
GL_SHORT_MEMORY_S = 1.0
"""Memory length of the short-memory GL variant measured here (s)."""

VARIANTS: dict[str, tuple[str, dict]] = {
    "sumexp": ("sumexp", {}),
    "oustaloup": ("oustaloup", {}),
    "gl_short": ("gl", {"memory_s": GL_SHORT_MEMORY_S}),
    "gl_full": ("gl", {"memory_s": None}),
}
"""Bench name → (method, options) of :func:`make_operator`. ``sumexp`` is the accurate default."""

MAX_HISTORY_S = {"gl_full": 10.0}
"""Longest history a variant is measured at: full-memory GL costs O(N) per step, so streaming 80 s of it
takes O(N^2) (two minutes here); at 10 s it is measured, not extrapolated, and its table row says 10 s."""

REWARM_LIMIT_SAMPLES = 5000
"""Histories up to this many samples are re-streamed before every repeat; longer ones are streamed once."""


def reference(kind: str, order: float, beta: float, t: np.ndarray) -> np.ndarray:
    """Closed-form D^order or I^order of t^beta (zero initial history), at times t > 0."""
    if kind == "D":
        return math.gamma(beta + 1.0) / math.gamma(beta + 1.0 - order) * t ** (beta - order)
    return math.gamma(beta + 1.0) / math.gamma(beta + 1.0 + order) * t ** (beta + order)


def inputs(n: int, spec=CHANNEL_SPEC, dt: float = DT) -> np.ndarray:
    """Samples x_j(t_i) = t_i^beta_j, i = 0..n-1, shape (n, channels)."""
    t = np.arange(n) * dt
    return np.stack([t ** b for _, _, b in spec], axis=1)


def accuracy(y: np.ndarray, spec=CHANNEL_SPEC, dt: float = DT) -> dict:
    """Errors of the streamed outputs y (n, channels), samples 0..n-1, against the closed forms, by kind."""
    n = y.shape[0]
    t = np.arange(1, n) * dt
    out: dict = {}
    for kind in KINDS:
        worst_pt, worst_win, at_pt, at_win = -1.0, -1.0, None, None
        for j, (k, a, b) in enumerate(spec):
            if k != kind:
                continue
            ref = reference(k, a, b, t)
            err = np.abs(y[1:, j] - ref)
            pt = float(err[-1] / abs(ref[-1]))
            if pt > worst_pt:
                worst_pt, at_pt = pt, {"order": a, "beta": b}
            if k == "D" and b < a:  # reference singular at t = 0: no peak to measure against
                continue
            win = float(err.max() / np.abs(ref).max())
            if win > worst_win:
                worst_win, at_win = win, {"order": a, "beta": b}
        out[kind] = {
            "rel_err_at_t": _sig(worst_pt),
            "worst_channel_at_t": at_pt,
            "rel_err_window_peak": _sig(worst_win),
            "worst_channel_window": at_win,
        }
    return out


def _sig(x: float) -> float:
    return float(f"{x:.3g}")


@dataclass
class Measured:
    timing: Timing
    history_s: tuple[float, float]
    accuracy: dict | None
    channels: int
    build_s: float
    stream_s: float


def measure(variant: str, history_s: float, repeats: int, items: int = 100,
            spec=CHANNEL_SPEC, check_accuracy: bool = True) -> Measured:
    """Per-channel cost of one step of ``variant`` after ``history_s`` of 1 kHz history (see module doc)."""
    from quadfo_mav.fractional import make_operator

    method, options = VARIANTS[variant]
    kinds = [k for k, _, _ in spec]
    orders = [a for _, a, _ in spec]
    nch = len(spec)
    t0 = time.perf_counter()
    op = make_operator(kinds if nch > 1 else kinds[0], orders if nch > 1 else orders[0], DT,
                       method=method, channels=nch, **options)
    build_s = time.perf_counter() - t0
    n_hist = int(round(history_s * RATE_HZ)) + 1  # samples t_0 .. t_N with t_N = history_s
    rewarm = n_hist <= REWARM_LIMIT_SAMPLES
    n_total = n_hist + items * (1 if rewarm else repeats + 1)
    x = inputs(n_total, spec)
    rows = list(x) if nch > 1 else [float(v) for v in x[:, 0]]
    step = op.step

    def stream_history(record: bool) -> np.ndarray | None:
        op.reset()
        if not record:
            for i in range(n_hist):
                step(rows[i])
            return None
        y = np.empty((n_hist, nch))
        for i in range(n_hist):
            y[i] = step(rows[i])
        return y

    pc, tt = time.perf_counter, time.thread_time
    t0 = pc()
    y = stream_history(check_accuracy)
    stream_s = pc() - t0
    acc = accuracy(y, spec) if y is not None else None
    wall, cpu = [], []
    cursor = n_hist
    if not rewarm:  # one untimed block to settle caches, then the timed blocks back to back
        for i in range(cursor, cursor + items):
            step(rows[i])
        cursor += items
    for r in range(repeats):
        if rewarm and r > 0:
            stream_history(False)
        start = n_hist if rewarm else cursor
        c0, w0 = tt(), pc()
        for i in range(start, start + items):
            step(rows[i])
        w1, c1 = pc(), tt()
        wall.append(w1 - w0)
        cpu.append(c1 - c0)
        if not rewarm:
            cursor += items
    span_end = (n_hist + items - 1) * DT if rewarm else (cursor - 1) * DT
    timing = Timing([w / nch for w in wall], [c / nch for c in cpu], items,
                    f"{variant}: one step of a {nch}-channel bank, per channel, 1 kHz, history {history_s:g} s")
    return Measured(timing, (round(history_s, 6), round(span_end, 6)), acc, nch, build_s, stream_s)


def history_label(history_s: float) -> str:
    return f"{history_s:g}s"


def run(ctx: dict, histories: tuple[float, ...], repeats: int, variants=tuple(VARIANTS)) -> dict:
    """The fractional section: figures at the longest history, every history in details."""
    figures: dict = {}
    errors: dict = {}
    details: dict = {
        "what": "µs per sample per channel, 24-channel bank (kinds D and I, orders 0.2-0.8), 1 kHz; "
                "headline figure at the longest history",
        "channels": [{"kind": k, "order": a, "beta": b} for k, a, b in CHANNEL_SPEC],
        "input": "x(t) = t^beta per channel; reference: closed-form power-law D^a, I^a (SPEC §4)",
        "methods": {},
    }
    store = ctx.setdefault("fractional", {})
    for v in variants:
        method, options = VARIANTS[v]
        per_h: dict = {}
        hs = sorted({min(h, MAX_HISTORY_S.get(v, h)) for h in histories})
        for h in hs:
            m = measure(v, h, repeats)
            store[(v, h)] = m
            rec = m.timing.summary()
            rec["history_window_s"] = list(m.history_s)
            rec["accuracy"] = m.accuracy
            rec["build_s"] = round(m.build_s, 4)
            rec["stream_history_s"] = round(m.stream_s, 3)
            per_h[history_label(h)] = rec
        longest = max(hs)
        figures[v] = _sig4(store[(v, longest)].timing.median_us)
        acc = store[(v, longest)].accuracy or {}
        errors[v] = {kind: a["rel_err_at_t"] for kind, a in acc.items()}
        details["methods"][v] = {"method": method, "options": {k: v2 for k, v2 in options.items()},
                                 "headline_history_s": longest, "by_history": per_h}
    ctx["fractional_histories"] = histories
    return {"fractional_us_per_sample": figures, "fractional_rel_err": errors, "details": details}


def _sig4(x: float) -> float:
    return float(f"{x:.4g}")
