"""The settle gate of the handover to the vehicle's LAND (quadfo_mav/offboard/handover.py)."""
import math

import pytest

from quadfo_mav.offboard.handover import SettleConfig, SettleGate

LEVEL = (0.0, 0.0, 0.0)


def test_settled_needs_gnss_at_rest_an_estimate_that_agrees_with_it_and_little_tilt():
    g = SettleGate(SettleConfig(speed_m_s=0.25, agree_m_s=0.15, tilt_deg=8.0))
    g.on_gnss(10.0, 0.10, 90.0)  # 0.1 m/s east = 0.1 m/s towards -y (NWU)
    assert g.settled(10.1, (0.0, -0.05, 0.0), LEVEL), g.last
    assert "GNSS ground speed 0.10 m/s" in g.last
    # the estimate says 0.6 m/s east while the GNSS says 0.1 m/s: EKF2's velocity is off (the PID miss of issue 11)
    assert not g.settled(10.1, (0.0, -0.6, 0.0), LEVEL)
    assert "estimate − GNSS velocity 0.50 m/s" in g.last
    g.on_gnss(10.2, 0.40, 0.0)  # moving north at 0.4 m/s, estimate agrees: not at rest
    assert not g.settled(10.3, (0.4, 0.0, 0.0), LEVEL)
    g.on_gnss(10.4, 0.05, 0.0)
    assert not g.settled(10.5, (0.0, 0.0, 0.0), (math.radians(10.0), 0.0, 0.0))  # tilted 10°
    assert g.settled(10.5, (0.0, 0.0, 0.0), (math.radians(5.0), math.radians(5.0), 0.0))


def test_a_vehicle_drifting_off_the_last_waypoint_is_handed_over_at_once():
    g = SettleGate(SettleConfig(max_error_m=0.5))
    g.on_gnss(1.0, 0.4, 0.0)
    assert not g.settled(1.0, (0.4, 0.0, 0.0), LEVEL, (0.3, 0.3, 0.6), (0.6, 0.6, 0.6))  # 0.42 m off
    assert g.settled(1.0, (0.4, 0.0, 0.0), LEVEL, (0.2, 0.2, 0.6), (0.6, 0.6, 0.6))  # 0.57 m off
    assert "0.57 m from the last waypoint" in g.last


def test_without_fresh_gnss_the_estimates_own_speed_decides():
    g = SettleGate(SettleConfig(speed_m_s=0.25, agree_m_s=0.15, tilt_deg=8.0, max_age_s=0.5))
    assert g.settled(1.0, (0.1, 0.1, 0.0), LEVEL) and "no fresh GNSS" in g.last
    assert not g.settled(1.0, (0.3, 0.0, 0.0), LEVEL)
    g.on_gnss(1.0, 0.0, 0.0)
    assert not g.settled(1.2, (0.2, 0.0, 0.0), LEVEL)  # disagrees with a fresh GNSS velocity
    assert g.settled(2.0, (0.2, 0.0, 0.0), LEVEL)  # that GNSS sample is 1 s old: the estimate stands alone
    g.on_gnss(float("nan"), 0.0, 0.0)  # ignored
    assert g.settled(2.0, (0.2, 0.0, 0.0), LEVEL)


