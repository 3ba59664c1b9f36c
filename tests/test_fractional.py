"""Fractional operators (SPEC §4): accuracy against analytic values, streaming protocol, argument checks."""

import math

import numpy as np
import pytest
from scipy import signal
from scipy.integrate import quad
from scipy.special import erfcx

from quadfo_mav import fractional as fr
from quadfo_mav.fractional import grunwald, oustaloup, reference
from quadfo_mav.fractional.sumexp import soe_kernel

DT = 1e-3
N = 80_001  # 0..80 s
T = DT * np.arange(N)
ORDERS = (0.2, 0.4, 0.6, 0.8)
LAM = 1.0
ML_START_S = 1.0  # Mittag-Leffler window start, see test_sumexp_mittag_leffler
BOUND = {"D": 2e-3, "I": 1e-4}


def rel_err(y, ref):
    return float(np.max(np.abs(y - ref)) / np.max(np.abs(ref)))


@pytest.fixture(scope="module")
def cases():
    """(kind, a) -> [(name, signal, reference, window)] for t, t^2, sin t, 1 - exp(-t), ML on [1 s, 80 s]."""
    out = {}
    for a in ORDERS:
        ml = reference.mittag_leffler_neg(a, LAM * T**a)
        for kind in "DI":
            out[kind, a] = [
                ("t", T, reference.power_law(kind, a, 1, T), slice(None)),
                ("t^2", T**2, reference.power_law(kind, a, 2, T), slice(None)),
                ("sin", np.sin(T), reference.sine(kind, a, DT, N), slice(None)),
                ("1-exp", -np.expm1(-T), reference.one_minus_exp(kind, a, DT, N), slice(None)),
                ("ML", ml, -LAM * ml if kind == "D" else (1.0 - ml) / LAM, T >= ML_START_S),
            ]
    return out


def errors(cases, kind, a, method, **opts):
    x = np.column_stack([c[1] for c in cases[kind, a]])
    y = fr.apply(kind, a, x, DT, method=method, **opts)
    return {name: rel_err(y[w, j], ref[w]) for j, (name, _, ref, w) in enumerate(cases[kind, a])}, y


@pytest.mark.parametrize("kind", "DI")
@pytest.mark.parametrize("a", ORDERS)
def test_sumexp_analytic(cases, kind, a):
    errs, y = errors(cases, kind, a, "sumexp")
    assert max(errs.values()) <= BOUND[kind], errs
    # and it is full-memory product integration up to the kernel tolerance
    for j, (_, x, _, _) in enumerate(cases[kind, a]):
        full = reference.product_integration(kind, a, x, DT)
        assert np.max(np.abs(y[:, j] - full)) <= 1e-8 * np.max(np.abs(full))


@pytest.mark.parametrize("a", ORDERS)
def test_mittag_leffler_startup(cases, a):
    """y = E_a(-lam t^a) solves D^a y = -lam y, i.e. y = 1 - lam I^a y; the ML cases above start at 1 s.

    y ~ 1 - lam t^a/Gamma(1+a) is singular at t = 0 and D^a y(0+) = -lam, which no sampled scheme resolves
    in its first steps: the L1 value at t_0 is 0 (relative error 1 on [0, 80] s), the trapezoid's at t_1 is
    off by up to 1e-2 (a = 0.2). Full-memory product integration fails there identically, so this is the
    discretisation, not the kernel compression.
    """
    y = cases["D", a][4][1]
    d, i = fr.apply("D", a, y, DT), fr.apply("I", a, y, DT)
    assert d[0] == 0.0 and rel_err(d, -LAM * y) == pytest.approx(1.0)
    np.testing.assert_allclose(d, reference.product_integration("D", a, y, DT), rtol=0, atol=1e-8)
    np.testing.assert_allclose(i, reference.product_integration("I", a, y, DT), rtol=0, atol=1e-8)
    late = T >= 0.1
    assert rel_err(d[late], -LAM * y[late]) <= BOUND["D"]


# Measured maxima over the five cases (docs/fractional.md) times 1.25, so a broken filter or weight fails.
OUSTALOUP_BOUND = {"D": {0.2: 0.048, 0.4: 0.10, 0.6: 0.20, 0.8: 0.34}, "I": {0.2: 0.39, 0.4: 0.27, 0.6: 0.17, 0.8: 0.072}}
GL_BOUND = {"D": {0.2: 5e-4, 0.4: 3.8e-3, 0.6: 1.7e-2, 0.8: 4.2e-2}, "I": {0.2: 2.3e-4, 0.4: 3.7e-4, 0.6: 5e-4, 0.8: 6.8e-4}}


