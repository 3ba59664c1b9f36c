"""Scenario: Table 3 references, eq. 50 disturbances (SPEC §7), minimum-jerk smoothing, validation."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from quadfo_mav.config import ConfigError
from quadfo_mav.scenario import load_scenario

TABLE3 = [  # (from, to) s -> (x, y, z) m
    ((0, 10), (0.6, 0.6, 0.6)), ((10, 20), (0.3, 0.6, 0.6)), ((20, 30), (0.3, 0.3, 0.6)),
    ((30, 40), (0.6, 0.3, 0.6)), ((40, 50), (0.6, 0.6, 0.6)), ((50, 80), (0.6, 0.6, 0.0)),
]


def eq50(t):
    """SPEC §7's signed reconstruction of the paper's eq. 50, written out independently of the YAML."""
    dx = 0.3 if 10 <= t <= 80 else 0.0
    dy = 0.2 if 0 <= t < 20 else -0.2 if 20 <= t < 50 else 0.2 if 50 <= t <= 80 else 0.0
    dz = 0.2 if 10 <= t < 40 else -0.3 if 40 <= t <= 80 else 0.0
    dphi = 0.5 * math.sin(0.5 * t) if 0 <= t < 40 else 0.0
    dth = (0.5 * math.cos(t) if 10 <= t < 40 else
           0.5 * math.cos(0.2 * t) + math.cos(0.3 * t) + 0.4 if 40 <= t <= 80 else 0.0)
    dpsi = 0.5 * math.sin(0.7 * t) if 0 <= t < 10 else 0.5 * math.sin(0.1 * t) + 1 if 40 <= t <= 80 else 0.0
    return (dx, dy, dz, dphi, dth, dpsi)


SAMPLE_TIMES = [0.0, 0.5, 3.3, 9.999, 10.0, 10.001, 15.0, 19.999, 20.0, 25.7, 30.0, 35.0, 39.999, 40.0,
                44.4, 49.999, 50.0, 63.2, 79.999, 80.0]


@pytest.fixture(scope="module")
def paper():
    return load_scenario("paper")


def test_paper_is_table3(paper):
    assert paper.duration_s == 80.0
    assert paper.start_pos_nwu_m == (0.0, 0.0, 0.0) and paper.start_yaw_rad == 0.0
    assert paper.step_times_s == (0.0, 10.0, 20.0, 30.0, 40.0, 50.0)
    for (t0, t1), pos in TABLE3:
        for t in np.linspace(t0, t1, 7)[:-1].tolist() + [t1 - 1e-6]:
            r = paper.reference(t)
            assert r.pos_nwu_m == pos, t
            assert r.vel_nwu_m_s == (0, 0, 0) and r.acc_nwu_m_s2 == (0, 0, 0)
            assert r.yaw_rad == 0.001 and r.yaw_rate_rad_s == 0.0


@pytest.mark.parametrize("t", SAMPLE_TIMES)
def test_paper_disturbance_is_eq50(paper, t):
    assert paper.disturbance(t) == pytest.approx(eq50(t), abs=1e-12)


def test_disturbance_zero_outside_and_array_agrees(paper):
    assert paper.disturbance(80.001) == (0.0,) * 6
    assert paper.disturbance(-1.0) == (0.0,) * 6
    t = np.array(SAMPLE_TIMES + [80.5])
    arr = paper.disturbance_array(t)
    assert arr == pytest.approx(np.array([eq50(x) for x in SAMPLE_TIMES] + [(0.0,) * 6]), abs=1e-12)


def test_reference_arrays_agree_with_scalar():
    for name in ("paper", "paper_smooth"):
        s = load_scenario(name)
        t = np.linspace(0, 80, 1601)
        a = s.reference_arrays(t)
        for i in range(0, t.size, 37):
            r = s.reference(float(t[i]))
            assert a["pos"][i] == pytest.approx(r.pos_nwu_m, abs=1e-15)
            assert a["vel"][i] == pytest.approx(r.vel_nwu_m_s, abs=1e-15)
            assert a["acc"][i] == pytest.approx(r.acc_nwu_m_s2, abs=1e-15)
            assert a["yaw"][i] == pytest.approx(r.yaw_rad, abs=1e-15)



@pytest.mark.parametrize("name", ["paper", "paper_smooth"])
def test_reference_arrays_hold_the_start_before_the_first_waypoint_and_take_any_order(name):
    s = load_scenario(name)
    s = s.replace(waypoint_times_s=tuple(t + 2.0 for t in s.waypoint_times_s))  # a start phase, t < 2 s
    t = np.random.default_rng(1).permutation(np.r_[np.linspace(-1.0, 85.0, 861), s.waypoint_times_s])
    a = s.reference_arrays(t)
    for i in range(t.size):
        r = s.reference(float(t[i]))
        assert a["pos"][i] == pytest.approx(r.pos_nwu_m, abs=1e-15)
        assert a["vel"][i] == pytest.approx(r.vel_nwu_m_s, abs=1e-15)
        assert (a["yaw"][i], a["yaw_rate"][i], a["yaw_acc"][i]) == pytest.approx(
            (r.yaw_rad, r.yaw_rate_rad_s, r.yaw_acc_rad_s2), abs=1e-15)
    still = s.replace(waypoint_times_s=(), waypoint_pos_nwu_m=(), waypoint_yaw_rad=()).reference_arrays(t)
    assert np.array_equal(still["pos"], np.tile(s.start_pos_nwu_m, (t.size, 1)))
    assert not still["vel"].any() and np.all(still["yaw"] == s.start_yaw_rad)

def test_min_jerk_is_continuous_and_derivatives_are_exact():
    s = load_scenario("paper_smooth")
    T = s.transition_s
    assert s.transition == "min_jerk" and T == 2.0
    assert s.disturbance(12.3) == load_scenario("paper").disturbance(12.3)  # only the reference changed
    dt = 1e-4
    t = np.arange(0.0, 80.0, dt)
    a = s.reference_arrays(t)
    p, v, acc = a["pos"], a["vel"], a["acc"]
    # Starts where the vehicle stands, ends each transition on the waypoint, holds in between.
    assert p[0] == pytest.approx((0, 0, 0)) and v[0] == pytest.approx((0, 0, 0))
    for (t0, _), pos in TABLE3:
        i = int(round((t0 + T) / dt))
        assert p[i] == pytest.approx(pos, abs=1e-12)
        assert v[i] == pytest.approx((0, 0, 0), abs=1e-12) and acc[i] == pytest.approx((0, 0, 0), abs=1e-12)
    # Continuity: no jumps larger than a step's worth of the next derivative's bound.
    assert np.abs(np.diff(p, axis=0)).max() <= np.abs(v).max() * dt * 1.001
    assert np.abs(np.diff(v, axis=0)).max() <= np.abs(acc).max() * dt * 1.001
    # Exact derivatives: central differences of pos match vel (to O(dt²)) and of vel match acc; the jerk
    # jumps by 60 Δ/T³ (4.5 m/s³ for the 0.6 m first move) where a transition starts or ends, so there the
    # difference quotient of vel is off by up to jerk·dt/4: bound 60·0.6/T³·dt/2.
    assert np.abs((p[2:] - p[:-2]) / (2 * dt) - v[1:-1]).max() < 1e-6
    assert np.abs((v[2:] - v[:-2]) / (2 * dt) - acc[1:-1]).max() < 60 * 0.6 / T**3 * dt / 2
    # Known peaks of the 10s³-15s⁴+6s⁵ profile: 1.875 Δ/T and 5.7735 Δ/T² for a 0.3 m move.
    seg = slice(int(10 / dt), int(12 / dt))
    assert np.abs(v[seg, 0]).max() == pytest.approx(1.875 * 0.3 / T, rel=1e-6)
    assert np.abs(acc[seg, 0]).max() == pytest.approx(10 / math.sqrt(3) * 0.3 / T**2, rel=1e-4)
    assert a["yaw"][-1] == pytest.approx(0.001)


@given(t=st.floats(0.0, 80.0))
@settings(max_examples=200, deadline=None)
def test_min_jerk_stays_between_waypoints(t):
    s = load_scenario("paper_smooth")
    r = s.reference(t)
    for k in range(3):
        assert -1e-12 <= r.pos_nwu_m[k] <= 0.6 + 1e-12


def test_relative_to_moves_the_pattern_to_the_vehicle():
    s = load_scenario("paper")
    m = s.relative_to((10.0, -2.0, 1.0))
    assert m.start_pos_nwu_m == (10.0, -2.0, 1.0)
    assert m.reference(5.0).pos_nwu_m == pytest.approx((10.6, -1.4, 1.6))
    assert m.disturbance(12.0) == s.disturbance(12.0)
    r = s.relative_to((0.0, 0.0, 0.0), yaw_rad=math.pi / 2)  # rotated a quarter turn about the start
    assert r.reference(15.0).pos_nwu_m == pytest.approx((-0.6, 0.3, 0.6))
    assert r.reference(15.0).yaw_rad == pytest.approx(0.001 + math.pi / 2)


def test_overrides_and_variants(tmp_path):
    s = load_scenario("paper", {"duration_s": 30.0, "disturbance_scale": 2.0, "reference": {"yaw_rad": 0.0}})
    assert s.duration_s == 30.0 and s.step_times_s == (0.0, 10.0, 20.0)
    assert s.disturbance(15.0)[0] == pytest.approx(0.6)
    assert s.reference(1.0).yaw_rad == 0.0
    f = tmp_path / "mine.yaml"
    f.write_text("base: paper\nname: mine\nreference: {transition: min_jerk, transition_s: 1.0}\n")
    m = load_scenario(str(f))
    assert m.name == "mine" and m.transition_s == 1.0
    assert m.reference(0.5).pos_nwu_m == pytest.approx((0.3, 0.3, 0.3))
    assert load_scenario("paper").to_dict()["reference"]["waypoints"][1]["pos_nwu_m"] == [0.3, 0.6, 0.6]
    rt = load_scenario("paper_smooth").to_dict()  # round trip through the YAML structure
    from quadfo_mav.scenario import scenario_from_dict
    again = scenario_from_dict(rt, "round trip")
    assert again.reference(11.0) == load_scenario("paper_smooth").reference(11.0)
    assert again.disturbance(45.0) == load_scenario("paper_smooth").disturbance(45.0)


@pytest.mark.parametrize("override, words", [
    ({"duration_s": -1.0}, ["duration_s", "-1"]),
    ({"reference": {"waypoints": [{"t_s": -1.0, "pos_nwu_m": [0, 0, 1]}]}}, ["waypoints[0].t_s", "-1"]),
    ({"reference": {"waypoints": [{"t_s": 5.0, "pos_nwu_m": [0, 0, 1]}, {"t_s": 2.0, "pos_nwu_m": [0, 0, 1]}]}},
     ["waypoints[1].t_s", "increase"]),
    ({"reference": {"waypoints": [{"t_s": 0.0, "pos": [0, 0, 1]}]}}, ["unknown key 'reference.waypoints[0].pos'"]),
    ({"reference": {"transition": "cubic"}}, ["reference.transition", "'cubic'", "min_jerk"]),
    ({"reference": {"transition": "min_jerk", "transition_s": 0.0}}, ["transition_s", "min_jerk"]),
    ({"reference": {"transition": "min_jerk", "transition_s": 12.0}}, ["transition_s", "overrun"]),
    ({"reference": {"speed": 1}}, ["unknown key 'reference.speed'"]),
    ({"disturbance": {"w": []}}, ["unknown key 'disturbance.w'"]),
    ({"disturbance": {"x": [{"from_s": 10.0, "to_s": 5.0}]}}, ["disturbance.x[0].to_s", "after"]),
    ({"disturbance": {"x": [{"from_s": -3.0, "to_s": 5.0}]}}, ["disturbance.x[0].from_s", "-3"]),
    ({"disturbance": {"x": [{"from_s": 0.0, "to_s": 5.0}, {"from_s": 4.0, "to_s": 6.0}]}},
     ["disturbance.x[1].from_s", "overlap"]),
    ({"disturbance": {"x": [{"from_s": 0.0, "to_s": 5.0, "tan": 1}]}}, ["unknown key 'disturbance.x[0].tan'"]),
    ({"disturbance": {"x": [{"from_s": 0.0, "to_s": 5.0, "sin": [[1.0]]}]}}, ["disturbance.x[0].sin[0]"]),
    ({"sensor_noise": {"pos_m": -0.1}}, ["sensor_noise.pos_m", "-0.1"]),
    ({"colour": "red"}, ["unknown key 'colour'"]),
])
def test_bad_scenarios_name_key_value(override, words):
    with pytest.raises(ConfigError) as e:
        load_scenario("paper", override)
    msg = str(e.value)
    assert "paper.yaml" in msg
    for w in words:
        assert w in msg, msg


def test_unknown_scenario_and_bad_base(tmp_path):
    with pytest.raises(ConfigError, match="no scenarios named 'nope'; available: .*paper"):
        load_scenario("nope")
    f = tmp_path / "loop.yaml"
    f.write_text("base: loop.yaml\nname: loop\n")
    with pytest.raises(ConfigError, match="refers back to itself"):
        load_scenario(str(f))
    for bad in ("''", "nope"):  # an unknown bundled base names the file that names it, and the key
        f.write_text(f"base: {bad}\nname: loop\n")
        with pytest.raises(ConfigError, match=rf"^{f}: key 'base' = '\w*' is not allowed: no scenarios named"):
            load_scenario(str(f))
    with pytest.raises(ConfigError, match="duration"):
        load_scenario("paper").replace(duration_s=0.0)


def test_final_descent_is_the_first_of_the_last_waypoints_on_the_ground(paper):
    assert paper.final_descent_s(0.1) == 50.0
    assert paper.final_descent_s(0.1, until_s=50.0) is None  # cut before it: ends in the air
    assert paper.final_descent_s(0.7) is None  # every waypoint "on the ground": nothing to hand over
    moved = paper.relative_to((3.0, -2.0, 1.5), 0.4)
    assert moved.final_descent_s(0.1) == 50.0
    staircase = paper.replace(waypoint_times_s=(0.0, 10.0, 20.0, 30.0),
                              waypoint_pos_nwu_m=((0, 0, 1.0), (0, 0, 0.05), (0, 0, 0.0), (0, 0, 0.0)),
                              waypoint_yaw_rad=(0.0,) * 4)
    assert staircase.final_descent_s(0.1) == 10.0 and staircase.final_descent_s(0.01) == 20.0
