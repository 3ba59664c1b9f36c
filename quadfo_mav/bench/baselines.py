"""The same Caputo derivative computed by other Python packages (the optional ``bench`` extra), measured in
the same run as ours, reported as µs per sample and as a ratio to our accurate default.

The operator compared: ``D^0.6`` of ``x(t) = t^2`` at 1 kHz, one channel (one of the 24 channels of
:mod:`.fractional`; x(0) = 0, so the Caputo and Riemann-Liouville derivatives coincide), evaluated at the
newest sample t = T with the history [0, T].

- ``differint``: ``differint.differint.CaputoL1point(alpha, f_values, 0, T, N + 1)`` returns the L1
  approximation of the Caputo derivative at the end point from the whole array of samples: one call per new
  sample, O(N) work. It is the same L1 scheme as our ``sumexp`` (which only compresses its history kernel),
  so the two must agree to the kernel tolerance; the accuracy of both is reported.
- ``fotf``: ``fotf.fode_sol9(a=[1], na=[0], b=[1], nb=[alpha], u, t, p=2)`` solves ``y = D^alpha u`` (Lubich's
  second-order Grünwald-type weights, Riemann-Liouville sense) over the whole grid: it has no streaming
  form, so one new sample costs one call over the history, O(N^2) work. (Its ``FOTF`` class reaches the same
  routine through ``forced_response``, which treats ``num`` as the left-hand side: ``FOTF(num=(1,),
  nnum=(0,), den=(1,), nden=(alpha,))`` prints as ``1/s^alpha`` but computes ``D^alpha``.)

A package that is missing or cannot compute the operator is reported as "not measured" with the reason.

The ratio is ``baseline µs per sample / ours µs per sample per channel`` at the same history; ours is the
24-channel figure of :mod:`.fractional` (the way the controller uses it); the single-channel figure and its
ratio are in the details.
"""
from __future__ import annotations

import importlib
import math
import sys

import numpy as np

from . import fractional as F
from .timing import items_for, time_blocks

ORDER = 0.6
BETA = 2.0
SPEC_1CH = (("D", ORDER, BETA),)


def _reason_missing(package: str, err: Exception) -> str:
    if package == "fotf" and sys.version_info < (3, 12):
        return (f"fotf is not installed ({type(err).__name__}: {err}); its only release, fotf 0.1.0, requires "
                f"Python >= 3.12 and this is Python {sys.version.split()[0]}, so the 'bench' extra cannot "
                "be installed here")
    return f"{package} is not installed ({type(err).__name__}: {err}); install the 'bench' extra"


def _load(package: str):
    try:
        return importlib.import_module(package), None
    except Exception as e:  # ImportError, or a broken install raising anything on import
        return None, _reason_missing(package, e)


def _differint_caller(mod, history_s: float):
    L1 = mod.CaputoL1point
    n = int(round(history_s * F.RATE_HZ)) + 1
    f = np.arange(n) * F.DT
    f = f**BETA
    end = (n - 1) * F.DT
    return (lambda: L1(ORDER, f, 0.0, end, n)), n


def _fotf_caller(mod, history_s: float):
    sol = mod.fode_sol9
    n = int(round(history_s * F.RATE_HZ)) + 1
    t = np.arange(n) * F.DT
    u = t**BETA
    a, na, b, nb = np.array([1.0]), np.array([0.0]), np.array([1.0]), np.array([ORDER])
    return (lambda: float(sol(a, na, b, nb, u, t, 2)[-1])), n


PACKAGES = {
    "differint": ("differint.differint", _differint_caller, "differint.differint.CaputoL1point (L1, O(N) per sample)"),
    "fotf": ("fotf", _fotf_caller, "fotf.fode_sol9 (Lubich order-2 GL over the whole grid, O(N^2) per sample)"),
}

MAX_SLOW_REPEATS = 3
"""Repeats for a baseline call that takes over a second (fotf at long histories), so the run ends."""