@pytest.mark.parametrize("kind", "DI")
@pytest.mark.parametrize("a", ORDERS)
def test_oustaloup_and_gl_measured_accuracy(cases, kind, a):
    """The paper's filter is off by percents over 80 s (it stops being fractional below 0.02 rad/s and has
    the (d/b)^a = 0.9^a mid-band gain of Xue's formula); GL is first order in dt."""
    errs, _ = errors(cases, kind, a, "oustaloup")
    assert max(errs.values()) <= OUSTALOUP_BOUND[kind][a], errs
    errs, _ = errors(cases, kind, a, "gl")
    assert max(errs.values()) <= GL_BOUND[kind][a], errs


def test_oustaloup_filter_and_discretisation():
    """Frequency response of Xue's modified filter in band, and the FOH recursion against scipy's."""
    w = np.geomspace(0.2, 10.0, 30)  # a decade inside each band edge
    for a in ORDERS:
        for kind in "DI":
            z, p, k = oustaloup.filter_zpk(kind, a, 2, (0.02, 100.0))
            _, h = signal.freqs_zpk(z, p, k, w)
            if kind == "D":  # Xue's formula carries the mid-band gain (d/b)^a = 0.9^a
                target = 0.9**a * (1j * w) ** a
            else:  # (1/s) times the s^(1-a) filter
                target = 0.9 ** (1 - a) * (1j * w) ** -a
            ratio = h / target
            assert np.all(np.abs(np.abs(ratio) - 1) < 0.03) and np.all(np.abs(np.angle(ratio)) < np.radians(3))
            x = np.sin(3 * T[:5001]) + 0.5 * T[:5001]  # x(0) = 0: scipy's FOH state is offset by u(0)
            ad, bd, cd, dd, _ = signal.cont2discrete(signal.zpk2ss(z, p, k), DT, method="foh")
            _, ref = signal.dlsim((ad, bd, cd, dd, DT), x)[:2]
            y = fr.apply(kind, a, x, DT, method="oustaloup")
            assert np.max(np.abs(y - ref.ravel())) <= 1e-9 * np.max(np.abs(y))


def test_mittag_leffler_reference():
    x = np.array([0.0, 1e-3, 0.3, 1.0])  # where the series converges in double precision
    for a in ORDERS:
        np.testing.assert_allclose(reference.mittag_leffler_neg(a, x), reference.mittag_leffler_series(a, -x), rtol=1e-12)
    big = np.linspace(0, 40, 2001)
    np.testing.assert_allclose(reference.mittag_leffler_neg(0.5, big), erfcx(big), rtol=1e-12)  # E_1/2(-x)


def test_analytic_references_against_quad():
    """sin and 1 - exp(-t) references against adaptive quadrature with the algebraic weight."""
    for a in (0.2, 0.7):
        for kind in "DI":
            b = 1.0 - a if kind == "D" else a
            sine, ome = reference.sine(kind, a, DT, N), reference.one_minus_exp(kind, a, DT, N)
            for j in (1, 5, 999, 54_321, N - 1):
                t = j * DT
                g_sine = math.cos if kind == "D" else math.sin
                g_ome = (lambda s: math.exp(-s)) if kind == "D" else (lambda s: -math.expm1(-s))
                q_sine = quad(g_sine, 0, t, weight="alg", wvar=(0, b - 1), limit=400)[0] / math.gamma(b)
                q_ome = quad(g_ome, 0, t, weight="alg", wvar=(0, b - 1), limit=400)[0] / math.gamma(b)
                assert abs(sine[j] - q_sine) < 1e-12 and abs(ome[j] - q_ome) < 1e-12


def _long_history(seconds):
    """L1 and the trapezoid are exact for f = t, so the error left after a long history is the kernel's."""
    t = DT * np.arange(int(round(seconds / DT)) + 1)
    for kind, a in (("D", 0.3), ("I", 0.7)):
        y = fr.apply(kind, a, t, DT)
        ref = reference.power_law(kind, a, 1, t)
        assert np.max(np.abs(y[1:] - ref[1:]) / ref[1:]) <= 1e-9