def test_px4_truth_window_measures_tracking_on_the_truth_ekf2s_error_and_ground_contacts(tmp_path):
    """:func:`quadfo_mav.testing.px4_flight.truth_window` on a synthetic flight at speed factor 2: the truth arrives
    on the wall clock and is put on vehicle time through (arrival, time_boot_ms) pairs, shifted by the estimate's
    offset at the start; the estimate is the truth + 0.1 m in x + a height error that puts the true vehicle on the
    ground for 2 s of scenario time while the estimate says 0.6 m."""
    import numpy as np

    from quadfo_mav.testing.px4_flight import truth_window

    tv = np.arange(100.0, 160.0, 0.01)
    ts = np.where(tv >= 102.0, tv - 102.0, np.nan)
    s = np.nan_to_num(ts)
    ref = np.column_stack([0.5 * np.minimum(s, 1.0), np.zeros_like(tv), 0.6 * np.minimum(s, 1.0)]) + [1.0, 2.0, 0.3]
    true = ref.copy()
    true[:, 0] += 0.05  # flies 5 cm north of the reference
    ground = (s >= 20.0) & (s < 22.0)
    true[ground, 2] = 0.3  # on the ground (its start height) for 2 s
    est = true + [0.1, 0.0, 0.0]
    est[ground, 2] = 0.9  # EKF2: 0.6 m up
    np.savez(tmp_path / "ticks.npz", t_vehicle_s=tv, t_scenario_s=ts, pos_nwu_m=est, ref_pos_nwu_m=ref)
    wall = 1000.0 + (tv - 100.0) / 2.0
    origin_offset = np.array([7.0, -3.0, 1.0])  # the truth's own frame: first sample, NED-ish (north, east, up)
    tw = np.column_stack([wall + 0.001, true[:, 0] - origin_offset[0], -(true[:, 1] - origin_offset[1]),
                          true[:, 2] - origin_offset[2]])[::4]
    att = np.column_stack([wall, tv])
    est_cm, truth_cm, ekf2_cm, contact_s = truth_window(tmp_path / "ticks.npz", tw, att, 0.0, 50.0)
    # the reference is flown from where the estimate started, 0.1 m north of the truth: shifted by that, the truth
    # is 0.15 m north of the reference, as the estimate is (EKF2's constant offset is not an error of the flight)
    assert truth_cm[0] == pytest.approx(15.0, abs=1.0) and truth_cm[1] == pytest.approx(0.0, abs=0.3)
    assert est_cm[0] == pytest.approx(15.0, abs=1.0) and ekf2_cm[0] == pytest.approx(0.0, abs=0.5)
    assert truth_cm[2] == pytest.approx(100 * 0.6 * math.sqrt(2.0 / 50.0), rel=0.05)  # 2 s on the ground
    assert ekf2_cm[2] == pytest.approx(100 * 0.6 * math.sqrt(2.0 / 50.0), rel=0.05)
    assert contact_s == pytest.approx(2.0, abs=0.05)
    assert truth_window(tmp_path / "ticks.npz", tw[:1], att, 0.0, 50.0)[3] != truth_window(  # one sample: no truth
        tmp_path / "ticks.npz", tw, att, 0.0, 50.0)[3]


def test_a_px4_flight_that_sits_on_the_ground_in_flight_is_not_a_clean_landing(tmp_path):
    from quadfo_mav.testing.px4_flight import CONTACT_MAX_S, Px4Flight

    def flight(contact_s):
        r = Px4Flight("pid", 0, tmp_path, "", "", 1.0, "", landed=True, disarmed=True, contact_in_flight_s=contact_s)
        r.landing.slide_truth_m = r.landing.after_on_ground_truth_m = r.landing.climb_truth_m = 0.0
        return r.landing_problems()

    assert flight(0.0) == [] and flight(CONTACT_MAX_S) == []
    assert flight(2.0) == [f"on the ground in flight for 2.0 s on the truth (limit {CONTACT_MAX_S:g} s)"]
    assert flight(math.nan)  # no truth: not judged clean


def test_campaign_px4_params_are_name_value_pairs():
    from quadfo_mav.commands.campaign_px4 import parse_px4_params
    from quadfo_mav.config import ConfigError

    assert parse_px4_params(["ekf2_hgt_ref=0", "EKF2_GPS_V_NOISE=0.1"]) == {"EKF2_HGT_REF": "0",
                                                                            "EKF2_GPS_V_NOISE": "0.1"}
    for bad in ("EKF2_HGT_REF", "=1", "EKF2 HGT=1", "X="):
        with pytest.raises(ConfigError, match="--px4-param"):
            parse_px4_params([bad])
