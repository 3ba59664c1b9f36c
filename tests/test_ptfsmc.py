"""PTFSMC (SPEC §5): each channel alone, the six-channel controller, its gains and the full-plant step.

Single-channel tests use the paper's Table 2 values (attitude Tc 0.8851, Td 0.5715, γ 10.5524; position Tc 2,
Td 1, γ 5; α 0.4; q = qs = 0.5) on ``ÿ = f(y, ẏ) + b u + d`` with each channel's own λ and b, integrated
exactly for the acceleration held over each 1 ms step.
"""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from scipy.integrate import solve_ivp

from quadfo_mav.config import ConfigError, load_vehicle
from quadfo_mav.controllers import CONTROLLERS, build_controller, load_gains
from quadfo_mav.controllers.predefined import phi
from quadfo_mav.controllers.ptfsmc import PTFSMCChannel, fractional_options
from quadfo_mav.controllers.switching_gain import fractional_switching_gain, jump_mask
from quadfo_mav.fractional import apply
from quadfo_mav.model import Coefficients, allocate
from quadfo_mav.plant import NO_DISTURBANCE, Plant
from quadfo_mav.state import Reference, VehicleState

from controller_helpers import fly_paper, fly_step, paper_disturbance, step_metrics

P = load_vehicle()
C = Coefficients.of(P)
DT = 1e-3
ATT = {"Tc": 0.8851, "Td": 0.5715, "gamma": 10.5524, "alpha": 0.4, "q": 0.5, "qs": 0.5}
POS = {"Tc": 2.0, "Td": 1.0, "gamma": 5.0, "alpha": 0.4, "q": 0.5, "qs": 0.5}
lam, g = C.lam, P.gravity_m_s2
# name: (loop, b, f(y, ẏ)) with the other channels at rest
CHANNELS = {
    "x": (POS, 1.0, lambda y, v: lam[8] * v),
    "y": (POS, 1.0, lambda y, v: lam[9] * v),
    "z": (POS, 1.0, lambda y, v: lam[10] * v - g),
    "phi": (ATT, C.b[0], lambda y, v: lam[2] * v * v),
    "theta": (ATT, C.b[1], lambda y, v: lam[5] * v * v),
    "psi": (ATT, C.b[2], lambda y, v: lam[7] * v * v),
}


def run_channel(loop, b, f, d, y0, T, h):
    """Closed loop of one channel (reference 0): arrays t, e, ė, σ, u."""
    n = int(round(T / DT))
    ch = PTFSMCChannel(loop, DT, h, b)
    y, v = y0, 0.0
    out = np.zeros((n, 5))
    for k in range(n):
        t = k * DT
        fy = f(y, v)
        u, s = ch.update(y, v, -fy)
        a = fy + b * u + d(t)
        out[k] = (t, y, v, s, u)
        y += (v + 0.5 * a * DT) * DT
        v += a * DT
    return out.T


def sup_fractional(d, alpha, T, t_from):
    """max over t ≥ t_from of |D^(1−α) d| as the controller's operator computes it (zero history)."""
    ts = np.arange(int(round(T / DT)) + 1) * DT
    y = np.abs(apply("D", 1.0 - alpha, np.concatenate([[0.0], [d(t) for t in ts]]), DT))[1:]
    return float(y[ts >= t_from].max())


@pytest.mark.parametrize("name", list(CHANNELS))
def test_each_channel_sigma_reaches_a_small_band_within_Td(name):
    """A large smooth disturbance pulse on [0, t1] pushes σ away (h does not bound it there); from t1 on h
    bounds |D^(1−α) d| (SPEC §5 condition), so σ must be inside the quasi-sliding band by t1 + Td and stay.
    The band: a sampled reaching law moves σ by up to (h + |D^(1−α) d|)·dt per step, so |σ| ≤ 2(h + sup)dt
    plus 1e-3 for the Φs term."""
    loop, b, f = CHANNELS[name]
    t1 = 0.5
    amp = 30.0 if loop is ATT else 5.0
    d = lambda t: (amp * math.sin(math.pi * t / t1) ** 2 if t < t1 else 0.0) + 0.3 * math.sin(1.5 * t)  # noqa: E731
    T = t1 + 2.0 * loop["Td"]
    sup = sup_fractional(d, loop["alpha"], T, t1)
    h = 1.2 * sup
    t, e, de, s, u = run_channel(loop, b, f, d, 0.0, T, h)
    band = 2.0 * (h + sup) * DT + 1e-3
    k1 = int(round(t1 / DT))
    assert np.abs(s[:k1]).max() > 10.0 * band  # the pulse really displaced σ
    late = np.flatnonzero(np.abs(s[k1:]) > band)
    reach = (late[-1] + 1) * DT if late.size else 0.0
    print(f"{name}: |σ(t1)| = {abs(s[k1]):.3f}, in band {band:.4f} after t1 + {reach:.3f} s (Td {loop['Td']} s)")
    assert reach <= loop["Td"]
    assert np.all(np.isfinite(u))


