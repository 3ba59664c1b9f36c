"""Sensing regimes (quadfo_mav.sensing): config validation, the gps estimator's error statistics on a seeded
batch, determinism, and a bundled-SITL flight with --sensors gps recording ground truth."""
from __future__ import annotations

import asyncio
import json

import numpy as np
import pytest

from quadfo_mav.config import ConfigError
from quadfo_mav.sensing import gps_init, gps_step, load_sensors, mocap_step
from quadfo_mav.sensing.estimator import POS, bias_fuse, bias_predict, kf_init, kf_predict, kf_update
from quadfo_mav.truth import estimation_error


def test_bundled_profiles_load_and_the_command_line_wins():
    s = load_sensors()
    assert s.profile == "perfect"
    assert load_sensors(profile="gps").profile == "gps"
    assert load_sensors({"profile": "mocap"}).profile == "mocap"
    assert s.gps.gps.pos_noise_m[0] == 0.2 and s.gps.gps.pos_noise_m[2] == 0.5  # issue 11's figures
    # PX4 SIH's IMU is anisotropic in body axes (docs/sensing.md): y noisier than x, roll rate than pitch rate
    assert s.gps.imu.accel_noise_m_s2_rt_hz[1] > 3 * s.gps.imu.accel_noise_m_s2_rt_hz[0]
    assert s.gps.imu.gyro_noise_rad_s_rt_hz[0] > 1.9 * s.gps.imu.gyro_noise_rad_s_rt_hz[1]


@pytest.mark.parametrize("override, match", [
    ({"gps": {"gps": {"pos_noise_m": [0.2, -1, 0.5]}}},
     r"key 'gps.gps.pos_noise_m' = \[0.2, -1, 0.5\] is not allowed: expected a list of 3 numbers, each a number in \[0, 100\] m"),
    ({"gps": {"imu": {"accel_noise_m_s2_rt_hz": 0.1}}}, r"key 'gps.imu.accel_noise_m_s2_rt_hz' = 0.1 is not allowed"),
    ({"profile": "lidar"}, r"key 'profile' = 'lidar' is not allowed: expected one of 'perfect', 'mocap', 'gps'"),
    ({"mocap": {"pos_noise": 0.1}}, r"unknown key 'mocap.pos_noise'"),
    ({"gps": {"estimator_rate_hz": 5}}, r"must not exceed gps.estimator_rate_hz"),
])
def test_bad_values_name_the_file_key_value_and_range(override, match):
    with pytest.raises(ConfigError, match=match) as e:
        load_sensors(override)
    assert "sensors.yaml (with overrides)" in str(e.value)


def test_kalman_update_pulls_toward_the_measurement_and_shrinks_the_variance():
    s = kf_init(np.zeros((2, 3)), np.zeros((2, 3)), np.full(3, 1.0), np.full(3, 1.0), 0.01)
    s = kf_predict(s, np.zeros((2, 3)), 0.01, 0.1, 0.0)
    z = np.ones((2, 3))
    u = kf_update(s, POS, z, np.array([1.0, np.inf, 1.0]), valid=np.array([True, False]))
    assert u.x[0, 0, POS] == pytest.approx(0.5, rel=1e-3) and u.x[0, 1, POS] == 0.0  # inf variance: not measured
    assert (u.x[1] == s.x[1]).all() and (u.P[1] == s.P[1]).all()  # invalid flight untouched
    assert u.P[0, 0, POS, POS] == pytest.approx(0.5, rel=1e-3)


def test_height_bias_follows_a_sensor_offset_and_its_variance_stays_capped():
    """EKF2's single-state bias estimator: it converges on a constant offset, rejects a 3-sigma outlier, and its
    variance never exceeds the cap (the sensor's own measurement variance)."""
    b, v = np.zeros(2), np.full(2, 1e-8)
    for _ in range(2000):
        v = bias_predict(v, 0.13, 0.05, 12.25)
        b, v = bias_fuse(b, v, np.array([1.0, 1.0]), np.full(2, 12.25), 12.25)
    assert b == pytest.approx([1.0, 1.0], abs=0.1) and (v <= 12.25).all()
    b2, v2 = bias_fuse(b, v, np.array([1.0, 1e3]), np.full(2, 12.25), 12.25)
    assert b2[1] == b[1] and v2[1] == v[1]  # outside the gate: not fused
    assert (bias_predict(np.full(2, 12.0), 10.0, 1.0, 12.25) == 12.25).all()


