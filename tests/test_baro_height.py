"""The barometer height source (quadfo_mav/offboard/baro_height.py) and its use by the pilot."""
import math

import pytest

from quadfo_mav.config import ConfigError
from quadfo_mav.mavlink.codec import mavlink2 as m
from quadfo_mav.offboard.baro_height import BaroHeight, BaroHeightConfig
from quadfo_mav.offboard.settings import load_offboard
from quadfo_mav.offboard.state_machine import Phase

from quadfo_mav.mavlink import px4

from test_offboard_pilot import Run, Stub, hb, rx, setpoints


def fly(bh, true_h, v_bias=0.0, z_bias=0.0, t_end_s=10.0, baro_bias=489.7):
    """Ticks at 250 Hz, barometer at 25 Hz; the autopilot's z and velocity carry a drift ``v_bias``."""
    errs = []
    for k in range(int(t_end_s * 250)):
        us = 1_000_000 + k * 4000
        t = k * 0.004
        if k % 10 == 0:
            bh.on_baro(us, baro_bias + true_h(t))
        h = true_h(t)
        v = (true_h(t + 1e-4) - h) / 1e-4
        z_ap = z_bias + h + v_bias * t
        if k == 0:
            assert bh.anchor(us, z_ap) is None
        errs.append(bh.height(us, z_ap, v + v_bias) - z_bias - h)
    return errs


def test_follows_the_barometer_where_the_autopilot_height_drifts():
    bh = BaroHeight(BaroHeightConfig(time_constant_s=0.2))
    errs = fly(bh, lambda t: 0.6 * (1 - math.exp(-t)) + 0.1 * math.sin(2 * t), v_bias=0.05, z_bias=0.3)
    assert bh.active and bh.fallback is None
    assert max(abs(e) for e in errs) < 0.02  # the autopilot's own z is 0.5 m off by the end
    assert abs(errs[-1]) < 0.012


def test_the_reference_is_the_barometer_average_on_the_ground():
    bh = BaroHeight(BaroHeightConfig(ground_average_s=0.5))
    for k in range(50):  # 2 s on the ground, +-5 cm alternating noise around 100 m
        bh.on_baro(k * 40_000, 100.0 + (0.05 if k % 2 else -0.05))
    assert abs(bh.baro_avg_m - 100.0) < 0.01
    assert not bh.anchored and bh.height(2_000_000, 0.3, 0.0) == 0.3  # before the anchor: the autopilot's z


def test_a_barometer_that_stops_falls_back_to_the_autopilot_height():
    bh = BaroHeight(BaroHeightConfig(max_age_s=0.5))
    bh.on_baro(0, 50.0)
    bh.anchor(0, 0.0)
    bh.on_baro(100_000, 50.2)
    assert bh.height(100_000, 0.1, 0.0) != 0.1
    assert bh.height(600_000, 0.1, 0.0) != 0.1  # 0.5 s: still in
    assert bh.height(601_000, 0.1, 0.0) == 0.1 and "no barometer sample" in bh.fallback
    bh.on_baro(700_000, 50.2)
    assert bh.height(704_000, 0.1, 0.0) == 0.1  # for the rest of the flight


def test_a_wild_barometer_falls_back_to_the_autopilot_height():
    bh = BaroHeight(BaroHeightConfig(time_constant_s=0.01, max_disagreement_m=2.0))
    bh.on_baro(0, 50.0)
    bh.anchor(0, 1.0)
    bh.on_baro(40_000, 53.5)
    assert bh.height(40_000, 1.0, 0.0) == 1.0 and "disagree" in bh.fallback


def test_no_barometer_before_the_start_flies_the_autopilot_height():
    bh = BaroHeight(BaroHeightConfig())
    assert "no barometer sample" in bh.anchor(0, 0.2)
    bh.on_baro(4000, 10.0)
    assert bh.height(4000, 0.2, 0.0) == 0.2 and not bh.active


def test_bad_samples_are_dropped_and_counted():
    bh = BaroHeight(BaroHeightConfig())
    bh.on_baro(1000, 10.0)
    for us, alt in ((1000, 11.0), (500, 11.0), (2000, math.nan), (3000, math.inf), (4000, 2e5)):
        bh.on_baro(us, alt)
    assert bh.dropped == 5 and bh.baro_avg_m == 10.0


@pytest.mark.parametrize("key,value", [("height_source", "sonar"), ("baro_time_constant_s", 0.0),
                                       ("baro_max_age_s", -1.0), ("baro_max_disagreement_m", "far"),
                                       ("baro_rate_hz", 0.0)])
def test_bad_settings_name_the_key(key, value):
    with pytest.raises(ConfigError, match=rf"estimate\.{key}"):
        load_offboard(overrides={"estimate": {key: value}})


def test_altitude_turned_off_with_a_baro_height_is_refused():
    with pytest.raises(ConfigError, match="streams_off.*ALTITUDE"):
        load_offboard(overrides={"estimate": {"height_source": "baro"},
                                 "telemetry": {"streams_off": ["ALTITUDE"]}})


def test_the_baro_source_asks_for_altitude():
    reqs = dict(load_offboard(overrides={"estimate": {"height_source": "baro"}})
                .sequence(duration_s=1.0, rate_hz=250.0).rate_requests)
    assert reqs[m.MAVLINK_MSG_ID_ALTITUDE] == pytest.approx(40_000.0)
    assert m.MAVLINK_MSG_ID_ALTITUDE not in dict(load_offboard().sequence(duration_s=1.0, rate_hz=250.0).rate_requests)


class Recorder:
    name = "recorder"

    def __init__(self):
        self.z = []

    def reset(self):
        pass

    reset_integrals = reset

    def update(self, state, ref):
        self.z.append(state.pos_nwu_m[2])
        return Stub().update(state, ref)


def _baro_flight():
    c = Recorder()
    r = Run(ctrl=c, offboard={"estimate": {"height_source": "baro", "baro_time_constant_s": 0.01},
                              "takeoff": {"hold_until_liftoff": False}})
    r.feed(hb())
    for _ in range(26):  # the barometer at 25 Hz on the ground, 0.3 m above where the autopilot's z says
        r.feed(rx(m.MAVLink_altitude_message(r.t_ms * 1000, 480.0, 0, 0, 0, 0, 0)))
        r.step(10)
    r.feed(hb(px4.custom_mode(px4.MAIN_OFFBOARD), armed=True))
    assert r.p.seq.phase == Phase.FLY
    r.step(5)
    for _ in range(10):  # the barometer rises 0.4 m; the fake vehicle's own z stays at 0
        r.feed(rx(m.MAVLink_altitude_message(r.t_ms * 1000, 480.4, 0, 0, 0, 0, 0)))
        r.step(10)
    return r, c


def test_the_pilot_flies_the_barometer_height_and_replays_it_identically():
    r, c = _baro_flight()
    assert c.z[0] == 0.0 and c.z[-1] == pytest.approx(0.4, abs=1e-4)  # ALTITUDE's float32
    assert any("height source: barometer from here" in t for _, _, t in r.p.logs)
    r2, c2 = _baro_flight()
    assert c2.z == c.z and [s.get_msgbuf() for s in setpoints(r2.sent)] == [s.get_msgbuf() for s in setpoints(r.sent)]


def test_the_pilot_says_when_it_falls_back():
    r, c = _baro_flight()
    r.step(200)  # 0.8 s without ALTITUDE
    assert c.z[-1] == 0.0
    assert any("flying the autopilot's z from here" in t for _, lvl, t in r.p.logs if lvl == "warning")
