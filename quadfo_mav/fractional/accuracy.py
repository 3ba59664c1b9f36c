"""Accuracy and cost table for docs/fractional.md: ``python -m quadfo_mav.fractional.accuracy`` prints markdown.

Relative error = max |y - y_ref| / max |y_ref| over the window, dt = 1 ms, 80 s (80,001 samples), against the
analytic references of :mod:`.reference`; Mittag-Leffler y = E_a(-t^a) is checked through D^a y = -y and
I^a y = 1 - y, over [0, 80] s and over [1, 80] s (the t^a start-up is unresolvable by sampled schemes).
"""

from __future__ import annotations

import itertools
import timeit

import numpy as np

from . import apply, make_operator, reference

DT = 1e-3
N = 80_001
ORDERS = (0.2, 0.4, 0.6, 0.8)
SIGNALS = ("t", "t^2", "sin t", "1-exp(-t)", "ML", "ML, t>=1s")
COLUMNS = {
    "sumexp (default)": ("sumexp", {}),
    "full-memory L1/trapezoid": (None, {}),
    "oustaloup (paper: N=2, 0.02-100 rad/s)": ("oustaloup", {}),
    "oustaloup N=6, 1e-4-1e3 rad/s": ("oustaloup", {"n": 6, "band_rad_s": (1e-4, 1e3)}),
    "gl full memory": ("gl", {}),
    "gl memory 10 s": ("gl", {"memory_s": 10.0}),
}


def cases(kind: str, a: float) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """signal name -> (input, reference, window mask)."""
    t = DT * np.arange(N)
    full = np.ones(N, dtype=bool)
    ml = reference.mittag_leffler_neg(a, t**a)
    ml_ref = -ml if kind == "D" else 1.0 - ml
    return {
        "t": (t, reference.power_law(kind, a, 1, t), full),
        "t^2": (t**2, reference.power_law(kind, a, 2, t), full),
        "sin t": (np.sin(t), reference.sine(kind, a, DT, N), full),
        "1-exp(-t)": (-np.expm1(-t), reference.one_minus_exp(kind, a, DT, N), full),
        "ML": (ml, ml_ref, full),
        "ML, t>=1s": (ml, ml_ref, t >= 1.0),
    }


def error_table() -> dict[tuple[str, float, str, str], float]:
    """(kind, a, signal, column) -> relative error."""
    out = {}
    for kind, a in itertools.product("DI", ORDERS):
        for sig, (x, ref, w) in cases(kind, a).items():
            for col, (method, opts) in COLUMNS.items():
                if method is None:
                    y = reference.product_integration(kind, a, x, DT)
                else:
                    y = apply(kind, a, x, DT, method=method, **opts)
                out[kind, a, sig, col] = float(np.max(np.abs(y[w] - ref[w])) / np.max(np.abs(ref[w])))
    return out


def step_cost_us(method: str, channels: int, **options) -> float:
    """Best-of-7 mean time of one ``step`` on a mixed I/D bank fed random samples, in microseconds."""
    kinds = (["I", "I", "I", "D", "D", "D"] * ((channels + 5) // 6))[:channels]
    orders = ([0.4, 0.4, 0.4, 0.6, 0.6, 0.6] * ((channels + 5) // 6))[:channels]
    op = make_operator(kinds, orders, DT, method=method, **options)
    samples = itertools.cycle(list(np.random.default_rng(0).standard_normal((997, channels))))
    for _ in range(20_000):  # fill the history (GL short memory: 10 s is 10,001 taps)
        op.step(next(samples))
    reps = 20_000
    return min(timeit.repeat(lambda: op.step(next(samples)), number=reps, repeat=7)) / reps * 1e6


def markdown() -> str:
    errs = error_table()
    cols = list(COLUMNS)
    lines = ["| kind | a | signal | " + " | ".join(cols) + " |", "|---|---|---|" + "---|" * len(cols)]
    for kind, a in itertools.product("DI", ORDERS):
        for sig in SIGNALS:
            cells = " | ".join(f"{errs[kind, a, sig, c]:.1e}" for c in cols)
            lines.append(f"| {kind} | {a} | {sig} | {cells} |")
    lines += ["", "| method | 6-channel bank (us/step) | 24-channel bank (us/step) |", "|---|---|---|"]
    for label, method, opts in (
        ("sumexp", "sumexp", {}),
        ("oustaloup N=2", "oustaloup", {}),
        ("gl memory 1 s", "gl", {"memory_s": 1.0}),
        ("gl memory 10 s", "gl", {"memory_s": 10.0}),
    ):
        lines.append(f"| {label} | {step_cost_us(method, 6, **opts):.1f} | {step_cost_us(method, 24, **opts):.1f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown())
