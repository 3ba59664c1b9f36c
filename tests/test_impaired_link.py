"""End to end through the impairment relay: ``quadfo-sitl`` (free-running) and ``quadfo-mav --connect`` as
real processes, ``quadfo_mav.testing.impair`` between them (see ``quadfo_mav/testing/e2e.py``).

Default run (shortened):
- the first ``SHORT_S`` s of the paper scenario, clean and with 20 % loss, 50 ± 20 ms delay and reordering
  in both directions: both flights complete, and the position RMSE ratio is printed and checked (≤ 2);
- a cut of both directions longer than every timeout, 2 s into the flight: the controller's stale-telemetry
  failsafe (LAND, exit non-zero) and the SITL's offboard-loss failsafe (its COM_OBL_RC_ACT, LAND by default)
  both fire, on time; the vehicle then lands where it was instead of drifting; both tlogs are whole up to
  the cut.

``-m slow``: the whole 80 s paper scenario for both outputs, the impairments one at a time, the HOLD
offboard-loss action, and a one-stream (ATTITUDE only) outage.

Figures are printed (``-s`` not needed) and written to ``$QUADFO_ROBUSTNESS_OUT`` (a JSON per test) when set.
"""
from __future__ import annotations

import asyncio
import json
import math
import os
import time
from pathlib import Path

import pytest

from quadfo_mav.testing.impair import Impairment

e2e = pytest.importorskip("quadfo_mav.testing.e2e")
pytest.importorskip("sitl.server")
pytest.importorskip("quadfo_mav.offboard.client")

SHORT_S = 5.0
IMPAIRED = Impairment(loss=0.2, delay_s=0.05, jitter_s=0.02, reorder=0.05, reorder_delay_s=0.03)
OFFBOARD = 0x00060000
AUTO_LAND = (4 << 16) | (6 << 24)
AUTO_LOITER = (4 << 16) | (3 << 24)
STALE_S = 0.5  # config/offboard.yaml telemetry.stale_timeout_s
COM_OF_LOSS_T = 1.0  # the SITL's default
FAILSAFE_COMMAND_S = 2.0  # config/offboard.yaml timeouts.failsafe_command_s


def report(request, name: str, figures: dict) -> None:
    lines = [f"{name}: " + ", ".join(f"{k}={v}" for k, v in figures.items())]
    capman = request.config.pluginmanager.getplugin("capturemanager")
    with capman.global_and_fixture_disabled():
        print("\n" + "\n".join(lines))
    out = os.environ.get("QUADFO_ROBUSTNESS_OUT")
    if out:
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / f"{name}.json").write_text(json.dumps(figures, indent=1, default=str))


def run(coro, timeout=600):
    return asyncio.run(asyncio.wait_for(coro, timeout))


def flight_figures(r) -> dict:
    m = r.controller_metrics()
    tc = r.summary.get("telemetry_counters", {})
    return {"rc": r.rc, "rmse_pos_m": round(r.position_rmse_m, 4),
            **{f"rmse_{a}_m": round(m[a]["rmse"], 4) for a in ("x", "y", "z") if a in m},
            "ticks": tc.get("ticks"), "telemetry_drops": {k: v for k, v in tc.items() if not k.endswith("accepted")
                                                          and k != "ticks"},
            "relay": r.relay_summary.replace("\n", " | ")}


def _check_flight(r):
    assert r.rc == 0, f"exit {r.rc}: {r.controller_stderr[-800:]}"
    assert "Traceback" not in r.controller_stderr + r.sitl_stderr
    assert math.isfinite(r.position_rmse_m)
    assert r.summary.get("scenario_time_flown_s", 0) > 0


async def _pair(tmp: Path, duration, output, concurrent=False):
    """The clean and the impaired flight: concurrently for the short default run (halves its wall time; the
    figures match the sequential ones within noise), one after the other for the full scenario."""
    clean = e2e.fly_through_relay(tmp, seed=1, duration_s=duration, output=output, name=f"clean-{output}")
    imp = e2e.fly_through_relay(tmp, to_vehicle=IMPAIRED, to_controller=IMPAIRED, seed=1, duration_s=duration,
                                output=output, name=f"impaired-{output}", config_text=LOSSY_LINK_RETRIES)
    if concurrent:
        return tuple(await asyncio.gather(clean, imp))
    return await clean, await imp


LOSSY_LINK_RETRIES = "offboard: {timeouts: {command_retries: 8}}\n"
"""At ~20 % loss each way a command and its ACK both get through 64 % of the time, so MAVSDK's 3 retries leave
1.7 % per command (0.36^4) and the flight sends four that must be acknowledged (mode, arm, land, disarm): one
rehearsal of CI lost all four ARMs ("arm: no COMMAND_ACK after 4 attempts"). A user on such a link raises
``timeouts.command_retries`` the same way; 8 retries leave 3e-4 per command."""


