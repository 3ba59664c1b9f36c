"""The benchmark entry points run and report sane numbers (the 100 µs target is measured, not asserted:
CI machines differ; see the SITL report and docs/sitl.md)."""

from sitl.server import measure_lockstep_cost, measure_period_breakdown


def test_period_breakdown():
    r = measure_period_breakdown(periods=200, reps=2)
    assert 0 < r["plant_us"] < r["period_us_total"] < 5000
    assert r["decode_us"] > 0


def test_period_breakdown_with_the_scenario_disturbance():
    r = measure_period_breakdown(periods=200, reps=2, scenario="paper")
    assert r["scenario"] == "paper" and 0 < r["plant_us"] < r["period_us_total"] < 5000


def test_lockstep_cost_over_udp():
    r = measure_lockstep_cost(periods=700, client="inline")
    assert r["periods"] >= 200 and r["mode_at_end"] == "OFFBOARD"
    assert 0 < r["sitl_cpu_us"] < 20_000 and r["realtime_factor"] > 0.5