def _hover_batch(n, seconds, seed=3, overrides=None):
    cfg = load_sensors(overrides, "gps").gps
    rng = np.random.default_rng(seed)
    st = gps_init(rng, n, cfg)
    k = int(seconds * cfg.estimator_rate_hz)
    pos = np.zeros((n, 3))
    pos[:, 2] = 1.0
    z3 = np.zeros((n, 3))
    est = np.empty((k, n, 3))
    for i in range(k):
        st, e = gps_step(st, rng, cfg, pos, z3, z3, z3, z3, 9.81)
        est[i] = e.pos_nwu_m
    return np.arange(k) * cfg.dt_s, est, pos


def test_gps_estimate_error_is_tens_of_centimetres_and_low_frequency():
    """Seeded batch of 16 hovers, 45 s: the error is PX4-SIH-like, within a factor of 2 of EKF2's medians on
    each axis (docs/sensing.md: 11 / 18 / 22 cm, τ 4-5 s), y larger than x as in every PX4 SIH flight (its IMU
    is noisier along body y), and far slower than the GPS samples."""
    t, est, pos = _hover_batch(16, 45.0)
    keep = t > 5.0
    rms, tau = [], []
    for j in range(est.shape[1]):
        e = estimation_error(t[keep], est[keep, j], np.broadcast_to(pos[j], (keep.sum(), 3)))
        rms.append([e[a]["rms"] for a in "xyz"])
        tau.append([e[a]["tau_s"] or np.inf for a in "xyz"])
    rms, tau = np.median(rms, axis=0), np.median(tau, axis=0)
    assert 0.055 < rms[0] < 0.22 and 0.0915 < rms[1] < 0.366, rms
    assert rms[1] > 1.5 * rms[0], rms
    assert 0.11 < rms[2] < 0.44, rms
    assert (tau > 1.0).all(), tau


def _height_error(overrides, n=16, seconds=60.0):
    t, est, pos = _hover_batch(n, seconds, seed=11, overrides={"gps": overrides})
    return (est[t > 5.0, :, 2] - pos[:, 2])


def test_a_drifting_barometer_moves_its_bias_not_the_height_estimate():
    """The baro-drift ground contact (docs/offboard.md "Landing on the gps profile"): with the barometer fused as
    the height reference, the estimate followed its drift and flew the vehicle into the ground while it read
    0.6 m. With GNSS as the reference (EKF2_HGT_REF, the default) a barometer drifting 1.5 m (1 sigma) leaves the
    height error as it is without drift, and never as large as the paper's 0.6 m flight level; the same drift with
    the barometer as the reference is followed (the check fails for the old design)."""
    drift = {"drift_sigma_m": 1.5, "drift_time_constant_s": 30.0}
    quiet = _height_error({"baro": {"drift_sigma_m": 0.0}})
    gnss = _height_error({"baro": drift})
    baro = _height_error({"baro": drift, "filter": {"height_reference": "baro"}})
    rms = lambda e: float(np.median(np.sqrt((e * e).mean(axis=0))))
    assert rms(gnss) < 1.15 * rms(quiet), (rms(gnss), rms(quiet))
    assert np.abs(gnss).max() < 0.6, np.abs(gnss).max()
    assert rms(baro) > 2 * rms(gnss) and np.abs(baro).max() > 1.0, (rms(baro), rms(gnss))


def test_gps_pipeline_is_deterministic_and_batch_rows_are_independent_flights():
    _, a, _ = _hover_batch(3, 2.0, seed=5)
    _, b, _ = _hover_batch(3, 2.0, seed=5)
    assert (a == b).all()
    assert not np.allclose(a[:, 0], a[:, 1])


