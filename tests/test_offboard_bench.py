"""quadfo_mav.bench.offboard: a flight that fails is reported with its reason, not as a number."""
from types import SimpleNamespace

from quadfo_mav.bench import format_table, loops
from quadfo_mav.bench import offboard as bench
from quadfo_mav.offboard import session
from quadfo_mav.offboard.client import FlightResult

REASON = "failsafe: telemetry lost: no new state for 0.50 s"


def _failed(out, latency_s=()):
    summary = {"scenario_time_flown_s": 0.0, "wall_s": 1.0, "phases_wall_s": {}, "setpoints_sent": len(latency_s)}
    return session.SessionResult(3, REASON, out, FlightResult(3, REASON, 1.0, list(latency_s)), None, summary)


def test_failed_lockstep_flight_carries_its_reason_to_the_table(monkeypatch):
    async def run_flight(plan, out, *, on_client=None, **_kw):
        on_client(None, SimpleNamespace(ls_periods=0, ls_busy_s=0.0))
        return _failed(out)

    monkeypatch.setattr(session, "run_flight", run_flight)
    r = bench.measure_lockstep(duration_s=1.0)
    assert r["best"]["exit_code"] == 3 and r["best"]["reason"] == REASON
    res = loops.mavlink_lockstep({}, 1, quick=True)
    assert res["rtf_mavlink_lockstep"] is None and REASON in res["not_measured"]["rtf_mavlink_lockstep"]
    table = format_table({"not_measured": res["not_measured"], "details": {"lockstep": res["details"]}, "mode": "quick",
                          "repeats": 1, "loop_repeats": 1, "date": "-", "machine": {}})
    assert "not measured:" in table and REASON in table


def test_failed_free_running_flight_carries_its_reason(monkeypatch):
    async def flight(plan, out, sitl_args):
        return _failed(out, [1e-4] * 5)

    monkeypatch.setattr(bench, "_free_running_flight", flight)
    r = bench.measure_latency(duration_s=1.0)
    assert r["exit_code"] == 3 and r["reason"] == REASON and r["latency"]["count"] == 5
    res = loops.mavlink_latency({}, 1, quick=True)
    assert res["latency_us_p99"] is None and REASON in res["not_measured"]["latency_us_p99"]