def _ours(ctx: dict, history_s: float, repeats: int, spec, key: str):
    store = ctx.setdefault("fractional", {})
    if key == "sumexp" and ("sumexp", history_s) in store:
        return store[("sumexp", history_s)]
    cache = ctx.setdefault("baseline_ours", {})
    if (key, history_s) not in cache:
        cache[(key, history_s)] = F.measure("sumexp", history_s, repeats, spec=spec)
    return cache[(key, history_s)]


def run(ctx: dict, histories: tuple[float, ...], repeats: int, quick: bool) -> dict:
    figures: dict = {}
    details: dict = {
        "what": f"D^{ORDER} of t^{BETA:g} at 1 kHz, value at the newest sample t = T from the history [0, T]; "
                "ratio = baseline µs per sample / ours (sumexp) µs per sample per channel at the same T",
        "packages": {},
    }
    longest = max(histories)
    target_s = 0.005 if quick else 0.02
    for name, (modname, make_caller, how) in PACKAGES.items():
        mod, reason = _load(modname)
        if mod is None:
            figures[name] = {"not_measured": reason}
            continue
        by_h: dict = {}
        try:
            for h in histories:
                call, n = make_caller(mod, h)
                value = float(call())  # untimed first call (numba compiles here); its value is the result
                single = time_blocks(call, 1, 1, "probe", warmup=0).wall_s[0]
                items = 1 if single >= target_s else items_for(
                    lambda k: (lambda: [call() for _ in range(k)]), target_s, start=max(1, int(target_s / single / 2)))
                reps = min(repeats, MAX_SLOW_REPEATS) if single > 1.0 else repeats
                timing = time_blocks(lambda: [call() for _ in range(items)], items, reps,
                                     f"{name}: one new sample of D^{ORDER} with {h:g} s of 1 kHz history", warmup=0)
                ref = float(F.reference("D", ORDER, BETA, np.array([(n - 1) * F.DT]))[0])
                ours24 = _ours(ctx, h, repeats, F.CHANNEL_SPEC, "sumexp")
                ours1 = _ours(ctx, h, repeats, SPEC_1CH, "sumexp_1ch")
                ours_err = None
                if ours1.accuracy is not None:
                    ours_err = ours1.accuracy["D"]["rel_err_at_t"]
                rec = timing.summary()
                base_us = timing.median_us
                ours24_us = float(f"{ours24.timing.median_us:.4g}")
                ours1_us = float(f"{ours1.timing.median_us:.4g}")
                base_us = float(f"{base_us:.4g}")
                rec.update({
                    "how": how,
                    "history_samples": n,
                    "value_at_t": value,
                    "reference_at_t": ref,
                    "rel_err_at_t": F._sig(abs(value - ref) / abs(ref)) if math.isfinite(value) else None,
                    "ours_sumexp_1ch_rel_err_at_t": ours_err,
                    "ours_us_per_sample_24ch": ours24_us,
                    "ours_us_per_sample_1ch": ours1_us,
                    "ratio_vs_24ch": base_us / ours24_us,
                    "ratio_vs_1ch": base_us / ours1_us,
                })
                by_h[F.history_label(h)] = rec
        except Exception as e:  # a package that cannot compute it says so; no figure
            figures[name] = {"not_measured": f"{name} failed: {type(e).__name__}: {e}"}
            details["packages"][name] = {"how": how, "error": repr(e)}
            continue
        top = by_h[F.history_label(longest)]
        us = float(f"{top['wall']['median']:.4g}")
        figures[name] = {
            "us_per_sample": us,
            "vs_us_per_sample": top["ours_us_per_sample_24ch"],
            "vs": "sumexp (24-channel bank, per channel)",
            "ratio": us / top["ours_us_per_sample_24ch"],
            "history_s": longest,
        }
        details["packages"][name] = {"how": how, "by_history": by_h}
    return {"baselines": figures, "details": details}
