"""Metrics (SPEC §8) on synthetic series whose values are known in closed form."""
import json
import math

import numpy as np
import pytest

from quadfo_mav.metrics import compute_metrics, definitions
from quadfo_mav.state import SAT_TILT
from quadfo_mav.state import SAT_ROTOR
from quadfo_mav.timeseries import TimeSeries

DT = 1e-3
TAU = 0.5          # first-order step response time constant (x)
ZETA, WN = 0.3, 4.0  # underdamped second-order response (y)
TAU_S = 0.25       # σ_x decay


def zeros(n, k=None):
    return np.zeros(n) if k is None else np.zeros((n, k))


def synthetic(duration=10.0):
    t = np.arange(int(round(duration / DT)) + 1) * DT
    n = t.size
    pos, ref = zeros(n, 3), zeros(n, 3)
    # x: step 0 -> 1 at t = 0, first-order response.
    ref[:, 0] = 1.0
    pos[:, 0] = 1.0 - np.exp(-t / TAU)
    # y: holds 0.5 until 5 s, then steps to 0.2: an underdamped response of amplitude -0.3.
    ref[:, 1] = np.where(t < 5.0, 0.5, 0.2)
    pos[:, 1] = 0.5
    s = t[t >= 5.0] - 5.0
    wd = WN * math.sqrt(1 - ZETA**2)
    step = 1 - np.exp(-ZETA * WN * s) * (np.cos(wd * s) + ZETA / math.sqrt(1 - ZETA**2) * np.sin(wd * s))
    pos[t >= 5.0, 1] = 0.5 - 0.3 * step
    # z: exactly on its constant reference.
    ref[:, 2] = pos[:, 2] = 0.6
    euler, sp = zeros(n, 3), zeros(n, 3)
    sp[:, 0] = euler[:, 0] = 0.1 * np.sin(t)      # φ follows its setpoint exactly
    euler[:, 2], sp[:, 2] = math.pi - 0.01, -math.pi + 0.01  # ψ error wraps to -0.02
    sigma = zeros(n, 6)
    sigma[:, 0] = np.exp(-t / TAU_S)
    thrust = np.full(n, 20.0)
    torque = zeros(n, 3)
    torque[:, 0] = 0.5 * np.sin(2 * np.pi * 2.0 * t)  # 2 Hz, 20 whole periods
    sat = np.zeros(n, dtype=np.int64)
    sat[(t >= 2.0) & (t < 3.0)] |= SAT_TILT
    sat[t < 0.5] |= SAT_ROTOR
    return TimeSeries(
        t_s=t, pos_nwu_m=pos, vel_nwu_m_s=zeros(n, 3), euler_rad=euler, euler_rate_rad_s=zeros(n, 3),
        ref_pos_nwu_m=ref, ref_vel_nwu_m_s=zeros(n, 3), ref_acc_nwu_m_s2=zeros(n, 3),
        ref_yaw_rad=np.full(n, -math.pi + 0.01), euler_sp_rad=sp, thrust_n=thrust, torque_flu_nm=torque,
        saturation=sat, sigma=sigma, meta={"step_times_s": [0.0, 5.0]},
    )


@pytest.fixture(scope="module")
def m():
    return compute_metrics(synthetic())


def test_integrals_of_a_first_order_step(m):
    x = m["x"]
    # Trapezoid rule on a 1 ms grid: error dt²/12 |f'(0)| (1.3e-7 relative for ISE, less for IAE).
    assert x["iae"] == pytest.approx(TAU, rel=1e-6)
    assert x["ise"] == pytest.approx(TAU / 2, rel=2e-6)
    assert x["itae"] == pytest.approx(TAU**2, rel=1e-5)
    assert x["rmse"] == pytest.approx(math.sqrt(TAU / 2 / 10.0), rel=1e-6)
    assert x["max_abs_err"] == pytest.approx(math.exp(-1.0 / TAU), rel=1e-9)  # after the first second


def test_settling_bands_and_overshoot(m):
    x, y, z = m["x"], m["y"], m["z"]
    assert m["step_times_s"] == [0.0, 5.0]
    assert x["step_amplitude"] == [1.0, 0.0]
    # 2 % band: exp(-t/τ) = 0.02; absolute 1 cm band: exp(-t/τ) = 0.01 — both to within one sample.
    assert x["settling_s"][0] == pytest.approx(-TAU * math.log(0.02), abs=DT)
    assert x["settling_abs_s"][0] == pytest.approx(-TAU * math.log(0.01), abs=DT)
    assert x["settling_s"][1] is None           # x did not step at 5 s ...
    assert x["settling_abs_s"][1] == 0.0        # ... and stayed within 1 cm
    assert x["overshoot"] == [0.0, None]
    # y: a negative step of 0.3 m with ζ = 0.3: overshoot exp(-πζ/sqrt(1-ζ²)) = 37.2 %.
    assert y["step_amplitude"][1] == pytest.approx(-0.3)
    assert y["overshoot"][1] == pytest.approx(math.exp(-math.pi * ZETA / math.sqrt(1 - ZETA**2)), rel=1e-4)
    assert y["settling_s"][0] is None and y["overshoot"][0] is None
    # Envelope bound of the 2 % settling time: exp(-ζωn t)/sqrt(1-ζ²) = 0.02 is an upper bound.
    bound = -math.log(0.02 * math.sqrt(1 - ZETA**2)) / (ZETA * WN)
    assert 0.5 * bound < y["settling_s"][1] <= bound
    assert z["settling_s"] == [None, None] and z["settling_abs_s"] == [0.0, 0.0]
    assert z["rmse"] == 0.0 and z["max_abs_err"] == 0.0


