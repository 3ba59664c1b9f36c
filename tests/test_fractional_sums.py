"""Operator sums (quadfo_mav.fractional.sums): agreement with one make_operator bank per term, the history/commit
split, the first sample, reset, shared states, argument checks."""

import numpy as np
import pytest

from quadfo_mav import fractional as fr

DT = 1e-3
METHOD_OPTIONS = [("sumexp", {}), ("oustaloup", {}), ("gl", {}), ("gl", {"memory_s": 0.4})]
# PTFSMC's layout with two loops of different order: σ = I^a Φ + D^(1-a) g (two terms), then I^(1-a) w.
# At a = 0.3 the sumexp weights of I^0.3 and D^0.7 differ in the last bit, so those terms keep separate states.
A = [0.4] * 3 + [0.3] * 3
KINDS = ["I"] * 6 + ["D"] * 6 + ["I"] * 6
ORDERS = A + [1.0 - a for a in A] * 2
CHANNEL = [0, 1, 2, 3, 4, 5] * 2 + [6, 7, 8, 9, 10, 11]


def _signal(n=2000, inputs=18, seed=3):
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.standard_normal((n, inputs)), axis=0) * 0.05 + 0.3


def _reference(x, method, opts):
    """Per term one make_operator bank, summed into the channels."""
    bank = fr.make_operator(KINDS, ORDERS, DT, method=method, **opts)
    terms = np.array([bank.step(row) for row in x])
    out = np.zeros((len(x), max(CHANNEL) + 1))
    for i, c in enumerate(CHANNEL):
        out[:, c] += terms[:, i]
    return out


@pytest.mark.parametrize("method,opts", METHOD_OPTIONS)
def test_sum_equals_the_sum_of_single_operators(method, opts):
    x = _signal()
    ops = fr.make_operator_sum(KINDS, ORDERS, CHANNEL, DT, method=method, **opts)
    assert isinstance(ops, fr.OperatorSum) and (ops.inputs, ops.channels) == (18, 12)
    y = np.array([ops.step(row) for row in x])
    ref = _reference(x, method, opts)
    scale = np.max(np.abs(ref), axis=0)
    assert np.all(np.max(np.abs(y - ref), axis=0) <= 1e-13 * scale)
    ops.reset()
    np.testing.assert_array_equal(np.array([ops.step(row) for row in x]), y)


@pytest.mark.parametrize("method,opts", METHOD_OPTIONS)
def test_history_plus_gain_is_the_step_and_history_has_no_side_effect(method, opts):
    x = _signal(n=600)
    ops = fr.make_operator_sum(KINDS, ORDERS, CHANNEL, DT, method=method, **opts)
    twin = fr.make_operator_sum(KINDS, ORDERS, CHANNEL, DT, method=method, **opts)
    for row in x:
        h = ops.history()
        np.testing.assert_array_equal(ops.history(), h)  # reading it twice changes nothing
        g = np.asarray(ops.gain)
        y = h + np.bincount(CHANNEL, g * row, minlength=12)
        np.testing.assert_allclose(twin.step(row), y, rtol=1e-15, atol=1e-15 * np.max(np.abs(y)))
        ops.commit(row)


@pytest.mark.parametrize("method,opts", METHOD_OPTIONS)
def test_first_sample(method, opts):
    """At t = 0 history is zero; a Caputo derivative of any x_0 is 0, an integral's gain is the scheme's start."""
    ops = fr.make_operator_sum(KINDS, ORDERS, CHANNEL, DT, method=method, **opts)
    bank = fr.make_operator(KINDS, ORDERS, DT, method=method, **opts)
    x0 = np.linspace(-2.0, 3.0, 18)
    np.testing.assert_array_equal(ops.history(), np.zeros(12))
    y0 = ops.step(x0)
    b0 = bank.step(x0)
    np.testing.assert_array_equal(y0, np.bincount(CHANNEL, b0, minlength=12))
    d = fr.make_operator_sum("D", 0.6, [0, 0, 1], DT, method=method, **opts)
    for _ in range(50):  # Caputo: a constant input has zero derivative from the first sample on
        np.testing.assert_allclose(d.step([1.5, -4.0, 7.0]), 0.0, atol=1e-12)


def test_sumexp_shares_one_state_for_i_a_plus_d_one_minus_a():
    """I^a and D^(1-a) have the same sumexp kernel: σ = I^a f + D^(1-a) g needs one state vector per channel."""
    ops = fr.make_operator_sum(["I", "D"] * 3, [0.4, 0.6] * 3, [0, 0, 1, 1, 2, 2], DT)
    single = fr.make_operator_sum("I", 0.4, [0, 1, 2], DT)
    assert ops._u.shape == single._u.shape  # three state columns, not six
    assert ops._u.shape[1] == 3


@pytest.mark.parametrize("method,opts", METHOD_OPTIONS)
def test_two_terms_of_one_design_in_one_channel(method, opts):
    """I^a f + I^a g + D^b h in one channel (the same design twice keeps two inputs) = I^a (f + g) + D^b h."""
    x = _signal(n=800, inputs=3)
    ops = fr.make_operator_sum(["I", "I", "D"], [0.4, 0.4, 0.7], [0, 0, 0], DT, method=method, **opts)
    bank = fr.make_operator(["I", "D"], [0.4, 0.7], DT, method=method, **opts)
    y = np.array([ops.step(row) for row in x])[:, 0]
    ref = np.array([bank.step((row[0] + row[1], row[2])) for row in x]).sum(axis=1)
    assert np.max(np.abs(y - ref)) <= 1e-13 * np.max(np.abs(ref))


def test_channel_validation():
    with pytest.raises(ValueError, match=r"channel=\[0, 2\] leaves channel\(s\) \[1\] without a term"):
        fr.make_operator_sum("I", 0.5, [0, 2], DT)
    with pytest.raises(ValueError, match=r"channel=\[0, -1\] must be"):
        fr.make_operator_sum("I", 0.5, [0, -1], DT)
    with pytest.raises(ValueError, match=r"channel=3 must be"):
        fr.make_operator_sum("I", 0.5, 3, DT)
    with pytest.raises(ValueError, match=r"kind has 3 entries but channel has 2 \(one per input\)"):
        fr.make_operator_sum(["I", "D", "I"], 0.5, [0, 1], DT)
    with pytest.raises(ValueError, match=r"method='crone' is unknown"):
        fr.make_operator_sum("I", 0.5, [0], DT, method="crone")
