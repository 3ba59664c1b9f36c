"""Predefined-time functions (SPEC §5): Φ, its regularised derivative, and the predefined-time lemma."""
import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

from quadfo_mav.controllers.predefined import (cubic_coefficients, phi, phi_prime, phi_prime_bound, settling_time,
                                               sig)

QS = (0.1, 0.3, 0.5, 0.7, 0.9)
TS = (0.5715, 1.0, 4.0)


def test_sig_and_phi_basics():
    assert sig(-4.0, 0.5) == -2.0 and sig(0.0, 0.3) == 0.0 and sig(9.0, 0.5) == 3.0
    k = math.pi / (2 * 0.5 * 2.0)
    assert phi(0.25, 0.5, 2.0) == pytest.approx(k * (0.5 + 0.125))
    assert phi(-0.25, 0.5, 2.0) == -phi(0.25, 0.5, 2.0)
    with pytest.raises(ValueError):
        phi(1.0, 1.0, 1.0)
    with pytest.raises(ValueError):
        phi(1.0, 0.5, 0.0)


@given(st.floats(1e-6, 1e3), st.sampled_from(QS), st.sampled_from(TS))
def test_phi_prime_is_the_derivative(x, q, T):
    h = 1e-6 * x
    numeric = (phi(x + h, q, T) - phi(x - h, q, T)) / (2 * h)
    assert phi_prime(x, q, T) == pytest.approx(numeric, rel=1e-5)
    assert phi_prime(-x, q, T) == pytest.approx(phi_prime(x, q, T))


@pytest.mark.parametrize("q", QS)
@pytest.mark.parametrize("eps", (1e-3, 1e-2, 0.05))
def test_regularisation_is_c1_monotone_and_bounded(q, eps):
    T = 0.8851
    # value and slope continuous at the edge of the cubic zone
    for side in (1.0 - 1e-12, 1.0 + 1e-12):
        assert phi(eps * side, q, T, eps) == pytest.approx(phi(eps, q, T), rel=1e-9)
        assert phi_prime(eps * side, q, T, eps) == pytest.approx(phi_prime(eps, q, T), rel=1e-6)
    xs = np.linspace(-2 * eps, 2 * eps, 2001)
    vals = [phi(x, q, T, eps) for x in xs]
    assert all(b > a for a, b in zip(vals, vals[1:]))  # strictly increasing
    ders = [phi_prime(x, q, T, eps) for x in xs]
    a, _ = cubic_coefficients(q, T, eps)
    assert max(ders) == pytest.approx(a) == pytest.approx(phi_prime(0.0, q, T, eps))
    assert phi_prime_bound(q, T, eps) >= max(ders)
    assert phi_prime(0.0, q, T) == math.inf  # unregularised: singular, as SPEC §6 says


def _settle(s0: float, q: float, T: float, dt: float) -> float:
    """Integrate σ̇ = −Φ(σ) (RK4, steps ≤ dt, shortened to 0.2/Φ'(σ) where Φ is steep) until the exact
    remaining settling time of σ is below dt/20; return that time."""
    thr = (math.pi * dt / (40.0 * T)) ** (1.0 / q)  # (2T/π)·atan(thr^q) ≈ dt/20
    t, s = 0.0, s0
    while abs(s) > thr:
        h = min(dt, 0.2 / phi_prime(s, q, T))
        k1 = -phi(s, q, T)
        k2 = -phi(s + 0.5 * h * k1, q, T)
        k3 = -phi(s + 0.5 * h * k2, q, T)
        k4 = -phi(s + h * k3, q, T)
        s += h / 6.0 * (k1 + 2.0 * (k2 + k3) + k4)
        t += h
        assert t < 2 * T, "did not settle"
    return t


@pytest.mark.parametrize("q", QS)
@pytest.mark.parametrize("T", TS)
def test_predefined_time_lemma(q, T):
    """σ̇ = −Φ_{q,T}(σ) from σ0 in [1e-3, 1e6] settles before T, at (2T/π)·atan(|σ0|^q) within one step."""
    dt = 1e-3
    for s0 in np.logspace(-3, 6, 10):
        t = _settle(float(s0), q, T, dt)
        expected = settling_time(s0, q, T)
        assert expected < T and t < T + dt  # before T, up to the integration's resolution
        assert abs(t - expected) <= dt, (s0, t, expected)
        assert abs(_settle(-float(s0), q, T, dt) - expected) <= dt  # odd: same from below


def test_settling_time_formula_bounds():
    assert settling_time(1.0, 0.5, 2.0) == pytest.approx(1.0)
    assert settling_time(1e12, 0.5, 2.0) < 2.0
    assert settling_time(0.0, 0.5, 2.0) == 0.0
