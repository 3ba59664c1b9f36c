"""PTTSMM (SPEC §6): the predefined-time guarantee on a single channel, the regularisation, the full plant."""
import math

import numpy as np
import pytest

from quadfo_mav.config import load_vehicle
from quadfo_mav.controllers import build_controller, load_gains
from quadfo_mav.controllers.predefined import phi
from quadfo_mav.controllers.pttsmm import PTTSMMChannel, switching_gains
from quadfo_mav.model import Coefficients

from controller_helpers import fly_step, paper_disturbance, step_metrics

P = load_vehicle()
C = Coefficients.of(P)
DT = 1e-3
lam, g = C.lam, P.gravity_m_s2
ATT = {"Tc": 0.8851, "Td": 0.5715, "q": 0.5, "qs": 0.5, "eps": 0.01}
POS = {"Tc": 2.0, "Td": 1.0, "q": 0.5, "qs": 0.5, "eps": 0.01}
CHANNELS = {
    "x": (POS, 1.0, lambda y, v: lam[8] * v),
    "z": (POS, 1.0, lambda y, v: lam[10] * v - g),
    "phi": (ATT, C.b[0], lambda y, v: lam[2] * v * v),
    "theta": (ATT, C.b[1], lambda y, v: lam[5] * v * v),
    "psi": (ATT, C.b[2], lambda y, v: lam[7] * v * v),
}


def run_channel(loop, b, f, d, e0, de0, T, k):
    n = int(round(T / DT))
    ch = PTTSMMChannel(loop, k, b)
    y, v = e0, de0
    out = np.zeros((n, 4))
    for i in range(n):
        fy = f(y, v)
        u, s = ch.update(y, v, -fy)
        a = fy + b * u + d(i * DT)
        out[i] = (i * DT, y, v, s)
        y += (v + 0.5 * a * DT) * DT
        v += a * DT
    return out.T


@pytest.mark.parametrize("name", list(CHANNELS))
@pytest.mark.parametrize("e0, de0", [(0.5, 0.0), (-2.0, 3.0), (0.05, -1.0)])
def test_single_channel_settles_within_Td_plus_Tc(name, e0, de0):
    """With |d| ≤ k (here d = 0.3 sin(2t) + 0.2, k = 1.2·0.5): s enters its quasi-sliding band (sign term:
    s moves ≤ (k + sup|d|)·dt per step, band 2(k + sup|d|)dt + 1e-3) before Td, and e enters the
    regularisation zone |e| < eps before Td + Tc, then stays there."""
    loop, b, f = CHANNELS[name]
    d = lambda t: 0.3 * math.sin(2.0 * t) + 0.2  # noqa: E731
    k = 1.2 * 0.5
    T = 2.0 * (loop["Td"] + loop["Tc"])
    t, e, de, s = run_channel(loop, b, f, d, e0, de0, T, k)
    band = 2.0 * (k + 0.5) * DT + 1e-3
    out_s = np.flatnonzero(np.abs(s) > band)
    t_s = (out_s[-1] + 1) * DT if out_s.size else 0.0
    out_e = np.flatnonzero(np.abs(e) >= loop["eps"])
    t_e = (out_e[-1] + 1) * DT if out_e.size else 0.0
    print(f"{name} e0={e0} de0={de0}: s in band after {t_s:.3f} s (Td {loop['Td']}), |e| < eps after {t_e:.3f} s "
          f"(Td + Tc {loop['Td'] + loop['Tc']:.3f})")
    assert t_s <= loop["Td"]
    assert t_e <= loop["Td"] + loop["Tc"]
    assert np.abs(e[int(round((loop["Td"] + loop["Tc"]) / DT)):]).max() < loop["eps"]