def test_steady_error_and_window_ends(m):
    x = m["x"]
    # Max over the window's last second: samples 3.999 .. 4.999 (the window ends before the 5 s step).
    assert x["steady_abs_err"][0] == pytest.approx(math.exp(-3.999 / TAU), rel=1e-12)
    assert m["y"]["steady_abs_err"][0] == 0.0


def test_angles_and_yaw_wrap(m):
    assert m["phi"]["rmse"] == 0.0 and m["phi"]["settling_s"][0] == 0.0
    assert m["phi"]["overshoot"] == [None, None]
    assert m["phi"]["step_amplitude"][0] == pytest.approx(0.1, rel=1e-4)  # largest setpoint excursion
    assert m["psi"]["max_abs_err"] == pytest.approx(0.02, abs=1e-12)     # wrapped, not 2π − 0.02
    assert m["psi"]["settling_abs_s"] == [None, None]                     # 0.02 rad never within 0.01


def test_sigma_settling(m):
    assert m["x"]["sigma_peak"][0] == 1.0
    assert m["x"]["sigma_settling_s"][0] == pytest.approx(TAU_S * math.log(50.0), abs=DT)  # 2 % of the peak
    assert m["x"]["sigma_settling_s"][1] == 0.0  # peak 1.4e-9 in the window: under the 1e-3 floor at once
    assert m["y"]["sigma_settling_s"] == [0.0, 0.0]  # σ_y ≡ 0 while σ_x is not: a real σ that is zero


def test_controls_and_saturation(m):
    assert m["thrust"]["effort"] == pytest.approx(400.0 * 10.0)
    assert m["thrust"]["total_variation"] == 0.0
    assert m["tau_phi"]["effort"] == pytest.approx(0.25 * 10.0 / 2, rel=1e-6)
    assert m["tau_phi"]["total_variation"] == pytest.approx(4 * 0.5 * 2.0 * 10.0, rel=1e-5)
    assert m["saturation_s"]["tilt"] == pytest.approx(1.0, abs=1.5 * DT)
    assert m["saturation_s"]["rotor"] == pytest.approx(0.5, abs=1.5 * DT)
    assert m["saturation_s"]["thrust"] == 0.0
    assert m["saturation_s"]["any"] == pytest.approx(1.5, abs=3 * DT)


def test_no_sigma_means_null_and_json_is_strict():
    s = synthetic(3.0)
    s.sigma = None
    m = compute_metrics(s, step_times_s=[0.0])
    assert m["x"]["sigma_settling_s"] == [None] and m["x"]["sigma_peak"] == [None]
    json.dumps(m, allow_nan=False)
    json.dumps(definitions(), allow_nan=False)


def test_truncated_and_empty_series():
    s = synthetic(2.0)
    s.meta["diverged_at_s"] = 1.234
    m = compute_metrics(s)
    assert m["diverged_at_s"] == 1.234 and m["step_times_s"] == [0.0]  # the 5 s step is past the end
    empty = compute_metrics(s.head(0))
    assert empty["samples"] == 0 and "x" not in empty


def test_series_validates_shapes():
    s = synthetic(1.0)
    with pytest.raises(ValueError, match="pos_nwu_m has shape"):
        TimeSeries(**{**{k: getattr(s, k) for k in ("t_s", "vel_nwu_m_s", "euler_rad", "euler_rate_rad_s",
                                                       "ref_pos_nwu_m", "ref_vel_nwu_m_s", "ref_acc_nwu_m_s2",
                                                       "ref_yaw_rad", "euler_sp_rad", "thrust_n", "torque_flu_nm",
                                                       "saturation")}, "pos_nwu_m": np.zeros((len(s), 2))})


def test_npz_round_trip(tmp_path):
    s = synthetic(1.0)
    s.save_npz(tmp_path / "s.npz")
    back = TimeSeries.load_npz(tmp_path / "s.npz")
    assert back.meta == s.meta and back.ctrl_error is None
    assert compute_metrics(back) == compute_metrics(s)


def test_settling_needs_a_dwell_in_the_band():
    from quadfo_mav.metrics import _settle
    t = np.arange(0, 10.0, DT)
    ringing = np.abs(np.sin(3.0 * t))            # leaves the 0.1 band every period
    quiet = np.where(t < 9.8, ringing, 0.0)      # in band only for the last 0.2 s
    assert _settle(t, quiet, 0.1, 0.0, 0.5) is None
    assert _settle(t, quiet, 0.1, 0.0, 0.1) == pytest.approx(9.8, abs=DT)
    calm = np.where(t < 9.0, ringing, 0.0)       # in band for the last second: settled
    assert _settle(t, calm, 0.1, 0.0, 0.5) == pytest.approx(9.0, abs=DT)


def test_ground_contact_and_airborne_angle_errors():
    s = synthetic()
    on_ground = s.t_s >= 7.0
    s.pos_nwu_m[on_ground, 2] = s.ref_pos_nwu_m[on_ground, 2] = 0.0
    s.euler_sp_rad[on_ground, 1] = 0.4               # the controller asks for tilt the ground does not allow
    m = compute_metrics(s)
    assert m["ground_contact_s"] == pytest.approx(3.0, abs=1.5 * DT)
    assert m["ground_contact_by_step_s"][0] == 0.0 and m["ground_contact_by_step_s"][1] == pytest.approx(3.0, abs=1.5 * DT)
    assert m["on_ground_at_step_end"] == [False, True]
    assert m["theta"]["max_abs_err"] == pytest.approx(0.4) and m["theta"]["iae"] == pytest.approx(1.2, abs=1e-3)
    assert m["theta"]["max_abs_err_airborne"] == 0.0 and m["theta"]["iae_airborne"] == pytest.approx(0.0, abs=1e-3)
