"""The land detector (quadfo_mav.land_detector): pure decisions, then its use in the in-process loop."""
import math

import numpy as np
import pytest

from quadfo_mav.config import ConfigError, load_vehicle
from quadfo_mav.land_detector import LandDetector, LandDetectorConfig, load_land_detector

V = load_vehicle()
CFG = load_land_detector()
MG = V.mass_kg * V.gravity_m_s2
DT = 0.004


def run(det, samples):
    """samples: (t, z, vz, ref_z, ref_vz, thrust) -> first landed time (None)."""
    for t, z, vz, rz, rvz, th in samples:
        if det.update(t, (0.0, 0.0, z), (0.0, 0.0, vz), rz, rvz, th):
            return t
    return None


def descent(touch_s=2.0, until_s=5.0, ref_ground_s=0.0):
    """A vehicle descending at 0.3 m/s from 0.6 m to the ground at ``touch_s``, reference at ground from
    ``ref_ground_s``; thrust at the weight while descending, 0.8 m g resting."""
    out = []
    for k in range(int(until_s / DT) + 1):
        t = k * DT
        z = max(0.0, 0.3 * (touch_s - t))
        vz = -0.3 if t < touch_s else 0.0
        rz = 0.0 if t >= ref_ground_s else 0.6
        out.append((t, z, vz, rz, 0.0, MG if t < touch_s else 0.8 * MG))
    return out


def test_bundled_config_is_valid_and_documented():
    assert CFG == LandDetectorConfig()  # the file's values are the dataclass defaults
    assert CFG.hold_s == 1.0 and CFG.max_height_m > 0
    with pytest.raises(ConfigError, match="hold_s"):
        load_land_detector({"hold_s": -1})
    with pytest.raises(ConfigError, match="unknown key"):
        load_land_detector({"hold_time": 1})


def test_landed_within_the_hold_time_after_touchdown_not_before():
    det = LandDetector(CFG, V.mass_kg, V.gravity_m_s2)
    # 0.3 m/s descent > max_climb_rate? no (0.25 < 0.3): moving, so the hold starts at touchdown (2.0 s)
    t = run(det, descent(touch_s=2.0))
    assert t is not None and 2.0 + CFG.hold_s - 1e-9 <= t <= 2.0 + CFG.hold_s + DT
    assert det.landed and det.landed_at_s == t


def test_slow_hover_just_above_ground_counts_once_low_and_still():
    det = LandDetector(CFG, V.mass_kg, V.gravity_m_s2)
    # hovering at 3 cm, still, reference on the ground, thrust at the weight: within max_height_m -> landed
    s = [(k * DT, 0.03, 0.0, 0.0, 0.0, MG) for k in range(400)]
    t = run(det, s)
    assert t == pytest.approx(CFG.hold_s, abs=DT)
    # at 10 cm it is not close to the ground: never
    det.reset()
    assert run(det, [(k * DT, 0.10, 0.0, 0.0, 0.0, MG) for k in range(1000)]) is None


@pytest.mark.parametrize("what", ["ref_above", "ref_climbing", "thrust_high", "moving_sideways", "nan"])
def test_not_landed_when_a_condition_fails(what):
    det = LandDetector(CFG, V.mass_kg, V.gravity_m_s2)
    rz, rvz, th, v = 0.0, 0.0, 0.8 * MG, (0.0, 0.0, 0.0)
    if what == "ref_above":      # on the ground before a takeoff: the reference is up, not landed
        rz = 0.6
    elif what == "ref_climbing":
        rvz = 0.2
    elif what == "thrust_high":  # spooling up to lift off
        th = 1.5 * MG
    elif what == "moving_sideways":
        v = (2.0, 0.0, 0.0)
    else:
        th = math.nan
    for k in range(1000):
        assert not det.update(k * DT, (0.0, 0.0, 0.0), v, rz, rvz, th)


def test_latches_until_the_reference_leaves_the_ground_and_resets():
    det = LandDetector(CFG, V.mass_kg, V.gravity_m_s2, ground_z_m=1.5)  # ground where the flight started
    for k in range(300):
        det.update(k * DT, (0.0, 0.0, 1.5), (0.0, 0.0, 0.0), 1.5, 0.0, 0.5 * MG)
    assert det.landed
    assert det.update(1.3, (0.0, 0.0, 1.5), (0.0, 0.0, 0.0), 1.5, 0.0, 5 * MG)  # landed: thrust no longer counts
    assert not det.update(1.4, (0.0, 0.0, 1.5), (0.0, 0.0, 0.0), 2.1, 0.0, 0.0)  # takeoff asked: not landed
    assert not det.landed
    det.reset()
    assert det.landed_at_s is None


def test_paper_run_lands_after_touchdown_then_nothing_winds_up():
    """The paper scenario with each controller: landed within the hold time of touching down (z <= max_height_m
    and still), never before the 50 s z = 0 step; from then on idle rotors, no saturation, no command."""
    from quadfo_mav.experiment import prepare

    exp = prepare(duration_s=58.0, control_dt_s=0.004)
    for name in exp.controllers:
        s = exp.run(name).series
        t_land = s.meta["landed_at_s"]
        assert t_land is not None, name
        z, vz = s.pos_nwu_m[:, 2], s.vel_nwu_m_s[:, 2]
        low = (z <= CFG.max_height_m) & (np.abs(vz) <= CFG.max_climb_rate_m_s) & (s.t_s >= 50.0)
        first_low = s.t_s[np.argmax(low)]
        assert 50.0 + CFG.hold_s <= first_low + CFG.hold_s - 1e-6 <= t_land <= 56.0, (name, first_low, t_land)
        k = int(np.searchsorted(s.t_s, t_land))
        assert np.all(s.landed[k:] == 1) and np.all(s.landed[:k] == 0), name
        assert np.all(s.saturation[k:] == 0), name
        assert np.all(s.thrust_n[k:] == 0.0) and np.all(s.torque_flu_nm[k:] == 0.0), name
        assert np.all(s.rotor_cmd_rad_s[k:] == V.rotor_speed_min_rad_s), name
        assert np.all(z[k + 500:] == 0.0), name  # dropped the last centimetres and rests
        # no attitude asked for: the setpoint is the vehicle's attitude at each control tick (every 4th sample)
        assert np.array_equal(s.euler_sp_rad[k::4], s.euler_rad[k::4]), name
