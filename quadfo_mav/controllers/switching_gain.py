"""Switching gains from the disturbance profile: ``h: auto`` of PTFSMC (SPEC §5) and ``k: auto`` of PTTSMM.

PTFSMC's reaching condition is ``h ≥ sup |D^(1−α) d|`` (the closed loop is
``σ̇ = −Φs(σ) − h sign σ + D^(1−α) d``); PTTSMM's is ``k ≥ sup |d|``. ``auto`` computes that supremum for the
configured disturbance profile over the scenario's duration and multiplies it by a margin (default 1.2).

How the supremum is computed (PTFSMC): the profile ``disturbance(t) -> (dx, dy, dz, dφ, dθ, dψ)`` is sampled at
the controller's step, preceded by one zero sample (the plant is undisturbed before t = 0, while the
controller's operators start at t = 0 with zero history, so a disturbance already present at t = 0 is a jump
the controller sees like any later one), and ``D^(1−α)`` is applied with the *same* fractional method and
step as the controller's, channel by channel with each loop's α. The maximum of |result| per channel is the
bound.

Read the values with care: at a jump Δ of ``d`` the continuous ``D^(1−α) d`` has an integrable singularity
``Δ·t^(α−1)/Γ(α)``, so its supremum is infinite and the sampled one grows like ``Δ·dt^(α−1)`` as the step
shrinks (about 60–70·Δ at 1 ms and α = 0.4 with the accurate method; the band-limited Oustaloup filter gives
about half). For a piecewise profile such as the paper's eq. 50 the jumps, not the smooth parts, set ``h``,
and no finite h satisfies the reaching condition right after a jump.

``exclude_after_jump_s`` > 0 leaves the first seconds after each jump out of the supremum, channel by
channel. A jump is a change faster than ``JUMP_RATE`` (100 units per second) between two samples of the
profile on a grid of ``JUMP_GRID_S`` (1 ms; the controller's step if finer), i.e. a change of more than 0.1
within 1 ms: the paper's jumps are ≥ 0.2, its smooth parts change at ≤ 0.6 units/s. Detection runs on that
fixed grid, not on the controller's step, so a 4 ms or 20 ms controller finds the same jumps (on its own
grid a jump of 0.3 over 4 ms is only 75 units/s). The gain then bounds
``|D^(1−α) d|`` everywhere except in those windows, so the reaching condition holds again once each window
has passed, and the singular, step-size-dependent spike no longer sets the gain.
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from ..fractional import apply

__all__ = ["Disturbance", "JUMP_RATE", "JUMP_GRID_S", "jump_mask", "jump_times", "sample_disturbance",
           "fractional_switching_gain", "switching_gain_sup"]

Disturbance = Callable[[float], Sequence[float]]
"""``disturbance(t_s) -> (dx, dy, dz, dφ, dθ, dψ)``: accelerations in m/s² (NWU) and rad/s²."""


def sample_disturbance(disturbance: Disturbance, dt_s: float, duration_s: float) -> np.ndarray:
    """The profile at ``t = k·dt`` for ``k = 0 .. round(duration/dt)``, shape (n, 6), read-only.

    Remembered for the last few profiles of a bound method (``Scenario.disturbance``): a tuning run designs
    every gain set for the same nominal scenario, and sampling an 80 s profile point by point cost 0.6 s per
    design, 85 % of a compiled evaluation (cProfile, 18 Dec 2026). Any other callable is sampled every time."""
    owner = getattr(disturbance, "__self__", None)
    key = None if owner is None else (id(owner), getattr(disturbance, "__func__", None), float(dt_s),
                                      float(duration_s))
    hit = _SAMPLED.get(key) if key is not None else None
    if hit is not None and hit[0] is owner:
        return hit[1]
    n = int(round(duration_s / dt_s)) + 1
    out = np.empty((n, 6))
    for k in range(n):
        out[k] = disturbance(k * dt_s)
    if not np.all(np.isfinite(out)):
        raise ValueError("the disturbance profile returned non-finite values")
    out.setflags(write=False)
    if key is not None:
        if len(_SAMPLED) >= 8:
            _SAMPLED.pop(next(iter(_SAMPLED)))
        _SAMPLED[key] = (owner, out)  # holding the owner keeps its id from being reused
    return out


_SAMPLED: dict = {}
"""(id of the profile's owner, function, dt, duration) -> (owner, samples): :func:`sample_disturbance`'s memory."""


JUMP_RATE = 100.0
JUMP_GRID_S = 1e-3


def jump_mask(d: np.ndarray, dt_s: float, window_s: float) -> np.ndarray:
    """Boolean (n, channels): True for samples within ``window_s`` after a jump of that channel, for samples
    ``d`` on a grid of ``dt_s`` that is itself fine enough to detect jumps (see :func:`jump_times`)."""
    n = d.shape[0]
    mask = np.zeros(d.shape, dtype=bool)
    if window_s <= 0.0 or n < 2:
        return mask
    w = max(1, int(round(window_s / dt_s)))
    jumps = np.abs(np.diff(d, axis=0)) > JUMP_RATE * dt_s  # row k: change from sample k to k+1
    for c in range(d.shape[1]):
        for k in np.flatnonzero(jumps[:, c]):
            mask[k + 1 : k + 1 + w, c] = True
    return mask


def jump_times(disturbance: Disturbance, duration_s: float, dt_s: float,
               samples: np.ndarray | None = None) -> list[list[float]]:
    """Per channel, the times (s) at which the profile jumps (module docstring), the undisturbed history
    before t = 0 included: a sample pair ``t − δ, t`` with ``|Δd| > JUMP_RATE·δ`` on the grid
    ``δ = min(dt_s, JUMP_GRID_S)``; the jump is placed at ``t``. ``samples``: the profile already sampled at
    ``dt_s`` (used when ``dt_s`` is the detection grid)."""
    delta = min(dt_s, JUMP_GRID_S)
    d = samples if samples is not None and delta == dt_s else sample_disturbance(disturbance, delta, duration_s)
    d = np.vstack([np.zeros((1, d.shape[1])), d])
    big = np.abs(np.diff(d, axis=0)) > JUMP_RATE * delta  # row k: change into sample k (time k·δ)
    return [(np.flatnonzero(big[:, c]) * delta).tolist() for c in range(d.shape[1])]


def fractional_switching_gain(disturbance: Disturbance, duration_s: float, dt_s: float,
                              alpha_position: float, alpha_attitude: float, method: str,
                              margin: float = 1.2, samples: np.ndarray | None = None,
                              exclude_after_jump_s: tuple[float, float] = (0.0, 0.0),
                              options: dict | None = None) -> tuple[float, ...]:
    """``margin · max_t |D^(1−α) d_i(t)|`` for the six channels x, y, z, φ, θ, ψ (module docstring).

    ``exclude_after_jump_s``: (position, attitude) windows left out after each jump (0: plain supremum).
    ``options``: the controller's ``make_operator`` options for ``method``.
    """
    raw = sample_disturbance(disturbance, dt_s, duration_s) if samples is None else samples
    d = np.vstack([np.zeros((1, 6)), raw])
    t = (np.arange(d.shape[0]) - 1) * dt_s  # the prepended zero sample is at t = −dt
    jumps = jump_times(disturbance, duration_s, dt_s, raw) if max(exclude_after_jump_s) > 0.0 else [[]] * 6
    out = []
    for cols, alpha, window in (((0, 1, 2), alpha_position, exclude_after_jump_s[0]),
                                ((3, 4, 5), alpha_attitude, exclude_after_jump_s[1])):
        y = np.abs(apply("D", 1.0 - alpha, d[:, cols], dt_s, method=method, **(options or {})))
        if window > 0.0:
            for j, c in enumerate(cols):
                for tj in jumps[c]:  # controller samples from the first one at or after the jump, for window s
                    y[(t >= tj - 1e-9 * dt_s) & (t < tj + window), j] = 0.0
        out.extend((margin * np.max(y, axis=0)).tolist())
    return tuple(out)


def switching_gain_sup(disturbance: Disturbance, duration_s: float, dt_s: float,
                       margin: float = 1.2, samples: np.ndarray | None = None) -> tuple[float, ...]:
    """``margin · max_t |d_i(t)|`` for the six channels (PTTSMM's ``k: auto``)."""
    d = sample_disturbance(disturbance, dt_s, duration_s) if samples is None else samples
    return tuple((margin * np.max(np.abs(d), axis=0)).tolist())