def test_on_the_manifold_the_error_follows_the_first_order_law():
    """After s = 0, ė = −Φ(e): e reaches eps at the predefined time formula's prediction (within 10 ms)."""
    loop, b, f = CHANNELS["phi"]
    e0 = 0.4
    # start on the manifold: ė0 = −Φ(e0)
    t, e, de, s = run_channel(loop, b, f, lambda t: 0.0, e0, -phi(e0, loop["q"], loop["Tc"]), 2.0, 0.0)
    kc = math.pi / (2 * loop["q"] * loop["Tc"])
    # time from e0 to eps under ė = −Φ(e): (2Tc/π)(atan(e0^q) − atan(eps^q))
    expected = 2 * loop["Tc"] / math.pi * (math.atan(e0 ** 0.5) - math.atan(loop["eps"] ** 0.5))
    t_eps = np.flatnonzero(np.abs(e) < loop["eps"])[0] * DT
    assert np.abs(s).max() < 0.01 and kc > 0
    assert t_eps == pytest.approx(expected, abs=0.01)


def test_switching_gain_auto_bounds_the_disturbance():
    c = build_controller("pttsmm", P, DT, disturbance=paper_disturbance, duration_s=80.0)
    assert c.switching_gain == pytest.approx((0.36, 0.24, 0.36, 0.6, 1.2 * 1.9, 1.8), rel=1e-3)
    assert build_controller("pttsmm", P, DT).switching_gain == (0.0,) * 6


def test_switching_gain_auto_adds_the_unmodelled_bound_to_the_profiles():
    """k: auto = k_margin·max|d| of the profile + position.k_unmodelled_m_s2 (x, y, z); a numeric k is the whole
    gain; the attitude loop has no unmodelled bound."""
    bound = (0.36, 0.24, 0.36, 0.6, 2.28, 1.8)
    g = {"position": {"k": "auto", "k_unmodelled_m_s2": (0.5, 0.5, 0.9)}, "attitude": {"k": "auto"}}
    assert switching_gains(g, bound) == pytest.approx((0.86, 0.74, 1.26, 0.6, 2.28, 1.8))
    assert switching_gains(g, (0.0,) * 6) == (0.5, 0.5, 0.9, 0.0, 0.0, 0.0)  # no profile: the declared bound alone
    fixed = {"position": {"k": (1.0, 2.0, 3.0), "k_unmodelled_m_s2": (0.5, 0.5, 0.9)}, "attitude": {"k": (4.0, 5.0, 6.0)}}
    assert switching_gains(fixed, bound) == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)


def test_a_real_autopilot_declares_the_unmodelled_disturbance_and_simulations_none():
    """The bundled file: k from the profile alone in every simulation and on the bundled SITL; on a real
    autopilot (attitude output, autopilot=True) plus the measured bound of pttsmm.yaml's attitude_output.autopilot."""
    torque = build_controller("pttsmm", P, DT, gains=load_gains("pttsmm"), disturbance=paper_disturbance,
                              duration_s=80.0)
    att_gains = load_gains("pttsmm", output="attitude", autopilot=True)
    att = build_controller("pttsmm", P, DT, gains=att_gains, disturbance=paper_disturbance, duration_s=80.0)
    extra = att_gains["position"]["k_unmodelled_m_s2"]
    for output in ("torque", "attitude"):
        assert load_gains("pttsmm", output=output)["position"]["k_unmodelled_m_s2"] == (0.0, 0.0, 0.0)
    assert min(extra) > 0.0 and extra[0] == extra[1]  # horizontal: the bias's direction is arbitrary
    assert att.switching_gain[:3] == pytest.approx([k + u for k, u in zip(torque.switching_gain[:3], extra)])
    assert att.switching_gain[3:] == torque.switching_gain[3:]


def test_full_plant_step():
    """Measured (config/controllers/pttsmm.yaml): 1 cm in 1.98 s, overshoot 0.33 mm, |e| over the last second
    0.33 mm, tilt 0.213 rad (lift-off transient, as PTFSMC), yaw within 1e-6 rad after 1 s, torque-saturated
    0.2 % of the time (lift-off). Bounds ~20 % above."""
    settle, overshoot, final, tilt, yaw, sat = step_metrics(fly_step("pttsmm"))
    assert settle < 2.4
    assert overshoot < 4e-4
    assert final < 4e-4
    assert tilt < 0.25
    assert yaw < 1e-5
    assert sat < 0.003