def _ratio(clean, imp):
    return imp.position_rmse_m / clean.position_rmse_m


# ------------------------------------------------------------------------------------------------ short (default)
@pytest.fixture(scope="module")
def short_pair(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("impaired-short")
    return run(_pair(tmp, SHORT_S, "attitude", concurrent=True))


def test_short_flights_figures_and_relay(short_pair, request):
    clean, imp = short_pair
    report(request, "short_clean_attitude", flight_figures(clean))
    report(request, "short_impaired_attitude", {**flight_figures(imp), "rmse_ratio": round(_ratio(clean, imp), 3),
                                                "controller_error": imp.controller_stderr.strip()[-200:]})
    _check_flight(clean)
    s = imp.relay_stats
    for d in ("to_vehicle", "to_controller"):
        if s[d]["received"] > 500:
            assert 0.15 < s[d]["loss_ratio"] < 0.25
        assert 0.035 < s[d]["delay_mean_s"] < 0.07


def test_short_impaired_flight_completes_or_fails_safe(short_pair):
    """Whatever the link does, the controller either flies the scenario or stops cleanly: no traceback, a
    non-zero exit with its reason, and a vehicle that is disarmed at the end."""
    _clean, imp = short_pair
    assert "Traceback" not in imp.controller_stderr + imp.sitl_stderr
    if imp.rc != 0:
        lines = [ln for ln in imp.controller_stderr.splitlines() if "error" in ln]
        assert lines, imp.controller_stderr
    assert imp.heartbeats and not imp.heartbeats[-1][1] & 0x80, "vehicle still armed at the end"
    assert "physics_guard" not in imp.sitl_stderr and "nonfinite_command" not in imp.sitl_stderr


def test_short_impaired_flight_completes(short_pair):
    _clean, imp = short_pair
    _check_flight(imp)


def test_short_impaired_rmse_within_2x_of_clean(short_pair):
    """20 % loss, 50 ± 20 ms and reordering each way cost at most 2x the clean flight's position RMSE.

    Measured 18 Dec 2026 (8 pairs, load 13-14 from other sessions): clean 0.426-0.439 m, impaired 0.434-0.636 m,
    ratio 1.01-1.45 (median 1.07). It was 1.97-2.33 when F6 was fixed (docs/robustness.md), before the
    attitude-output position gains (config/controllers/*.yaml, attitude_output) took the position loop's
    crossover away from the attitude loop's lag; 2.0 keeps 38 % above the largest ratio measured since."""
    clean, imp = short_pair
    assert clean.rc == 0 and imp.rc == 0, (clean.rc, imp.rc, imp.controller_stderr[-500:])
    assert _ratio(clean, imp) <= 2.0, (clean.position_rmse_m, imp.position_rmse_m)


# ------------------------------------------------------------------------------------------------ the cut (default)
def _cut_flight(tmp: Path, *, cut_after_s=2.0, cut_s=4.0, watch_s=6.0, sitl_args=(), transform=None, name="cut",
                output="attitude"):
    async def during(relay, ev):
        while "flying" not in ev:
            await asyncio.sleep(0.02)
        await asyncio.sleep(cut_after_s)
        ev["cut"] = time.monotonic()
        if transform is None:
            relay.cut("both")
        else:
            relay.transforms.append(transform)
        await asyncio.sleep(cut_s)
        if transform is None:
            relay.restore("both")
        else:
            relay.transforms.remove(transform)
        ev["restore"] = time.monotonic()
        await asyncio.sleep(watch_s)

    return run(e2e.fly_through_relay(tmp, during=during, output=output, name=name,
                                     sitl_args=("--tlog", str(tmp / f"{name}-sitl.tlog"), *sitl_args)))


def _tlog(path):
    from quadfo_mav.mavlink.tlog import read_tlog

    recs = list(read_tlog(path))
    return recs


def _failsafe_figures(r):
    ev = r.events
    tc = ev["cut"]
    lands = [t - tc for t, d in r.of("COMMAND_LONG") if d[0] == 21 and t >= tc]
    texts = [(t - tc, d) for t, d in r.of("STATUSTEXT") if t >= tc]
    sitl_fs = [t for t, d in texts if "Failsafe" in d]
    last_sp = max([t for t in r.setpoint_times if t < tc + 0.5], default=math.nan) - tc
    modes = [(t - tc, cm, bm & 0x80) for t, bm, cm, _ss in r.heartbeats if t >= tc]
    return {
        "controller_rc": r.rc,
        "controller_failsafe_land_after_cut_s": round(lands[0], 3) if lands else None,
        "controller_land_commands": len(lands),
        "controller_last_setpoint_after_cut_s": round(last_sp, 3),
        "sitl_failsafe_after_cut_s": round(sitl_fs[0], 3) if sitl_fs else None,
        "sitl_texts": [d for _t, d in texts][:6],
        "modes_after_cut": sorted({hex(cm) for _t, cm, _a in modes}),
    }


@pytest.fixture(scope="module")
def cut_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cut")
    return tmp, _cut_flight(tmp)


def test_cut_triggers_both_failsafes(cut_run, request):
    tmp, r = cut_run
    f = _failsafe_figures(r)
    report(request, "cut_failsafes", f)
    # controller: stops streaming with the telemetry, declares it lost after stale_timeout_s, commands LAND
    # (its retries go into the cut), gives up after failsafe_command_s and exits non-zero
    assert r.rc not in (0, None), r.controller_stderr[-500:]
    assert "telemetry lost" in r.controller_stderr
    assert f["controller_last_setpoint_after_cut_s"] < 0.1
    # the stale clock starts at the last datagram received, which can precede the relay's cut stamp by
    # part of a telemetry period: the same 10 ms allowance as the SITL's bound below
    assert STALE_S - 0.01 <= f["controller_failsafe_land_after_cut_s"] <= STALE_S + 0.25
    # SITL: offboard lost after COM_OF_LOSS_T, then its action (LAND)
    assert COM_OF_LOSS_T - 0.01 <= f["sitl_failsafe_after_cut_s"] <= COM_OF_LOSS_T + 0.25
    assert any("AUTO.LAND" in t or "Land" in t for t in f["sitl_texts"])
    assert hex(AUTO_LAND) in f["modes_after_cut"]


def test_after_the_cut_the_vehicle_lands_in_place(cut_run, request):
    tmp, r = cut_run
    tc = r.events["cut"]
    pos = [(t - tc, d) for t, d in r.of("LOCAL_POSITION_NED")]
    at_cut = [d for t, d in pos if t <= 0][-1]
    after = [(t, d) for t, d in pos if t > 0]
    end = after[-1][1]
    horiz = max(math.hypot(d[1] - at_cut[1], d[2] - at_cut[2]) for _t, d in after)
    landed = [t - tc for t, d in r.of("EXTENDED_SYS_STATE") if t > tc and d == 1]  # MAV_LANDED_STATE_ON_GROUND
    disarmed = [t - tc for t, bm, _cm, _s in r.heartbeats if t > tc and not bm & 0x80]
    report(request, "cut_landing", {"max_horizontal_excursion_m": round(horiz, 3), "altitude_at_cut_m": round(-at_cut[3], 3),
                                    "on_ground_after_s": round(landed[0], 3) if landed else None,
                                    "disarmed_after_s": round(disarmed[0], 3) if disarmed else None,
                                    "final_speed_m_s": round(math.sqrt(end[4] ** 2 + end[5] ** 2 + end[6] ** 2), 3)})
    assert landed and disarmed, "the vehicle never reported being on the ground and disarmed"
    assert "physics_guard" not in r.sitl_stderr and "nonfinite_command" not in r.sitl_stderr, r.sitl_stderr[-300:]
    assert abs(end[3]) < 0.05 and math.sqrt(end[4] ** 2 + end[5] ** 2 + end[6] ** 2) < 0.05
    assert horiz < 1.0, f"drifted {horiz:.2f} m horizontally after the cut"


def test_tlogs_are_whole_up_to_the_cut(cut_run, request):
    tmp, r = cut_run
    cut_wall = r.events["cut"] + r.mono_to_wall
    ctl = _tlog(r.run_dir / "flight.tlog")
    sitl = _tlog(tmp / "cut-sitl.tlog")
    figures = {}
    for name, recs in (("controller", ctl), ("sitl", sitl)):
        assert recs, f"{name} tlog is empty"
        assert all(rec.msg is not None for rec in recs), f"{name} tlog holds undecodable frames"
        ts = [rec.t_us / 1e6 for rec in recs]
        assert all(b >= a for a, b in zip(ts, ts[1:])), f"{name} tlog time goes back"
        # what this end received from the other, by type: the last of them is at the cut, not before
        other = 1 if name == "controller" else 191
        last_rx = max(rec.t_us / 1e6 for rec in recs if rec.msg.get_srcComponent() == other)
        figures[f"{name}_records"] = len(recs)
        figures[f"{name}_last_rx_before_cut_ms"] = round((cut_wall - last_rx) * 1000, 1)
        assert -0.05 <= cut_wall - last_rx <= 0.1, f"{name} tlog: last frame from the other end {cut_wall - last_rx:.3f} s before the cut"
    report(request, "cut_tlogs", figures)


# ------------------------------------------------------------------------------------------------ slow
@pytest.mark.slow
@pytest.mark.parametrize("output", [
    # attitude: F9 (docs/robustness.md) diverged here with the torque-tuned position gains; with the
    # attitude-output gains (4cda9ce) it flies, and the excursion failsafe stays quiet over the 80 s
    "attitude",
    pytest.param("torque", marks=pytest.mark.xfail(strict=True, reason=(
        "a torque-level loop over the relay's 100 ms round trip is unstable: the vehicle tumbles "
        "(attitude_implausible), the SITL's offboard-loss failsafe lands it (exit 4); 25 ms of pure delay "
        "already gives 3.9 m RMSE"))),
])
def test_paper_scenario_impaired_rmse_within_2x(tmp_path, output, request):
    clean, imp = run(_pair(tmp_path, None, output), timeout=900)
    report(request, f"paper_clean_{output}", flight_figures(clean))
    report(request, f"paper_impaired_{output}", {**flight_figures(imp), "rmse_ratio": round(_ratio(clean, imp), 3)})
    _check_flight(clean)
    _check_flight(imp)
    assert _ratio(clean, imp) <= 2.0


@pytest.mark.slow
@pytest.mark.parametrize("name, imp", [
    ("loss20", Impairment(loss=0.2)),
    ("delay50", Impairment(delay_s=0.05)),
    ("jitter20", Impairment(delay_s=0.05, jitter_s=0.02)),
    ("reorder", Impairment(reorder=0.1, reorder_delay_s=0.03)),
    ("duplicate", Impairment(duplicate=0.2)),
])
@pytest.mark.parametrize("output", ["attitude", "torque"])
def test_one_impairment_at_a_time(tmp_path, name, imp, output, request):
    """Diagnostics: which impairment costs what (figures only; completes or fails safe)."""
    r = run(e2e.fly_through_relay(tmp_path, to_vehicle=imp, to_controller=imp, seed=2, duration_s=10.0,
                                  output=output, name=name))
    report(request, f"single_{name}_{output}", flight_figures(r))
    assert r.rc in (0, 3, 4), r.controller_stderr[-500:]
    assert "Traceback" not in r.controller_stderr + r.sitl_stderr


@pytest.mark.slow
def test_cut_with_hold_action_holds_position(tmp_path, request):
    r = _cut_flight(tmp_path, sitl_args=("--param", "COM_OBL_RC_ACT=5"), name="hold", watch_s=4.0)  # 5: Hold
    f = _failsafe_figures(r)
    tc = r.events["cut"]
    pos = [(t - tc, d) for t, d in r.of("LOCAL_POSITION_NED")]
    at_fs = [d for t, d in pos if t <= COM_OF_LOSS_T + 0.5][-1]
    late = [d for t, d in pos if t > COM_OF_LOSS_T + 2.0]
    drift = max(math.dist(d[1:4], at_fs[1:4]) for d in late)
    f["hold_drift_m"] = round(drift, 3)
    report(request, "cut_hold", f)
    assert r.rc not in (0, None)
    assert hex(AUTO_LOITER) in f["modes_after_cut"]
    assert drift < 0.5


@pytest.mark.slow
def test_attitude_only_outage_triggers_the_controller_failsafe(tmp_path, request):
    from quadfo_mav.testing.impair import without_msgids

    strip = without_msgids(30)  # ATTITUDE

    def no_attitude(direction, data):
        return strip(direction, data) if direction == "to_controller" else data

    r = _cut_flight(tmp_path, transform=no_attitude, name="noatt", cut_s=3.0, watch_s=3.0)
    f = _failsafe_figures(r)
    report(request, "attitude_outage", f)
    assert "telemetry lost" in r.controller_stderr
    assert f["controller_failsafe_land_after_cut_s"] is not None
    assert f["controller_failsafe_land_after_cut_s"] <= STALE_S + 0.25


@pytest.mark.slow
def test_cut_in_torque_mode_lands_in_place(tmp_path, request):
    r = _cut_flight(tmp_path, output="torque", name="cut-torque")
    tc = r.events["cut"]
    f = _failsafe_figures(r)
    pos = [(t - tc, d) for t, d in r.of("LOCAL_POSITION_NED")]
    at_cut = [d for t, d in pos if t <= 0][-1]
    horiz = max(math.hypot(d[1] - at_cut[1], d[2] - at_cut[2]) for t, d in pos if t > 0)
    before_fs = [-d[3] for t, d in pos if 0 < t < (f["sitl_failsafe_after_cut_s"] or COM_OF_LOSS_T)]
    report(request, "cut_torque", {**f, "max_horizontal_excursion_m": round(horiz, 3),
                                   "altitude_at_cut_m": round(-at_cut[3], 3),
                                   "min_altitude_before_sitl_failsafe_m": round(min(before_fs), 3),
                                   "sitl_summary": r.sitl_stderr.strip()[-200:]})
    # still flying (at least half its height) when the vehicle's own failsafe takes over, and no tumble
    assert min(before_fs) >= 0.5 * -at_cut[3] and "physics_guard" not in r.sitl_stderr