@pytest.mark.parametrize("name", ["x", "phi"])
def test_on_the_manifold_the_error_is_second_order_not_predefined_time(name):
    """SPEC §5 caveat, measured. Started on σ = 0 (zero operator history) with e(0) = e0, no disturbance,
    h = 0: σ stays ~0 and e follows ë + γė + Φ_{q,Tc}(e) = 0 (checked against an independent ODE solution).
    That equation is second order; with Table 2's γ its slow mode makes e take several Tc to settle, not < Tc
    as the paper's Theorem 1 claims."""
    loop, b, f = CHANNELS[name]
    e0 = 0.3 if loop is POS else 0.1
    T = 12.0
    t, e, de, s, u = run_channel(loop, b, f, lambda t: 0.0, e0, T, 0.0)
    gam, q, Tc = loop["gamma"], loop["q"], loop["Tc"]
    sol = solve_ivp(lambda _, z: (z[1], -gam * z[1] - phi(z[0], q, Tc)), (0.0, T), (e0, 0.0),
                    t_eval=t, rtol=1e-9, atol=1e-12, max_step=DT)
    assert np.abs(s).max() < 1e-2 * e0  # stayed on the manifold (up to the sampling)
    assert np.abs(e - sol.y[0]).max() < 2e-3 * e0  # and obeyed the second-order manifold dynamics
    settle = lambda band: (np.flatnonzero(np.abs(e) > band)[-1] + 1) * DT  # noqa: E731
    t2, t_abs = settle(0.02 * e0), settle(1e-3)
    print(f"{name}: e0 = {e0}, settles to 2 % in {t2:.2f} s, to 1e-3 in {t_abs:.2f} s; Tc = {Tc} s")
    assert t2 > Tc  # the paper's predefined-time claim for e does not hold on its own manifold


@pytest.mark.parametrize("method,powers", [("sumexp", None), ("oustaloup", None), ("gl", None),
                                           ("sumexp", {"q": 0.3, "qs": 0.7})])
def test_six_channel_controller_matches_the_single_channel_law(method, powers):
    """The inlined six-channel update computes, channel by channel, what PTFSMCChannel computes (each operator
    its own make_operator bank, stepped twice per tick): with every fractional method, and off the default
    q = qs = 1/2."""
    gains = load_gains("ptfsmc")
    for loop in ("position", "attitude") if powers else ():
        gains[loop] = {**gains[loop], **powers}
    ctrl = build_controller("ptfsmc", P, DT, gains=gains, fractional_method=method)
    h = ctrl.switching_gain
    opts = fractional_options(gains, method)
    cx = PTFSMCChannel(gains["position"], DT, h[0], 1.0, method, **opts)
    cz = PTFSMCChannel(gains["position"], DT, h[2], 1.0, method, **opts)
    cphi = PTFSMCChannel(gains["attitude"], DT, h[3], C.b[0], method, **opts)
    plant = Plant(P)
    x = plant.initial_state()
    for k in range(1500):
        t = k * DT
        s = plant.to_vehicle_state(t, x)
        ref = Reference(t, (0.6, 0.3, 0.6) if t < 0.7 else (0.2, 0.3, 0.8), yaw_rad=0.001)
        out = ctrl.update(s, ref)
        cmd = out.command
        ux, sx = cx.update(s.pos_nwu_m[0] - ref.pos_nwu_m[0], s.vel_nwu_m_s[0], -lam[8] * s.vel_nwu_m_s[0])
        uz, sz = cz.update(s.pos_nwu_m[2] - ref.pos_nwu_m[2], s.vel_nwu_m_s[2], g - lam[10] * s.vel_nwu_m_s[2])
        _, sphi = cphi.update(s.euler_rad[0] - cmd.euler_sp_rad[0], s.euler_rate_rad_s[0] - cmd.euler_rate_sp_rad_s[0], 0.0)
        assert out.sigma[0] == pytest.approx(sx, rel=1e-9, abs=1e-12)
        assert out.sigma[2] == pytest.approx(sz, rel=1e-9, abs=1e-12)
        assert out.sigma[3] == pytest.approx(sphi, rel=1e-9, abs=1e-12)
        assert ctrl.virtual_acc[0] == pytest.approx(ux, rel=1e-9, abs=1e-12)
        assert ctrl.virtual_acc[2] == pytest.approx(uz, rel=1e-9, abs=1e-12)
        w, _ = allocate(P, cmd.thrust_n, cmd.torque_flu_nm)
        x = plant.step(x, w, NO_DISTURBANCE, DT)


