"""Predefined-time functions of SPEC §5: ``sig``, ``Φ_{q,T}``, its derivative, and the settling-time formula.

``Φ_{q,T}(x) = π/(2 q T) · (sig^(1−q)(x) + sig^(1+q)(x))`` with ``sig^p(x) = |x|^p sign(x)``, ``0 < q < 1``,
``T > 0``. The scalar ODE ``ẋ = −Φ_{q,T}(x)`` reaches 0 exactly at ``(2T/π)·atan(|x0|^q) < T`` for every
``x0`` (substitute ``ζ = |x|^q``: ``dt = −(2T/π) dζ/(1 + ζ²)``), the predefined-time property.

Regularisation (needed by PTTSMM, SPEC §6, whose control contains ``Φ'(e)·ė``): the exact derivative
``Φ'(x) = π/(2qT)·((1−q)|x|^(−q) + (1+q)|x|^q)`` is unbounded at 0. With ``eps > 0`` the functions below use
``Φ_eps``: equal to Φ for ``|x| ≥ eps`` and, inside, the odd cubic ``a x + c x³`` that matches Φ's value and
slope at ``±eps``. ``Φ_eps`` is C¹, strictly increasing, and ``Φ'_eps`` (its exact derivative) is continuous and
bounded by ``Φ'_eps(0) = a`` (see :func:`phi_prime_bound`). A manifold built on ``Φ_eps`` keeps the
predefined-time bound down to ``|x| = eps`` and decays exponentially (rate ≥ ``Φ'(eps)``) inside; because the
derivative used by the control is the exact derivative of the function used in the manifold, ``ṡ`` has no
mismatch term. ``eps = 0`` gives the unregularised functions.

These are plain-float scalar functions (the controllers inline the same arithmetic with precomputed
constants for speed; the tests check both against each other).
"""
from __future__ import annotations

import math

__all__ = ["sig", "phi", "phi_prime", "phi_prime_bound", "settling_time", "cubic_coefficients"]


def sig(x: float, p: float) -> float:
    """``|x|^p sign(x)`` (0 at 0)."""
    return math.copysign(abs(x) ** p, x) if x != 0.0 else 0.0


def _check(q: float, T: float) -> None:
    if not 0.0 < q < 1.0:
        raise ValueError(f"q = {q!r} must lie in (0, 1)")
    if not T > 0.0:
        raise ValueError(f"T = {T!r} must be > 0")


def cubic_coefficients(q: float, T: float, eps: float) -> tuple[float, float]:
    """(a, c) of the odd cubic ``a x + c x³`` that replaces Φ inside ``|x| < eps`` (C¹ match at eps)."""
    k = math.pi / (2.0 * q * T)
    f = k * (eps ** (1.0 - q) + eps ** (1.0 + q))
    df = k * ((1.0 - q) * eps ** (-q) + (1.0 + q) * eps**q)
    c = (df * eps - f) / (2.0 * eps**3)
    return f / eps - c * eps * eps, c


def phi(x: float, q: float, T: float, eps: float = 0.0) -> float:
    """``Φ_{q,T}(x)``; with ``eps > 0`` the C¹ regularisation ``Φ_eps`` (module docstring)."""
    _check(q, T)
    a = abs(x)
    if a < eps:
        ca, cc = cubic_coefficients(q, T, eps)
        return x * (ca + cc * x * x)
    if a == 0.0:
        return 0.0
    k = math.pi / (2.0 * q * T)
    return math.copysign(k * (a ** (1.0 - q) + a ** (1.0 + q)), x)


def phi_prime(x: float, q: float, T: float, eps: float = 0.0) -> float:
    """``dΦ/dx``; infinite at 0 when ``eps = 0``, else the exact derivative of ``Φ_eps`` (bounded)."""
    _check(q, T)
    a = abs(x)
    if a < eps:
        ca, cc = cubic_coefficients(q, T, eps)
        return ca + 3.0 * cc * x * x
    if a == 0.0:
        return math.inf
    k = math.pi / (2.0 * q * T)
    return k * ((1.0 - q) * a ** (-q) + (1.0 + q) * a**q)


def phi_prime_bound(q: float, T: float, eps: float) -> float:
    """The largest value ``Φ'_eps`` takes on ``|x| ≤ 1`` (at x = 0 inside, or the edge value at |x| = 1)."""
    _check(q, T)
    if not eps > 0.0:
        return math.inf
    return max(phi_prime(0.0, q, T, eps), phi_prime(1.0, q, T, eps))


def settling_time(x0: float, q: float, T: float) -> float:
    """Exact settling time ``(2T/π)·atan(|x0|^q)`` of ``ẋ = −Φ_{q,T}(x)`` from ``x0``; always ``< T``."""
    _check(q, T)
    return 2.0 * T / math.pi * math.atan(abs(x0) ** q)
