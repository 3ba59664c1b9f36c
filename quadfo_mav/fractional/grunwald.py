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
    """Streaming GL bank; a ring buffer written twice so the window is one contiguous slice."""

    def __init__(self, kinds: list[str], orders: list[float], dt: float, memory_s: float | None):
        self.channels = len(kinds)
        self._kinds, self._orders = list(kinds), list(orders)
        self._scale = np.array([dt**-a if k == "D" else dt**a for k, a in zip(kinds, orders)])
        self._caputo = np.array([k == "D" for k in kinds])
        self._taps = None if memory_s is None else int(round(memory_s / dt)) + 1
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

    def step(self, x) -> np.ndarray:
        """Feed x(t_n); return the GL sum at t_n."""
        if self._n == 0:
            np.multiply(x, self._caputo, out=self._x0)
        f = np.subtract(x, self._x0)
        n = self._n
        self._n += 1
        if self._taps is None:
            if n == self._buf.shape[1]:  # full memory grows: amortised doubling
                old = self._buf
                self._alloc(2 * n)
                self._buf[:, :n] = old
            self._buf[:, n] = f
            return np.einsum("ij,ij->i", self._w[:, n::-1], self._buf[:, : n + 1])
        taps = self._taps
        q = n % taps
        self._buf[:, q] = f
        self._buf[:, q + taps] = f
        return np.einsum("ij,ij->i", self._w, self._buf[:, q + 1 : q + 1 + taps])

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
