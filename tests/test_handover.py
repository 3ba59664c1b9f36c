"""The settle gate of the handover to the vehicle's LAND (quadfo_mav/offboard/handover.py)."""
import math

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


def test_without_fresh_gnss_the_estimates_own_speed_decides():
    g = SettleGate(SettleConfig(speed_m_s=0.25, agree_m_s=0.15, tilt_deg=8.0, max_age_s=0.5))
    assert g.settled(1.0, (0.1, 0.1, 0.0), LEVEL) and "no fresh GNSS" in g.last
    assert not g.settled(1.0, (0.3, 0.0, 0.0), LEVEL)
    g.on_gnss(1.0, 0.0, 0.0)
    assert not g.settled(1.2, (0.2, 0.0, 0.0), LEVEL)  # disagrees with a fresh GNSS velocity
    assert g.settled(2.0, (0.2, 0.0, 0.0), LEVEL)  # that GNSS sample is 1 s old: the estimate stands alone
    g.on_gnss(float("nan"), 0.0, 0.0)  # ignored
    assert g.settled(2.0, (0.2, 0.0, 0.0), LEVEL)
