"""quadfo-mav against a real autopilot: PX4 v1.16 SITL with its SIH quadrotor (``../shared/px4-sih``).

Every flight starts a PX4 of its own (:class:`quadfo_mav.testing.autopilots.Px4Sih`, in a work directory
under ``tmp_path``; the shared folder stays read-only) and flies ``quadfo-mav --connect`` with attitude output
through the paper scenario (:func:`quadfo_mav.testing.px4_flight.fly_px4`). PX4 runs ``SPEED`` times faster than
real time (``PX4_SIM_SPEED_FACTOR``); the client keeps up (it answers each sample in ~0.2 ms of wall time).

Skipped only when the shared folder is not beside the repository (``$QUADFO_SHARED`` or ``../shared``); a
folder that is there but cannot start PX4 is a failure.

What is asserted, and why these bounds (measured 18 Dec 2026 on the 2-core machine with other sessions' tests
running, load 4-7; see docs/offboard.md, "PX4 SIH"):

- every controller: exit 0, PX4's own landed state ON_GROUND after the hand-over to its LAND (from 50 s, once the
  vehicle has settled over the last waypoint: ``landing.settle_*``, 10 s at most), disarmed, never out of
  OFFBOARD before our LAND, no excursion failsafe;
- the landing does not slide (:meth:`~quadfo_mav.testing.px4_flight.Px4Flight.landing_problems`; the bounds
  and their reasons are in ``quadfo_mav/testing/px4_flight.py``): on SIH's ground truth nothing moves once PX4
  says ON_GROUND, the last 0.2 m of the descent move at most 0.6 m horizontally, no climb after our LAND;
- on the truth, no more than ``CONTACT_MAX_S`` on the ground in flight (the client flies the barometer's height,
  ``HEIGHT_SOURCE``; on EKF2's the vehicle sat on the ground in flight in most flights);
- tracking on the estimate (EKF2's LOCAL_POSITION_NED, z the barometer's), 10-50 s, below ``RMSE_10_50_M`` per axis: a bound that
  catches a diverging or limit-cycling flight, not a performance claim (the figures are in the table that
  ``python -m quadfo_mav.testing.px4_campaign`` prints);
- the first step's overshoot on the estimate below ``OVERSHOOT_LIMIT``: a windup bound, not issue 14's 10 % (see
  there why PX4 SIH does not allow that on its estimate).
"""
import asyncio
import json
import math
import os
import warnings
from pathlib import Path

import pytest
import yaml

from quadfo_mav.offboard.settings import load_offboard
from quadfo_mav.offboard.state_machine import EXIT_FAILSAFE, EXIT_LEFT_OFFBOARD, EXIT_OK
from quadfo_mav.testing.autopilots import Px4Sih, can_realtime
from quadfo_mav.testing.impair import Impairment
from quadfo_mav.testing.px4_flight import cut_after, fly_px4

pytestmark = pytest.mark.skipif(not Px4Sih.home().is_dir(), reason=str(Px4Sih.unavailable()))

SPEED = float(os.environ.get("QUADFO_PX4_SPEED", "2"))
"""PX4_SIM_SPEED_FACTOR of these flights. 4 is unreliable on a loaded 2-core machine: a 60 ms stall of the client
(load 7-9) is 0.24 s of vehicle time, more than telemetry.max_missed_ticks (50 periods, 0.2 s), and 3 of 6
flights ended in the "telemetry gap" failsafe; at 2 the same stall is 0.12 s."""
REALTIME = 10 if can_realtime() else 0
"""PX4, the client and the relay under SCHED_FIFO where allowed (as on a flight computer, docs/performance.md):
at load 9-11 from other sessions, without it the client's latency p99 reached 18 ms of wall time and a PTFSMC
flight diverged within 7 s."""
RMSE_10_50_M = {"ptfsmc": 0.8, "pttsmm": 1.2, "pid": 0.8}
"""PTTSMM drifts in y on EKF2's horizontal velocity error: its 10-50 s y RMSE on the estimate was 0.32-0.94 m in the
30-flight campaign of 18 Dec (4 of 10 above 0.8 m) and 0.35-1.02 m in the 13 flights of 16:41-17:16 (4 above 0.8,
on EKF2's and on the barometer's height alike): 0.8 m failed a third of its flights, twice in a row at 16:58."""
HEIGHT_SOURCE = "baro"
"""The client flies the barometer's height (``estimate.height_source``, docs/offboard.md "Height source"): on EKF2's
height the truth sat on the ground in flight in 24 of 30 flights (up to 12 s), on the barometer's in none of 30,
and such a flight is not a clean landing (``px4_flight.CONTACT_MAX_S``)."""
SETTLE_TIMEOUT_S = load_offboard().raw["landing"]["settle_timeout_s"]
OVERSHOOT_LIMIT = {"x": 1.0, "y": 1.0, "z": 1.0}
"""First-step overshoot on EKF2's estimate (issue 14), a bound that catches windup at takeoff (ArduCopter SITL before
the hold: 65 / 66 / 166 %), not the issue's 10 %, which PX4 SIH's estimate does not allow any controller reliably:
measured at SPEED 2 (18 Dec 2026), PTFSMC 4.5 / 20.6 / 14.4 % (load 1-4) and 17.6 / 57.7 / 23.8 % (load 17-19), PTTSMM
14.2 / 30.9 / 9.0 and 22.6 / 0.0 / 7.3 %, the PID with pid.yaml's gains 0.3 / 0.0 / 7.4 and 0.0 / 11.9 / 4.8 % (with
PX4's default gains 23.7 / 42.8 / 4.5 %); PX4's own position controller on
the same step (SET_POSITION_TARGET_LOCAL_NED, with PX4's takeoff) 56.1 / 57.9 / 5.3 and 63.4 / 61.5 / 7.3 %. The
excess is not a transient past the target: EKF2's estimate wanders 0.1-0.4 m over seconds after the vehicle has
arrived (GPS noise 0.2 m, SIH's IMU noise; docs/sensing.md), and a controller follows it only as fast as its position
loop (the PID's stiffer tuned loop follows it closely, the sliding-mode laws' attitude-output loops are soft)."""


