"""Grünwald-Letnikov operators with optional short memory (Podlubny's short-memory principle).

``D^a f(t_n) ~ dt^-a sum_{j=0}^{L-1} g_j(a) f_{n-j}``, ``g_j(a) = (-1)^j binom(a, j)``, applied to x - x(0)
(Caputo start). ``I^a f(t_n) ~ dt^a sum_j g_j(-a) f_{n-j}``: the integral's weights are the derivative's with
a -> -a, i.e. ``g_j(-a) = Gamma(j + a)/(Gamma(a) j!) > 0`` (reusing the derivative's weights, which sum to
~0, would return a derivative). First-order accurate; L = memory_s/dt + 1 taps (all samples when None).
"""

from __future__ import annotations

import numpy as np

_FULL_CAPACITY = 1024


def weights(kind: str, order: float, count: int) -> np.ndarray:
    """The first ``count`` GL weights g_j(a) for 'D', g_j(-a) for 'I' (recursion g_j = g_{j-1}(1 - (b+1)/j))."""
    b = order if kind == "D" else -order
    g = np.empty(count)
    g[0] = 1.0
    if count > 1:
        g[1:] = np.cumprod(1.0 - (b + 1.0) / np.arange(1, count))
    return g


class GLBank:
    """Streaming GL bank; a ring buffer written twice so the window is one contiguous slice.

    Stepped as ``history()`` (every tap but the newest), ``gain`` (the newest tap's weight) and ``commit(x)``,
    the split of :mod:`.sums`; ``step`` is those three.
    """

    def __init__(self, kinds: list[str], orders: list[float], dt: float, memory_s: float | None):
        self.channels = len(kinds)
        self._kinds, self._orders = list(kinds), list(orders)
        self._scale = np.array([dt**-a if k == "D" else dt**a for k, a in zip(kinds, orders)])
        self._caputo = np.array([k == "D" for k in kinds])
        self._taps = None if memory_s is None else int(round(memory_s / dt)) + 1
        # gain on x_n (weight g_0 = 1 times the scale); on the first sample a Caputo channel sees x_0 - x_0 = 0
        self._running_gain = tuple(self._scale.tolist())
        self._start_gain = tuple(0.0 if c else g for c, g in zip(self._caputo, self._running_gain))
        self.reset()

    def _alloc(self, length: int) -> None:
        g = np.array([weights(k, a, length) for k, a in zip(self._kinds, self._orders)])
        g *= self._scale[:, None]
        if self._taps is None:
            self._w = g  # full memory: chronological buffer, weights read backwards
            self._buf = np.zeros((self.channels, length))
        else:
            self._w = np.ascontiguousarray(g[:, ::-1])  # oldest tap first, matching the window order
            self._buf = np.zeros((self.channels, 2 * length))

    def reset(self) -> None:
        """Forget all history."""
        self._alloc(self._taps or _FULL_CAPACITY)
        self._x0 = np.zeros(self.channels)
        self._n = 0
        self.gain = self._start_gain

    def history(self) -> np.ndarray:
        """The part of y_n fixed by the samples before x_n: every tap but the newest, minus its weight times
        x(0) for Caputo channels (a new array, shape (channels,))."""
        n = self._n
        if n == 0:
            return np.zeros(self.channels)
        if self._taps is None:
            h = np.einsum("ij,ij->i", self._w[:, n:0:-1], self._buf[:, :n])
        else:
            q = n % self._taps
            h = np.einsum("ij,ij->i", self._w[:, :-1], self._buf[:, q + 1 : q + self._taps])
        h -= self._scale * self._x0
        return h

    def commit(self, x) -> None:
        """Feed x(t_n) and advance one step."""
        n = self._n
        if n == 0:
            np.multiply(x, self._caputo, out=self._x0)
            self.gain = self._running_gain
        f = np.subtract(x, self._x0)
        self._n += 1
        if self._taps is None:
            self._buf[:, n] = f
            if n + 1 == self._buf.shape[1]:  # full memory grows (amortised doubling): history needs w_(n+1)
                old = self._buf
                self._alloc(2 * (n + 1))
                self._buf[:, : n + 1] = old
            return
        q = n % self._taps
        self._buf[:, q] = f
        self._buf[:, q + self._taps] = f

    def step(self, x) -> np.ndarray:
        """Feed x(t_n); return the GL sum at t_n: ``history() + gain * x_n``, then ``commit``."""
        y = self.history()
        y += np.multiply(self.gain, x)
        self.commit(x)
        return y

    def run(self, x: np.ndarray) -> np.ndarray:
        """Whole signal (n, channels) from zero state, by FFT convolution per distinct (kind, order)."""
        from scipy.signal import oaconvolve  # lazy: streaming users skip its 1 s import
        n = x.shape[0]
        y = np.zeros((n, self.channels))
        if n == 0:
            return y
        taps = n if self._taps is None else min(self._taps, n)
        groups: dict = {}
        for j, key in enumerate(zip(self._kinds, self._orders)):
            groups.setdefault(key, []).append(j)
        for (kind, order), cols in groups.items():
            f = x[:, cols] - (x[0, cols] if kind == "D" else 0.0)
            g = weights(kind, order, taps) * self._scale[cols[0]]
            y[:, cols] = oaconvolve(f, g[:, None], axes=0)[:n]
        return y