def test_switching_gain_auto_is_the_margin_times_the_bound():
    d_sine = lambda t: (0.0, 0.0, 0.5 * math.sin(2.0 * t), 0.2 * math.cos(t), 0.0, 0.0)  # noqa: E731
    h = fractional_switching_gain(d_sine, 10.0, DT, 0.4, 0.3, "sumexp", margin=1.2)
    assert h[0] == h[1] == h[4] == h[5] == 0.0
    assert h[2] == pytest.approx(1.2 * sup_fractional(lambda t: 0.5 * math.sin(2.0 * t), 0.4, 10.0, 0.0))
    assert h[3] == pytest.approx(1.2 * sup_fractional(lambda t: 0.2 * math.cos(t), 0.3, 10.0, 0.0))
    # a step: the plain supremum is the sampled singularity; with a 1 s window, the tail Δ·w^(α−1)/Γ(α)
    d_step = lambda t: (0.5 if t >= 1.0 else 0.0,) + (0.0,) * 5  # noqa: E731
    plain = fractional_switching_gain(d_step, 5.0, DT, 0.4, 0.4, "sumexp", margin=1.0)[0]
    windowed = fractional_switching_gain(d_step, 5.0, DT, 0.4, 0.4, "sumexp", margin=1.0,
                                         exclude_after_jump_s=(1.0, 1.0))[0]
    assert plain > 25.0  # ~ 0.5·dt^(−0.6)/Γ(1.4)
    assert windowed == pytest.approx(0.5 / math.gamma(0.4), rel=2e-2)
    mask = jump_mask(np.array([[0.0], [0.0], [1.0], [1.0], [1.0]]), DT, 2 * DT)
    assert mask[:, 0].tolist() == [False, False, True, True, False]


def test_paper_profile_gains_of_both_presets():
    prof = paper_disturbance
    paper = build_controller("ptfsmc", P, DT, gains=load_gains("ptfsmc", {"preset": "paper"}),
                             disturbance=prof, duration_s=80.0)
    tuned = build_controller("ptfsmc", P, DT, gains=load_gains("ptfsmc", {"preset": "tuned"}),
                             disturbance=prof, duration_s=80.0)
    assert min(paper.switching_gain) > 20.0  # set by the jumps of eq. 50
    assert max(tuned.switching_gain) < 1.0 and min(tuned.switching_gain) > 0.1
    none = build_controller("ptfsmc", P, DT)
    assert none.switching_gain == (0.0,) * 6


@pytest.mark.parametrize("override, key, shown", [
    ({"presets": {"tuned": {"attitude": {"alpha": 1.5}}}}, "presets.tuned.attitude.alpha", "(0, 1)"),
    ({"presets": {"paper": {"position": {"q": 0.0}}}}, "presets.paper.position.q", "(0, 1)"),
    ({"presets": {"paper": {"position": {"Td": -1.0}}}}, "presets.paper.position.Td", "(0, 10000]"),
    ({"presets": {"paper": {"position": {"h": "always"}}}}, "presets.paper.position.h", "'auto' or"),
    ({"preset": "best"}, "preset", "one of 'paper', 'tuned'"),
    ({"gain": 3}, "gain", "allowed keys"),
])
def test_invalid_gains_name_file_key_value_and_range(override, key, shown):
    with pytest.raises(ConfigError) as err:
        load_gains("ptfsmc", override)
    msg = str(err.value)
    assert "ptfsmc.yaml" in msg and key in msg and shown in msg


def test_controller_registry_and_errors():
    assert CONTROLLERS == ("ptfsmc", "pttsmm", "pid")
    with pytest.raises(ConfigError, match="unknown controller"):
        build_controller("lqr", P, DT)
    with pytest.raises(ConfigError, match="dt_s"):
        build_controller("ptfsmc", P, 0.0)
    with pytest.raises(ConfigError, match="fractional method"):
        build_controller("ptfsmc", P, DT, fractional_method="fft")
    for method in ("sumexp", "oustaloup", "gl"):
        c = build_controller("ptfsmc", P, DT, fractional_method=method)
        assert c.name == "ptfsmc" and c.dt_s == DT and c.fractional_method == method