def test_sumexp_long_history():
    _long_history(600.0)
    for beta in (0.1, 0.5, 0.95):  # the kernel itself over an hour at 1 kHz, and a day
        for horizon in (3600.0, 86400.0):
            s, w = soe_kernel(beta, DT, horizon, 1e-10)
            tau = np.geomspace(DT, horizon, 5000)
            assert np.max(np.abs(np.exp(-np.outer(tau, s)) @ w * tau**beta - 1.0)) <= 1e-10
            assert len(s) < 100


@pytest.mark.slow
def test_sumexp_one_hour_history():
    _long_history(3600.0)


BANK_KINDS = ["I", "I", "I", "D", "D", "D"]
BANK_ORDERS = [0.4, 0.4, 0.4, 0.6, 0.6, 0.6]
METHOD_OPTIONS = [("sumexp", {}), ("oustaloup", {}), ("gl", {}), ("gl", {"memory_s": 0.4})]


def _signal(n=2000, channels=6, seed=1):
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.standard_normal((n, channels)), axis=0) * 0.05 + 0.3


@pytest.mark.parametrize("method,opts", METHOD_OPTIONS)
def test_step_equals_apply_and_bank_equals_scalar(method, opts):
    x = _signal()
    op = fr.make_operator(BANK_KINDS, BANK_ORDERS, DT, method=method, **opts)
    assert isinstance(op, fr.FractionalOperator) and op.channels == 6
    streamed = np.array([op.step(row) for row in x])
    whole = fr.apply(BANK_KINDS, BANK_ORDERS, x, DT, method=method, **opts)
    scale = np.max(np.abs(whole), axis=0)
    assert np.all(np.max(np.abs(streamed - whole), axis=0) <= 1e-12 * scale)
    for j, (k, a) in enumerate(zip(BANK_KINDS, BANK_ORDERS)):
        single = fr.make_operator(k, a, DT, method=method, **opts)
        col = np.array([single.step([v])[0] for v in x[:, j]])
        assert np.max(np.abs(col - streamed[:, j])) <= 1e-12 * scale[j]
        np.testing.assert_allclose(fr.apply(k, a, x[:, j], DT, method=method, **opts), whole[:, j], rtol=0, atol=1e-12 * scale[j])
    op.reset()
    again = np.array([op.step(row) for row in x])
    np.testing.assert_array_equal(again, streamed)


@pytest.mark.parametrize("method,opts", METHOD_OPTIONS)
def test_step_contract(method, opts):
    op = fr.make_operator("D", 0.5, DT, method=method, channels=3, **opts)
    x = np.array([1.0, 2.0, 3.0])
    y = op.step(x)
    assert y.dtype == np.float64 and y.shape == (3,)
    y2 = op.step((1.5, 2.0, 3.0))  # any sequence
    assert y2 is not y and y2.shape == (3,)
    y_copy = y2.copy()
    op.step(x)
    np.testing.assert_array_equal(y2, y_copy)  # returned arrays are not views of the state


@pytest.mark.parametrize("method,opts", METHOD_OPTIONS)
def test_constant_input_gives_zero_derivative(method, opts):
    op = fr.make_operator(["D", "D", "I"], [0.3, 0.8, 0.5], DT, method=method, **opts)
    c = np.array([2.5, -7.0, 1.0])
    ys = np.array([op.step(c) for _ in range(500)])
    assert np.all(np.abs(ys[:, :2]) <= 1e-12)  # Caputo: no t^-a start-up spike, from the first sample
    if method != "oustaloup" and opts.get("memory_s") is None:  # I of a constant grows as t^a / Gamma(1 + a)
        t = DT * np.arange(500)
        assert rel_err(ys[:, 2], t**0.5 / math.gamma(1.5)) < 0.05


