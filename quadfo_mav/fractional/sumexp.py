"""Fast product integration: L1 (Caputo D) and product trapezoid (RL I) with a sum-of-exponentials history kernel.

Both schemes integrate the kernel exactly against the piecewise-linear interpolant of the samples. The newest
interval [t_{n-1}, t_n] uses the exact kernel; the older history uses the kernel approximated on
[dt, horizon_s] by ``sum_k w_k exp(-s_k tau)`` with relative error <= ``tol`` (Jiang, Zhang, Zhang & Zhang,
"Fast evaluation of the Caputo fractional derivative and its applications to fractional diffusion equations",
Commun. Comput. Phys. 21 (2017); here the exponential sum comes from a trapezoid rule on the Gamma-integral
``tau^-b = 1/Gamma(b) * int_0^inf s^(b-1) exp(-s tau) ds`` after a double-exponential change of variable, as in
McLean, "Exponential sum approximations for t^-beta", 2018). Each exponential is then a one-pole recursion, so
a step costs O(#exponentials) regardless of how long the history is: about 60-90 exponentials per channel cover
1 ms to a day at tol = 1e-10.

:class:`ExpBank` is the streaming engine: it is shared with the Oustaloup filter, whose modal form is also a
sum of exponentials.
"""

from __future__ import annotations

import math

import numpy as np

DEFAULT_TOL = 1e-10
DEFAULT_HORIZON_S = 86400.0
_FLUSH_BELOW = 1e-280  # far below any physical contribution, above the subnormal range (2.2e-308)
# Banks this wide step element-wise. CPU us per step, dense vs element-wise (timeit, 13 Dec 2026):
# 3 ch 2.8 vs 5.8, 6 ch 3.7 vs 6.8, 12 ch 6.6 vs 8.4, 18 ch 11.1 vs 10.3, 24 ch 20.7 vs 12.3.
_ELEMENTWISE_MIN_CHANNELS = 18