def test_full_plant_step():
    """Measured (tuned preset, sumexp): settles to 1 cm in 3.28 s, overshoot 2.3 mm, |e| over the last second
    0.1 mm, tilt 0.171 rad (at lift-off, 0.18 s: the ground holds the vehicle level while the attitude
    reference already tilts), yaw within 3e-6 rad of ψd after 1 s, torque-saturated 0.2 % of the time (the
    same lift-off transient). Bounds ~20 % above those, so a regression in speed, damping or accuracy fails."""
    settle, overshoot, final, tilt, yaw, sat = step_metrics(fly_step("ptfsmc"))
    assert settle < 4.0
    assert overshoot < 0.004
    assert final < 5e-4
    assert tilt < 0.2
    assert yaw < 1e-5
    assert sat < 0.005


def test_paper_preset_fails_where_the_tuned_one_flies():
    """Why ptfsmc.yaml defaults to the tuned preset: 20 s of the paper scenario. Measured: paper preset tilt- or
    torque-saturated 98 % of the time with errors up to 26 cm where the reference holds; tuned 0.5 %, 0.3 mm."""
    results = {}
    for preset in ("paper", "tuned"):
        ctrl = build_controller("ptfsmc", P, DT, gains=load_gains("ptfsmc", {"preset": preset}),
                                disturbance=paper_disturbance, duration_s=80.0)
        t, err, sat = fly_paper(ctrl, 20.0)
        hold = (t % 10.0) > 7.0  # the last 3 s before each reference step
        results[preset] = ((sat > 0).mean(), np.abs(err[hold]).max())
    assert results["paper"][0] > 0.8 and results["paper"][1] > 0.05
    assert results["tuned"][0] < 0.02 and results["tuned"][1] < 0.001


_state = st.floats(allow_nan=False, allow_infinity=False)
_vec = st.tuples(_state, _state, _state)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(pos=_vec, vel=_vec, eul=_vec, rates=_vec, om=_state, rpos=_vec, rvel=_vec, racc=_vec, yaw=_state)
def test_never_outputs_nan_for_finite_inputs(pos, vel, eul, rates, om, rpos, rvel, racc, yaw):
    for name in CONTROLLERS:
        ctrl = _CTRLS[name]
        ctrl.reset()
        for k in range(3):
            s = VehicleState(k * DT, pos, vel, eul, rates, om)
            out = ctrl.update(s, Reference(k * DT, rpos, rvel, racc, yaw, 0.0, 0.0))
            cmd = out.command
            vals = (cmd.thrust_n, *cmd.torque_flu_nm, *cmd.euler_sp_rad, *cmd.euler_rate_sp_rad_s)
            assert all(math.isfinite(v) for v in vals), (name, vals)
            assert all(math.isfinite(v) for v in out.sigma)
            assert P.thrust_min_n <= cmd.thrust_n <= P.thrust_max_n


_CTRLS = {name: build_controller(name, P, DT) for name in CONTROLLERS}


def test_the_disturbance_profile_is_sampled_once_per_scenario():
    """sample_disturbance remembers a scenario's bound profile (every gain set of a tune is designed for the
    same one): the same read-only samples again, another scenario or step sampled anew, a plain function
    every time; a controller built twice gets the same switching gains."""
    from quadfo_mav.controllers.switching_gain import sample_disturbance
    from quadfo_mav.experiment import prepare

    sc = prepare(controllers=["ptfsmc"], duration_s=2.0).scenario
    a = sample_disturbance(sc.disturbance, 1e-3, 2.0)
    assert sample_disturbance(sc.disturbance, 1e-3, 2.0) is a and not a.flags.writeable
    assert np.array_equal(a, [sc.disturbance(k * 1e-3) for k in range(2001)])
    other = sc.replace(disturbance_scale=2.0)
    b = sample_disturbance(other.disturbance, 1e-3, 2.0)
    assert b is not a and np.array_equal(b, 2.0 * a)
    assert sample_disturbance(sc.disturbance, 2e-3, 2.0).shape == (1001, 6)
    f = lambda t: sc.disturbance(t)  # noqa: E731
    assert sample_disturbance(f, 1e-3, 2.0) is not sample_disturbance(f, 1e-3, 2.0)
    v = load_vehicle()
    c1, c2 = (build_controller("ptfsmc", v, 0.004, disturbance=sc.disturbance, duration_s=2.0) for _ in range(2))
    assert c1.switching_gain == c2.switching_gain
