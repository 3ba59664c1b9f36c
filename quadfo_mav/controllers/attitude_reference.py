"""Attitude references with their derivatives for the attitude loop (SPEC §3): a second-order command filter.

The position loop's thrust-vector step (``thrust_vector.py``) produces raw roll/pitch references φd, θd that
jump whenever a position reference steps. The attitude laws need ``φ̇d, φ̈d, θ̇d, θ̈d``; differencing the raw
signal would put a 1/dt spike (and a 1/dt² one in φ̈d) into the torques. Instead each raw reference ``u``
drives the filter (Farrell et al.'s command filter, "Command filtered backstepping", IEEE TAC 2009)

    ẍf = sat_A( ωn² (u − xf) − 2 ζ ωn ẋf ),   |ẋf| ≤ V

and the attitude loop tracks ``xf``. ``ẋf`` is a state of the filter and ``ẍf`` is the acceleration it applies,
so all three are exact and mutually consistent (no differencing); the limits ``A`` (rad/s²) and ``V`` (rad/s)
keep the feed-forward ``φ̈d`` within what the rotors can produce: without them a 0.6 rad tilt step through a
filter of ωn = 50 rad/s would ask for 1500 rad/s², ten times the vehicle's roll authority.

Discretisation: the acceleration is held over each step, ``xf += ẋf dt + ½ ẍf dt²``, ``ẋf += ẍf dt`` (the
held acceleration is reduced when needed so that ``|ẋf|`` ends the step at most ``V``). The reported ``(xf, ẋf,
ẍf)`` are then the exact value, slope and curvature of the piecewise-quadratic reference the filter
produces. This is stable and close to the continuous filter for ``ωn·dt ≪ 1``; for longer controller steps
(``ωn·dt > 0.05``, e.g. a 50 Hz offboard loop) each step is split into equal sub-steps of at most
``0.05/ωn`` and the acceleration reported is that of the first sub-step.
:meth:`CommandFilter.update` returns the filter at the current tick with the acceleration computed from the
new input, then advances; the reference lags the raw command by about ``2ζ/ωn`` (at ζ = 1) plus one step.
Because the reference at a tick depends on earlier inputs only, a controller can read it (:meth:`peek2`)
before its position loop has produced this tick's input, and supply the input afterwards
(:meth:`advance2`). The filter starts at rest on its first call (and after :meth:`reset`): at the value
given to :meth:`peek2` (the controllers pass the vehicle's measured roll and pitch, so the attitude loop
starts with zero error) or at the first input of :meth:`update`/:meth:`update2`.
"""
from __future__ import annotations

import math

__all__ = ["CommandFilter"]


class CommandFilter:
    """A bank of identical rate- and acceleration-limited second-order command filters (plain floats)."""

    def __init__(self, dt_s: float, natural_frequency_rad_s: float, damping: float, channels: int = 2,
                 rate_max: float = float("inf"), acc_max: float = float("inf")):
        if not (dt_s > 0.0 and natural_frequency_rad_s > 0.0 and damping > 0.0 and rate_max > 0.0
                and acc_max > 0.0):
            raise ValueError("dt_s, natural_frequency_rad_s, damping, rate_max and acc_max must be > 0")
        w, z = natural_frequency_rad_s, damping
        self._sub = max(1, math.ceil(w * dt_s / 0.05 - 1e-9))
        self._h = dt_s / self._sub
        self._w2, self._k2 = w * w, 2.0 * z * w
        self.dt_s = dt_s
        self.natural_frequency_rad_s, self.damping = w, z
        self.rate_max, self.acc_max = rate_max, acc_max
        self.channels = channels
        self.reset()

    def reset(self) -> None:
        self._x = [0.0] * self.channels
        self._v = [0.0] * self.channels
        self._started = False

    def _one(self, i: int, u: float) -> tuple[float, float, float]:
        x0, v0 = x, v = self._x[i], self._v[i]
        dt, amax, vmax = self._h, self.acc_max, self.rate_max
        first = 0.0
        for k in range(self._sub):
            a = self._w2 * (u - x) - self._k2 * v
            a = a if -amax < a < amax else (amax if a > 0.0 else -amax)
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
                first = a
        self._x[i] = x
        self._v[i] = v
        return x0, v0, first

    def update(self, u: list[float] | tuple[float, ...]) -> tuple[list[float], list[float], list[float]]:
        """``(xf, ẋf, ẍf)`` per channel at this tick for the raw inputs ``u``; then advance one step."""
        if not self._started:
            self._x[:] = u
            self._started = True
        out = [self._one(i, ui) for i, ui in enumerate(u)]
        return [o[0] for o in out], [o[1] for o in out], [o[2] for o in out]

    def peek2(self, u0: float, u1: float) -> tuple[float, float, float, float]:
        """Two-channel: ``(x0, ẋ0, x1, ẋ1)`` at this tick, before this tick's input is known.

        They depend on inputs up to the previous tick only; ``u0, u1`` serve only to start the filter at
        rest on the first call (pass the best available guess). Follow with :meth:`advance2`.
        """
        if not self._started:
            self._x[0], self._x[1] = u0, u1
            self._started = True
        return self._x[0], self._v[0], self._x[1], self._v[1]

    def advance2(self, u0: float, u1: float) -> tuple[float, float]:
        """Two-channel: ``(ẍ0, ẍ1)`` for this tick's inputs; then advance (after :meth:`peek2`)."""
        return self._one(0, u0)[2], self._one(1, u1)[2]

    def update2(self, u0: float, u1: float) -> tuple[float, float, float, float, float, float]:
        """Two-channel fast path: ``(x0, ẋ0, ẍ0, x1, ẋ1, ẍ1)``, the same as :meth:`update`."""
        if not self._started:
            self._x[0], self._x[1] = u0, u1
            self._started = True
        return self._one(0, u0) + self._one(1, u1)