def test_gl_integral_uses_negated_order_weights():
    for a in ORDERS:
        j = np.arange(50)
        expected = np.exp(np.array([math.lgamma(k + a) - math.lgamma(a) - math.lgamma(k + 1) for k in j]))
        np.testing.assert_allclose(grunwald.weights("I", a, 50), expected, rtol=1e-12)
        # GL I^a 1 = dt^a sum_{j<=n} g_j(-a) = dt^a Gamma(n+1+a)/(Gamma(1+a) n!) -> t^a/Gamma(1+a); with the
        # derivative's weights the sum would be dt^a Gamma(n+1-a)/(Gamma(1-a) n!) -> 0 instead.
        y = fr.apply("I", a, np.ones(N), DT, method="gl")
        n = np.arange(N)
        closed = DT**a * np.exp([math.lgamma(k + 1 + a) - math.lgamma(1 + a) - math.lgamma(k + 1) for k in n])
        np.testing.assert_allclose(y, closed, rtol=1e-9)
        assert rel_err(y[T >= 1.0], T[T >= 1.0] ** a / math.gamma(1 + a)) < 1e-3


def test_compositions_sumexp():
    """SPEC §4 identities with zero initial history: D^a I^a f = f, D^a D^(1-a) f = f', D^(1-a) I^(1-a) f = f."""
    t = T[:20_001]
    f = np.sin(t) * t  # f(0) = 0
    df = np.sin(t) + t * np.cos(t)
    for a in ORDERS:
        assert rel_err(fr.apply("D", a, fr.apply("I", a, f, DT), DT), f) < 1e-4
        assert rel_err(fr.apply("D", 1 - a, fr.apply("I", 1 - a, f, DT), DT), f) < 1e-4
        assert rel_err(fr.apply("D", a, fr.apply("D", 1 - a, f, DT), DT), df) < 2e-3


def test_validation_messages():
    with pytest.raises(ValueError, match=r"order=1\.2 is outside \(0, 1\)"):
        fr.make_operator("D", 1.2, DT)
    with pytest.raises(ValueError, match=r"method='crone' is unknown; allowed: sumexp, oustaloup, gl"):
        fr.make_operator("D", 0.5, DT, method="crone")
    with pytest.raises(ValueError, match=r"kind='P' is unknown"):
        fr.make_operator(["D", "P"], 0.5, DT)
    with pytest.raises(ValueError, match=r"dt=0"):
        fr.make_operator("I", 0.5, 0)
    with pytest.raises(ValueError, match=r"order has 2 entries but 3 channels"):
        fr.make_operator(["D", "I", "I"], [0.5, 0.5], DT)
    with pytest.raises(ValueError, match=r"memory_s"):
        fr.make_operator("D", 0.5, DT, method="gl", memory_s=-1)
    with pytest.raises(ValueError, match=r"option\(s\) memory_s not accepted by method='sumexp'; allowed: tol, horizon_s"):
        fr.make_operator("D", 0.5, DT, memory_s=1.0)
    with pytest.raises(ValueError, match=r"channels=0"):
        fr.make_operator("D", 0.5, DT, channels=0)
    with pytest.raises(ValueError, match=r"kind has 3 entries but 2 channels are implied"):
        fr.apply(["D", "I", "I"], 0.5, np.zeros((10, 2)), DT)


def test_wide_bank_elementwise_step_matches_dense_and_run(monkeypatch):
    """Banks of >= _ELEMENTWISE_MIN_CHANNELS channels step element-wise: same values as the dense mat-vec form."""
    from quadfo_mav.fractional import sumexp

    chans = [sumexp.sumexp_channel(k, a, DT, 1e-10, 86400.0) for k, a in (("D", 0.3), ("I", 0.5), ("D", 0.85))]
    chans += [oustaloup.oustaloup_channel(k, a, DT, 2, (0.02, 100.0)) for k, a in (("D", 0.6), ("I", 0.4))]
    bank = [chans[j % len(chans)] for j in (0, 3, 1, 1, 4, 2, 0, 3) * 3]  # 24 mixed channels
    x = _signal(n=2000, channels=len(bank), seed=7)
    wide = sumexp.ExpBank(bank)
    assert wide._elementwise
    streamed = np.array([wide.step(row) for row in x])
    monkeypatch.setattr(sumexp, "_ELEMENTWISE_MIN_CHANNELS", 10**9)
    dense = sumexp.ExpBank(bank)
    assert not dense._elementwise
    ref = np.array([dense.step(row) for row in x])
    scale = np.max(np.abs(ref), axis=0)
    assert np.all(np.max(np.abs(streamed - ref), axis=0) <= 1e-13 * scale)
    assert np.all(np.max(np.abs(wide.run(x) - streamed), axis=0) <= 1e-12 * scale)
    wide.reset()
    np.testing.assert_array_equal(np.array([wide.step(row) for row in x]), streamed)
