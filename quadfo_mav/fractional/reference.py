"""Reference values for the fractional operators: analytic results and full-memory product integration.

Used by the tests and by :mod:`.accuracy`; not needed at run time. Analytic references on a uniform grid
``t = dt * arange(n)``:

- power laws ``D^a t^k = Gamma(k+1)/Gamma(k+1-a) t^(k-a)``, ``I^a t^k = Gamma(k+1)/Gamma(k+1+a) t^(k+a)``;
- ``sin t`` and ``1 - exp(-t)``, reduced to ``int_0^t u^(b-1) g(u) du`` for g = cos, sin, exp, which
  :func:`weighted_cumint` evaluates at every grid point to ~1e-14 (Gauss-Jacobi on the first step,
  10-point Gauss-Legendre on the others, cumulative sum);
- the Mittag-Leffler function ``E_a(-x)`` by its Laplace-type integral (:func:`mittag_leffler_neg`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import fftconvolve
from scipy.special import gamma, roots_jacobi, roots_legendre


def power_law(kind: str, a: float, k: int, t: np.ndarray) -> np.ndarray:
    """D^a t^k or I^a t^k."""
    if kind == "D":
        return gamma(k + 1) / gamma(k + 1 - a) * t ** (k - a)
    return gamma(k + 1) / gamma(k + 1 + a) * t ** (k + a)


def weighted_cumint(g, b: float, dt: float, n: int) -> np.ndarray:
    """``int_0^{t_j} u^(b-1) g(u) du`` for t_j = j dt, j < n, with g smooth and vectorised."""
    xj, wj = roots_jacobi(12, 0.0, b - 1.0)  # weight (1+x)^(b-1) on [-1, 1]
    first = (dt / 2.0) ** b * np.sum(wj * g(dt * (1.0 + xj) / 2.0))
    xl, wl = roots_legendre(10)
    left = dt * np.arange(1, n - 1)[:, None]
    u = left + dt * (1.0 + xl) / 2.0
    panels = (dt / 2.0) * (u ** (b - 1.0) * g(u)) @ wl
    out = np.zeros(n)
    if n > 1:
        out[1] = first
        out[2:] = first + np.cumsum(panels)
    return out


def sine(kind: str, a: float, dt: float, n: int) -> np.ndarray:
    """D^a sin t = I^(1-a) cos t and I^a sin t, via sin/cos(t - u) = ... expansions."""
    t = dt * np.arange(n)
    b = 1.0 - a if kind == "D" else a
    c = weighted_cumint(np.cos, b, dt, n)
    s = weighted_cumint(np.sin, b, dt, n)
    if kind == "D":  # int u^(b-1) cos(t-u) du
        return (np.cos(t) * c + np.sin(t) * s) / math.gamma(b)
    return (np.sin(t) * c - np.cos(t) * s) / math.gamma(b)  # int u^(b-1) sin(t-u) du


def one_minus_exp(kind: str, a: float, dt: float, n: int) -> np.ndarray:
    """D^a and I^a of 1 - exp(-t): exp(-t) int_0^t u^(b-1) e^u du is a sum of positive terms (no cancellation)."""
    t = dt * np.arange(n)
    if kind == "D":  # I^(1-a) exp(-t)
        b = 1.0 - a
        return np.exp(-t) * weighted_cumint(np.exp, b, dt, n) / math.gamma(b)
    return t**a / math.gamma(1.0 + a) - np.exp(-t) * weighted_cumint(np.exp, a, dt, n) / math.gamma(a)


def mittag_leffler_neg(a: float, x: np.ndarray) -> np.ndarray:
    """E_a(-x) for 0 < a < 1, x >= 0.

    ``E_a(-T^a) = int_0^inf exp(-r T) K_a(r) dr``, ``K_a(r) = sin(a pi)/pi * r^(a-1) / (r^(2a) + 2 r^a
    cos(a pi) + 1)`` (Gorenflo & Mainardi, complete monotonicity of E_a(-t^a)), by the trapezoid rule in
    ln r: the integrand is analytic in the strip |Im ln r| < min(pi/2, (1-a) pi/a), so the rule converges
    exponentially; the nodes span where the integrand exceeds 1e-18.
    """
    x = np.asarray(x, dtype=float)
    big_t = x ** (1.0 / a)
    d = min(math.pi / 2.0, (1.0 - a) * math.pi / a)
    h = 2.0 * math.pi * d / 45.0
    t_min = float(np.min(big_t[big_t > 0], initial=1.0))
    u = np.arange(math.log(1e-18) / a, math.log(45.0 / t_min) + h, h)
    r = np.exp(u)
    ra = r**a
    kern = math.sin(a * math.pi) / math.pi * ra / (ra * ra + 2.0 * ra * math.cos(a * math.pi) + 1.0)  # r K(r)
    out = np.empty(x.shape)
    flat_t, flat_out = big_t.ravel(), out.ravel()
    for i in range(0, flat_t.size, 2048):
        chunk = flat_t[i : i + 2048]
        flat_out[i : i + 2048] = np.exp(-np.outer(chunk, r)) @ (h * kern)
    out[x == 0] = 1.0
    return out


def mittag_leffler_series(a: float, z: np.ndarray, terms: int = 200) -> np.ndarray:
    """E_a(z) by its power series; accurate only for small |z| (used to check :func:`mittag_leffler_neg`)."""
    k = np.arange(terms)
    z = np.asarray(z, dtype=float)
    return np.sum(z[..., None] ** k / gamma(a * k + 1.0), axis=-1)


def product_integration(kind: str, a: float, f: np.ndarray, dt: float) -> np.ndarray:
    """Full-memory L1 (kind 'D') or product trapezoid (kind 'I') of samples f (n,), by FFT convolution."""
    n = len(f)
    j = np.arange(n, dtype=float)
    y = np.zeros(n)
    if kind == "D":  # dt^-a/Gamma(2-a) sum_{j<n} b_{n-1-j} (f_{j+1} - f_j), b_k = (k+1)^(1-a) - k^(1-a)
        p = 1.0 - a
        bk = j[: n - 1] ** p * np.expm1(p * np.log1p(1.0 / np.maximum(j[: n - 1], 1.0)))
        bk[0] = 1.0
        y[1:] = fftconvolve(np.diff(f), bk)[: n - 1] * dt**-a / math.gamma(2.0 - a)
        return y
    # dt^a/Gamma(a+2) [ a_{0,n} f_0 + sum_{j=1}^{n} c_{n-j} f_j ], c_0 = 1,
    # c_k = (k+1)^(a+1) - 2 k^(a+1) + (k-1)^(a+1) (k >= 1), a_{0,n} = (n-1)^(a+1) - (n-1-a) n^a.
    p = a + 1.0
    k = np.maximum(j, 2.0)  # second difference without cancellation: k^p [(1+1/k)^p - 2 + (1-1/k)^p]
    ck = k**p * (np.expm1(p * np.log1p(1.0 / k)) + np.expm1(p * np.log1p(-1.0 / k)))
    ck[: min(n, 2)] = [1.0, 2.0**p - 2.0][: min(n, 2)]
    m = j[1:]
    y[1:] = fftconvolve(f[1:], ck)[: n - 1] + ((m - 1.0) ** p - (m - 1.0 - a) * m**a) * f[0]
    return y * dt**a / math.gamma(a + 2.0)