def soe_kernel(beta: float, dt: float, horizon: float, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Rates ``s`` and weights ``w`` with ``|sum w exp(-s tau) - tau^-beta| <= tol tau^-beta`` on [dt, horizon].

    Trapezoid rule in v for ``s = exp(phi(v))``, ``phi(v) = v - exp(v0 - v)``: uniform in log s down to
    ``s ~ 1/horizon`` (where the kernel's information lives), doubly-exponentially compressed below, so the
    slowly decaying ``s^beta`` tail costs only a handful of nodes. The step is shrunk until the error, checked
    on a dense logarithmic grid of tau, meets ``tol``.
    """
    gb = math.gamma(beta)
    v0 = -math.log(horizon) - 2.0
    # Left cut: tail int_0^{s_L} s^(beta-1) ds = s_L^beta / beta <= tol/10 * Gamma(beta) * horizon^-beta.
    phi_left = (math.log(0.1 * tol * gb * beta) - beta * math.log(horizon)) / beta
    v_min = v0
    for _ in range(50):  # fixed point of v - exp(v0 - v) = phi_left
        v_min = v0 - math.log(v_min - phi_left)
    # Right cut: s_R^(beta-1) exp(-s_R dt) / dt <= tol/10 * Gamma(beta) dt^-beta, with x = s_R dt.
    x = 1.0
    for _ in range(50):
        x = max(math.log(1.0 / (0.1 * tol * gb)) + (beta - 1.0) * math.log(x), 1.0)
    v_max = math.log(x / dt) + 1.0
    taus = np.geomspace(dt, horizon, 3000)
    exact = taus**-beta
    h = math.pi**2 / math.log(10.0 / tol)
    for _ in range(40):
        v = np.arange(v_min, v_max + h, h)
        e = np.exp(v0 - v)
        phi = v - e
        s = np.exp(phi)
        w = h * (1.0 + e) * np.exp(beta * phi) / gb
        approx = np.exp(-np.outer(taus, s)) @ w
        if np.max(np.abs(approx - exact) / exact) <= tol:
            return s, w
        h *= 0.85
    raise RuntimeError(f"sum-of-exponentials kernel did not reach tol={tol}")  # not reached for tol >= 1e-14


def _phi1(x: np.ndarray) -> np.ndarray:
    """(1 - e^-x)/x, accurate for small x."""
    x = np.asarray(x, dtype=float)
    out = np.ones_like(x)
    nz = x > 0
    out[nz] = -np.expm1(-x[nz]) / x[nz]
    return out


def _phi2(x: np.ndarray) -> np.ndarray:
    """(1 - e^-x (1 + x))/x^2, by its series for small x (where the formula cancels)."""
    x = np.asarray(x, dtype=float)
    out = np.empty_like(x)
    small = x < 0.5
    xs = x[small]
    term = np.full_like(xs, 0.5)
    acc = term.copy()
    for k in range(3, 24):  # sum_{k>=2} (-1)^k (k-1) x^(k-2) / k!
        term = term * (-xs) * (k - 1) / ((k - 2) * k)
        acc += term
    out[small] = acc
    xl = x[~small]
    out[~small] = (1.0 - np.exp(-xl) * (1.0 + xl)) / xl**2
    return out


def interval_weights(rates: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(m_old, m_new): int_0^dt exp(-s tau) f(t_n - tau) dtau = m_old f_{n-1} + m_new f_n for linear f."""
    x = rates * dt
    m0 = dt * _phi1(x)
    m1 = dt * _phi2(x)
    return m1, m0 - m1


class Channel:
    """One channel's recursion: y_n = w.u + c_new f_n + c_old f_{n-1}; u <- E u + p f_{n-1} + q f_n.

    ``first`` is the gain applied to f_0 at n = 0; ``caputo`` means the input is taken as x - x(0).
    """

    __slots__ = ("decay", "p", "q", "w", "c_new", "c_old", "first", "caputo", "key")

    def __init__(self, decay, p, q, w, c_new, c_old, first, caputo, key):
        self.decay, self.p, self.q, self.w = (np.asarray(v, dtype=float) for v in (decay, p, q, w))
        self.c_new, self.c_old, self.first = float(c_new), float(c_old), float(first)
        self.caputo, self.key = bool(caputo), key


def sumexp_channel(kind: str, order: float, dt: float, tol: float, horizon_s: float) -> Channel:
    """L1 (kind 'D') or product-trapezoid (kind 'I') channel with a compressed history kernel."""
    a = order
    if kind == "D":
        s, w = soe_kernel(a, dt, horizon_s, tol)
        w = w / math.gamma(1.0 - a)
        decay = np.exp(-s * dt)
        inc = decay * _phi1(s * dt)  # history gains Delta f * int_0^dt e^{-s tau} dtau / dt, then decays
        c = dt**-a / math.gamma(2.0 - a)
        return Channel(decay, -inc, inc, w, c, -c, 0.0, False, ("sumexp", kind, a))
    s, w = soe_kernel(1.0 - a, dt, horizon_s, tol)
    w = w / math.gamma(a)
    decay = np.exp(-s * dt)
    m_old, m_new = interval_weights(s, dt)
    c = dt**a / math.gamma(a + 2.0)
    return Channel(decay, decay * m_old, decay * m_new, w, c, a * c, 0.0, False, ("sumexp", kind, a))


class ExpBank:
    """Streaming bank of independent channels, each a sum of one-pole recursions (see :class:`Channel`).

    All channels' exponentials live in one flat state vector. Small banks step with two dense mat-vecs
    ((channel x state) and (state x 2 channel) matrices); from ``_ELEMENTWISE_MIN_CHANNELS`` channels on, where
    the matrices (rows of one to three non-zeros) cost more than the numpy call overhead, the update is
    element-wise: ``u = decay*u + p*f_prev[owner] + q*f[owner]``, ``y = reduceat(w*u) + c_new f + c_old f_prev``.
    """

    def __init__(self, channels: list[Channel]):
        self._spec = channels
        self.channels = nc = len(channels)
        sizes = [len(c.decay) for c in channels]
        m = sum(sizes)
        owner = np.repeat(np.arange(nc), sizes)
        rows = np.arange(m)
        self._decay = np.concatenate([c.decay for c in channels]) if nc else np.zeros(0)
        self._state = np.zeros(m + 2 * nc)  # [u, slot 0, slot 1]; f_n and f_{n-1} alternate between the slots
        self._u = self._state[:m]
        self._z = self._state[m:]
        self._slots = (self._state[m : m + nc], self._state[m + nc :])
        self._tmp = np.empty(m)
        ch = np.arange(nc)
        w = np.concatenate([c.w for c in channels]) if nc else np.zeros(0)
        c_old, c_new = [c.c_old for c in channels], [c.c_new for c in channels]
        p = np.concatenate([c.p for c in channels]) if nc else np.zeros(0)
        q = np.concatenate([c.q for c in channels]) if nc else np.zeros(0)
        # Element-wise form needs every channel to own at least one state (reduceat over non-empty segments).
        self._elementwise = nc >= _ELEMENTWISE_MIN_CHANNELS and min(sizes) > 0
        self._out, self._upd = [], []
        if self._elementwise:
            self._w = w
            self._c_old, self._c_new = np.array(c_old), np.array(c_new)
            self._starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.intp)
            # [f_{n-1}; f_n] gathered onto the states (per parity of the slot holding f_n), times [p; q]
            self._gather = [np.concatenate([(1 - cur) * nc + owner, cur * nc + owner]) for cur in (0, 1)]
            self._pq = np.concatenate([p, q])
            self._tmp2 = np.empty(2 * m)
            self._wu = np.empty(m)
            self._yo = np.empty(nc)
        else:
            for cur in (0, 1):  # matrices for "f_n in slot `cur`"
                out = np.zeros((nc, m + 2 * nc))
                out[owner, rows] = w
                out[ch, m + (1 - cur) * nc + ch] = c_old
                out[ch, m + cur * nc + ch] = c_new
                upd = np.zeros((m, 2 * nc))
                upd[rows, (1 - cur) * nc + owner] = p
                upd[rows, cur * nc + owner] = q
                self._out.append(out)
                self._upd.append(upd)
        self._first = np.array([c.first for c in channels])
        self._caputo = np.array([c.caputo for c in channels], dtype=bool)
        self._any_caputo = bool(self._caputo.any())
        self._x0 = np.zeros(nc)
        self._started = False
        self._parity = 0
        self._count = 0

    def __setstate__(self, state: dict) -> None:
        """After a copy or an unpickling: ``_u``, ``_z`` and ``_slots`` are views of ``_state`` (step writes
        through them), which copy.deepcopy and pickle turn into separate arrays."""
        self.__dict__.update(state)
        m, nc = self._u.shape[0], self.channels
        self._u = self._state[:m]
        self._z = self._state[m:]
        self._slots = (self._state[m : m + nc], self._state[m + nc :])

    def reset(self) -> None:
        """Forget all history (zero initial state)."""
        self._state[:] = 0.0
        self._x0[:] = 0.0
        self._started = False
        self._parity = 0
        self._count = 0

    def step(self, x) -> np.ndarray:
        """Feed x(t_n) (shape (channels,)); return the operator at t_n as a new array."""
        p = self._parity
        cur = self._slots[p]
        self._parity = 1 - p
        if not self._started:
            if self._any_caputo:
                np.multiply(x, self._caputo, out=self._x0)
            np.subtract(x, self._x0, out=cur)
            self._started = True
            return self._first * cur
        if self._any_caputo:
            np.subtract(x, self._x0, out=cur)
        else:
            cur[:] = x
        u = self._u
        if self._elementwise:
            prev = self._slots[1 - p]
            np.multiply(self._w, u, out=self._wu)
            y = np.add.reduceat(self._wu, self._starts)
            np.multiply(self._c_old, prev, out=self._yo)
            y += self._yo
            np.multiply(self._c_new, cur, out=self._yo)
            y += self._yo
            m = len(u)
            g = self._tmp2
            np.take(self._z, self._gather[p], out=g)
            g *= self._pq
            np.add(g[:m], g[m:], out=self._tmp)
            u *= self._decay
            u += self._tmp
        else:
            y = self._out[p] @ self._state
            np.multiply(self._decay, u, out=u)
            np.dot(self._upd[p], self._z, out=self._tmp)
            u += self._tmp
        self._count += 1
        if not self._count & 255:  # states decaying under a constant input would turn subnormal (slow)
            np.copyto(u, 0.0, where=np.abs(u) < _FLUSH_BELOW)
        return y

    def run(self, x: np.ndarray) -> np.ndarray:
        """The whole signal x (n, channels) at once, from zero state; same arithmetic as repeated ``step``.

        Channels with equal parameters are filtered together, one ``lfilter`` call per exponential.
        """
        from scipy.signal import lfilter  # lazy: streaming users skip its 1 s import
        n = x.shape[0]
        y = np.zeros((n, self.channels))
        if n == 0:
            return y
        groups: dict = {}
        for j, c in enumerate(self._spec):
            groups.setdefault(c.key, []).append(j)
        for cols in groups.values():
            c = self._spec[cols[0]]
            f = x[:, cols] - (x[0, cols] if c.caputo else 0.0)
            yg = np.empty((n, len(cols)))
            yg[0] = c.first * f[0]
            yg[1:] = c.c_new * f[1:] + c.c_old * f[:-1]
            for e, p, q, w in zip(c.decay, c.p, c.q, c.w):
                # u(2..n-1) from u(1) = 0: u(k+1) = e u(k) + p f_{k-1} + q f_k
                u = lfilter([1.0], [1.0, -e], p * f[:-2] + q * f[1:-1], axis=0)
                yg[2:] += w * u
            y[:, cols] = yg
        return y