def fly(tmp_path, controller, **kw):
    kw.setdefault("height_source", HEIGHT_SOURCE)
    return asyncio.run(fly_px4(tmp_path, controller, speed_factor=SPEED, realtime_priority=REALTIME, **kw))


def assert_landed_cleanly(r):
    log = r.flight_log
    assert r.rc == EXIT_OK, r.describe() + "\n" + log[-3000:]
    assert r.landed and r.disarmed and not r.left_offboard, r.describe()
    assert "s: handing over to the vehicle's LAND" in log
    t_handover = float(log.split("final descent at scenario time ")[1].split(" s")[0])
    assert 50.0 <= t_handover < 50.0 + SETTLE_TIMEOUT_S + 0.02, t_handover
    assert "excursion" not in log
    assert not r.landing_problems(), (r.landing_problems(), r.describe())


def fly_and_land(tmp_path, controller, rmse_10_50_m, **kw):
    """A full flight that must land cleanly, flown a second time (and said so) only if the first missed.

    The retry stays for a loaded machine and EKF2's horizontal error at the hand-over (2 of 30 slid too far before
    the settled hand-over; on EKF2's height, before the barometer's, the vehicle also sat on the ground in flight
    in most flights). The strict count is
    ``test_ten_of_ten_clean_landings_per_controller`` (``-m slow``). Two misses in a row fail, with the first
    one's reason in the message."""
    first = ""
    for attempt in (1, 2):
        r = fly(tmp_path / f"attempt{attempt}", controller, **kw)
        print(r.describe())
        try:
            assert_landed_cleanly(r)
            assert max(r.rmse_cm_10_50) <= 100 * rmse_10_50_m, r.describe()
            if first:
                warnings.warn(f"PX4 SIH {controller}: the first flight missed, the second landed: {first}")
            return r
        except AssertionError as e:
            if attempt == 2:
                raise AssertionError(f"two flights in a row missed; first: {first}\nsecond: {e}") from None
            first = str(e)[:2000]


@pytest.mark.parametrize("controller", ["ptfsmc", "pttsmm", "pid"])
def test_every_controller_flies_the_paper_scenario_and_px4_lands_it(tmp_path, controller):
    r = fly_and_land(tmp_path, controller, RMSE_10_50_M[controller])
    assert "height source: barometer from here" in r.flight_log and "flying the autopilot's z" not in r.flight_log
    if controller == "ptfsmc":  # the replay guarantee on a real autopilot, barometer height included
        from quadfo_mav.offboard.replay import replay
        rp = replay(r.run_dir / "flight.tlog")
        assert rp.identical and rp.recorded > 5000, rp.difference
    m = json.loads((r.run_dir / "metrics.json").read_text())["controllers"][controller]
    over = {k: m[k]["overshoot"][0] for k in "xyz"}
    print(f"{controller}: first-step overshoot x/y/z {[round(100 * v, 1) for v in over.values()]} %, RMSE x/y/z "
          f"{[round(100 * m[k]['rmse'], 1) for k in 'xyz']} cm")
    assert all(v is not None and v <= OVERSHOOT_LIMIT[k] for k, v in over.items()), (over, OVERSHOOT_LIMIT)


PRESETS = Path(__file__).resolve().parent.parent / "config" / "presets"


