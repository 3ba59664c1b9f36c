"""The simulated vehicle's disturbance: evaluated a block at a time, the same floats as per sample."""

import math

import numpy as np
import pytest

from quadfo_mav.config import load_vehicle
from quadfo_mav.plant import NO_DISTURBANCE
from quadfo_mav.scenario import available_scenarios, load_scenario
from sitl.vehicle import DIST_BLOCK, DT_US, SimVehicle


def bits(d):
    return np.asarray(d, dtype=float).view(np.int64).tolist()


def per_sample(scenario, rel_us, scale):
    """What the vehicle added before blocks: ``Scenario.disturbance`` at the step's time, times the scale."""
    return tuple(float(v) * scale for v in scenario.disturbance(rel_us * 1e-6))


@pytest.mark.parametrize("name", available_scenarios())
@pytest.mark.parametrize("scale", [1.0, 1.7])
def test_block_disturbance_is_bit_identical_to_per_sample(name, scale):
    sc = load_scenario(name)
    v = SimVehicle(load_vehicle(), disturbance=sc.disturbance_array, dist_scale=scale)
    v.t_us = 3 * DT_US
    v.start_disturbance()  # an origin that is not a block boundary of absolute time
    end_us = int(sc.duration_s * 1e6) + 2 * DIST_BLOCK * DT_US  # every segment, both ends, and beyond
    for rel_us in range(0, end_us, DT_US):
        v.t_us = v.dist_t0_us + rel_us
        got = v.current_disturbance()
        assert bits(got) == bits(per_sample(sc, rel_us, scale)), rel_us
        assert type(got) is tuple and all(type(x) is float for x in got)
    assert not v.counters


def test_scale_change_and_time_jumps_recompute_the_block():
    sc = load_scenario("paper")
    v = SimVehicle(load_vehicle(), disturbance=sc.disturbance_array)
    v.start_disturbance()
    for rel_us, scale in [(5_000_000, 1.0), (5_001_000, 0.5), (17_000_000, 0.5), (2_000_000, 2.0), (2_000_500, 2.0)]:
        v.t_us, v.dist_scale = rel_us, scale
        assert bits(v.current_disturbance()) == bits(per_sample(sc, rel_us, scale))
    v.dist_scale = 0.0
    assert v.current_disturbance() is NO_DISTURBANCE


def test_bad_disturbance_blocks_count_an_error_per_step_and_add_nothing():
    def raises(t):
        raise RuntimeError("broken profile")

    def wrong_shape(t):
        return np.zeros((len(t), 5))

    def nan_after_1s(t):
        out = np.ones((len(t), 6))
        out[t >= 1.0, 2] = math.nan
        return out

    for fn, bad_steps in ((raises, 4), (wrong_shape, 4), (nan_after_1s, 0)):
        v = SimVehicle(load_vehicle(), disturbance=fn)
        v.start_disturbance()
        for _ in range(4):
            v.step((0.0, 0.0, 0.0, 0.0))
        assert v.counters["disturbance_error"] == bad_steps, fn.__name__
    v.t_us = 999_000
    assert v.current_disturbance() == (1.0,) * 6
    v.t_us = 1_000_000
    assert v.current_disturbance() is NO_DISTURBANCE and v.counters["disturbance_error"] == 1


@pytest.mark.parametrize("value, at, accepted", [
    (9.0e5, range(16), True),  # every value within the limit, the norm far beyond it
    (-9.999e5, (3,), True),
    (1.0e6, (5,), False),
    (-1.0e6, (0,), False),
    (math.inf, (7,), False),
    (-math.inf, (7, 8), False),
    (math.nan, (15,), False),
    (1e300, (1, 2), False),
    (1.7e308, range(16), False),  # the norm overflows to inf: no exception, the value-by-value test decides
])
def test_physics_guard_bounds_each_value(value, at, accepted):
    v = SimVehicle(load_vehicle())
    x0 = tuple(v.x)
    x1 = tuple(value if i in at else 1.0 for i in range(16))
    v.plant.step = lambda x, w, d, dt: x1
    v.step((0.0, 0.0, 0.0, 0.0))
    assert (v.x == x1) is accepted and v.counters["physics_guard"] == (0 if accepted else 1)
    if not accepted:
        assert v.x[12:] == x0[12:]