def test_mocap_is_millimetre_grade():
    cfg = load_sensors(profile="mocap").mocap
    z = np.zeros((20000, 3))
    e = mocap_step(np.random.default_rng(0), cfg, z, z, z, z)
    assert np.std(e.pos_nwu_m) == pytest.approx(0.001, rel=0.05)
    assert np.std(e.euler_rad) == pytest.approx(0.001, rel=0.05)


def test_sitl_flight_with_gps_sensing_records_the_estimate_error(tmp_path):
    """--sensors gps in the bundled SITL: the published estimate differs from the truth by a wandering error
    of centimetres to decimetres, and the run directory says so."""
    from quadfo_mav.offboard.flight import plan_from_options
    from quadfo_mav.offboard.session import run_flight

    plan = plan_from_options(connect=None, scenario="paper", controller="pid", duration_s="6")
    opts = {"sensors": load_sensors(profile="gps"), "seed": 1}
    r = asyncio.run(asyncio.wait_for(run_flight(plan, tmp_path / "run", plots=False, sitl_options=opts), 300))
    assert r.code == 0, r.reason
    assert r.summary["sitl"]["sensors"] == "gps"
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())["controllers"]["pid"]
    est = m["estimation"]
    for ax in "xyz":
        assert 0.01 < est[ax]["rms"] < 1.0, (ax, est[ax])
    assert est["z"]["tau_s"] is None or est["z"]["tau_s"] > 0.5


def test_in_process_sim_under_each_regime_records_estimate_and_truth(tmp_path):
    """`quadfo-mav sim --sensors all`: three run directories and a comparison whose figures come from them; under
    gps the controller flew on an estimate that was centimetres to decimetres from the truth."""
    from quadfo_mav.cli import main

    out = tmp_path / "cmp"
    assert main(["sim", "--sensors", "all", "--controller", "pid", "--duration", "4", "--no-plots",
                 "--out", str(out)]) == 0
    docs = {p: json.loads((out / p / "metrics.json").read_text()) for p in ("perfect", "mocap", "gps")}
    assert "on_truth" not in docs["perfect"]["controllers"]["pid"]
    mo, gp = docs["mocap"]["controllers"]["pid"], docs["gps"]["controllers"]["pid"]
    assert all(mo["estimation"][a]["rms"] < 0.003 for a in "xyz")
    assert all(0.01 < gp["estimation"][a]["rms"] < 1.0 for a in "xyz")
    assert docs["gps"]["run"]["sensors"] == "gps"
    text = (out / "comparison.md").read_text()
    assert "| gps | cascade PID |" in text and "Which claim held in which regime" in text
    cmp = json.loads((out / "comparison.json").read_text())
    row = next(r for r in cmp["rows"] if r["sensors"] == "gps")
    assert row["estimation_rms_m"] == [gp["estimation"][a]["rms"] for a in "xyz"]


def test_sim_rejects_an_unknown_profile():
    from quadfo_mav.cli import main

    assert main(["sim", "--sensors", "sonar", "--duration", "1"]) == 2


def test_sitl_command_line_takes_the_profile_and_checks_the_config(tmp_path, capsys):
    from sitl.__main__ import build_parser, main, options_from_args

    o = options_from_args(build_parser().parse_args(["--sensors", "gps", "--truth", "none"]))
    assert o.sensors.profile == "gps" and o.truth_links == ()
    cfg = tmp_path / "c.yaml"
    cfg.write_text("sensors: {profile: mocap}\n")
    o = options_from_args(build_parser().parse_args(["--config", str(cfg)]))
    assert o.sensors.profile == "mocap" and o.truth_links == ("udpout:127.0.0.1:19410",)
    cfg.write_text("sensors: {gps: {baro: {noise_m: -0.1}}}\n")
    assert main(["--config", str(cfg)]) == 2
    assert "key 'gps.baro.noise_m' = -0.1 is not allowed" in capsys.readouterr().err