def preset_args(tmp_path, name):
    """``--config`` for a shipped preset, with this run's real-time priority and height source merged in: fly_px4
    passes its own ``--config client.yaml`` first, and the client reads only the last ``--config`` it is given."""
    doc = yaml.safe_load((PRESETS / f"{name}.yaml").read_text())
    doc.setdefault("offboard", {}).setdefault("estimate", {})["height_source"] = HEIGHT_SOURCE
    if REALTIME:
        doc.setdefault("offboard", {}).setdefault("control", {})["realtime_priority"] = REALTIME
    tmp_path.mkdir(parents=True, exist_ok=True)
    cfg = tmp_path / f"{name}.yaml"
    cfg.write_text(yaml.safe_dump(doc, sort_keys=False))
    return ("--config", str(cfg))


@pytest.mark.parametrize("controller", [
    "ptfsmc",
    pytest.param("pttsmm", marks=pytest.mark.slow),
    pytest.param("pid", marks=pytest.mark.slow),
])
def test_tuned_sih_preset_flies_px4_and_lands(tmp_path, controller):
    """Issue 13: every tuned PX4 SIH preset (``config/presets/px4-sih-attitude-*.yaml``, tuned in the model) flies
    PX4 SIH and lands cleanly, with the same bounds as today's gains. One flight in the default run (PTFSMC, the
    paper's controller); the other two are ``-m slow`` (the suite's CI budget). Their tracking against the
    starting gains is in docs/tuning-results/px4-sih-flights.md."""
    fly_and_land(tmp_path, controller, RMSE_10_50_M[controller],
                 args=preset_args(tmp_path, f"px4-sih-attitude-{controller}"))


def test_setpoint_stream_stopping_makes_px4_leave_offboard_and_the_client_exit_4(tmp_path):
    """The client's setpoints stop reaching PX4 (the relay cuts client→vehicle 8 s into the flight): PX4's
    offboard-loss failsafe (COM_OF_LOSS_T) takes the vehicle out of OFFBOARD; the client, which still hears it,
    stops commanding and exits 4 (docs/offboard.md: the vehicle left OFFBOARD)."""
    r = fly(tmp_path, "ptfsmc", duration_s=30.0, during=cut_after(8.0, "to_vehicle"))
    log = r.flight_log
    assert "cut" in r.events, r.describe()
    assert r.rc == EXIT_LEFT_OFFBOARD, r.describe() + "\n" + log[-3000:]
    assert "left OFFBOARD" in log and r.left_offboard
    assert "Failsafe" in r.px4_log or "failsafe" in r.px4_log, r.px4_log[-2000:]


def test_telemetry_cut_makes_the_client_command_land_and_exit_3(tmp_path):
    """PX4's telemetry stops reaching the client (the relay cuts vehicle→client 8 s into the flight): after
    telemetry.stale_timeout_s the client commands LAND (failsafe.action), which still reaches PX4, and exits 3
    once its acknowledgement is overdue. PX4 lands (its console says so; the truth ends on the ground)."""
    r = fly(tmp_path, "ptfsmc", duration_s=30.0, during=cut_after(8.0, "to_controller"), linger_s=6.0)
    log = r.flight_log
    assert "cut" in r.events, r.describe()
    assert r.rc == EXIT_FAILSAFE, r.describe() + "\n" + log[-3000:]
    assert "telemetry lost" in log and "failsafe: land" in log
    assert "Landing at current position" in r.px4_log.split("Armed by", 1)[1], r.px4_log[-2000:]
    assert "Landing detected" in r.px4_log, r.px4_log[-2000:]
    assert abs(r.truth[-1][3]) < 0.15, r.truth[-1]  # on the ground where it took off


# Each way: 10 ms ± 4 ms of delay in vehicle time (the relay's delays are wall clock, PX4's clock runs SPEED
# times faster) and 2 % loss.
IMPAIRED = Impairment(delay_s=0.010 / SPEED, jitter_s=0.004 / SPEED, loss=0.02)
IMPAIRED_RMSE_10_50_M = 0.8


def test_impaired_link_flight_completes_and_lands(tmp_path):
    r = fly_and_land(tmp_path, "ptfsmc", IMPAIRED_RMSE_10_50_M, to_vehicle=IMPAIRED, to_controller=IMPAIRED, seed=3)
    print(r.relay_stats)
    assert r.relay_stats["to_controller"]["loss_ratio"] > 0.01
    assert all(math.isfinite(v) for v in r.rmse_cm)


@pytest.mark.slow
def test_ten_of_ten_clean_landings_per_controller(tmp_path):
    """Issue 11 part 4 on PX4 SIH: 10 flights per controller (about 20 min at SPEED 2), every one exits 0, lands
    (PX4's ON_GROUND), disarms, without an excursion or a slide (the bounds above). The same campaign as
    ``quadfo-mav campaign-px4 --flights 10``, whose table this prints."""
    from quadfo_mav.commands.campaign_px4 import CONTROLLERS, campaign, table

    records = asyncio.run(campaign(tmp_path, CONTROLLERS, 10, SPEED, REALTIME, "paper", say=print,
                                   height_source=HEIGHT_SOURCE))
    print(table(records, CONTROLLERS))
    bad = [r for r in records if not r["clean_landing"]]
    assert not bad, bad
