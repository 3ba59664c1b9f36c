"""Landing on a biased estimate: every controller lands and disarms on the bundled SITL's ``gps`` sensor profile
(an EKF2-like estimate that wanders tens of centimetres, up to ~0.8 m in height), with no excursion and no
slide after touchdown, judged on the SITL's ground truth (:mod:`quadfo_mav.offboard.landings`).

The fast test flies a short hop per controller, torque output (the paper's first step, 0.6 m up and 0.6 m
across, for 6 s, then the final descent, handed over to the vehicle's LAND; seed 1, whose height estimate
shows the liftoff late: with the whole controller reset until then, PTFSMC tumbled into the excursion
failsafe); one paper scenario flight (seed 0, where the autopilot's height estimate meets the ground) on the
barometer's height, as the PX4 SIH tests fly; the slow one is the 10-of-10 check of docs/offboard.md ("Landing"):
the paper scenario, seeds 0-9, every controller, torque and attitude output, on the barometer's height
(``quadfo-mav fly --sensors gps --seeds 0-9 --config`` with ``estimate: {height_source: baro}``).
"""
import asyncio

import pytest

from quadfo_mav.offboard.flight import plan_from_options
from quadfo_mav.offboard.landings import MAX_SLIDE_M, landing_of
from quadfo_mav.offboard.replay import replay
from quadfo_mav.offboard.session import run_flight
from quadfo_mav.sensing import load_sensors

HOP = """scenario:
  duration_s: 10.0
  reference:
    waypoints:
      - {t_s: 0.0, pos_nwu_m: [0.6, 0.6, 0.6]}
      - {t_s: 6.0, pos_nwu_m: [0.6, 0.6, 0.0]}
"""


def fly_gps(out, controller, output, seed, config_file=None, timeout=600.0):
    plan = plan_from_options(connect=None, controller=controller, output=output, config_file=config_file)
    options = {"sensors": load_sensors(None, "gps"), "seed": seed}
    return asyncio.run(asyncio.wait_for(run_flight(plan, out, plots=False, sitl_options=options), timeout))


def check_landing(r):
    ld = landing_of(r.out)
    assert r.code == 0, r.reason
    assert ld.landed and ld.disarmed and not ld.excursion, ld
    assert ld.slide_m is not None and ld.slide_m <= MAX_SLIDE_M, ld
    return ld


@pytest.mark.parametrize("controller", ["ptfsmc", "pttsmm", "pid"])
def test_hop_on_the_gps_profile_lands_and_disarms(tmp_path, controller):
    cfg = tmp_path / "hop.yaml"
    cfg.write_text(HOP)
    r = fly_gps(tmp_path / "run", controller, "torque", seed=1, config_file=str(cfg))
    check_landing(r)
    assert replay(r.out / "flight.tlog").identical


BARO = "offboard:\n  estimate:\n    height_source: baro\n"
"""The client flies the barometer's height (``estimate.height_source: baro``), as the PX4 SIH tests do."""


def test_paper_scenario_on_the_barometer_height_lands_clean_where_the_estimate_meets_the_ground(tmp_path):
    """Seed 0, PTTSMM, torque output: on the autopilot's height estimate (the client's default) the settled filter
    wanders up and the vehicle meets the ground in flight (docs/offboard.md, "On the barometer's height"). Flying
    the barometer's height, as the PX4 SIH tests do, the same flight is clean: the bundled SITL's ALTITUDE carries
    the gps profile's own barometer, the client flies it from the start to the hand-over (no fallback to the
    autopilot's z), lands, and a replay of the log gives the same setpoints bit for bit."""
    cfg = tmp_path / "baro.yaml"
    cfg.write_text(BARO)
    r = fly_gps(tmp_path / "run", "pttsmm", "torque", seed=0, config_file=str(cfg))
    ld = check_landing(r)
    assert ld.ok and ld.contacts_in_flight == 0, ld
    log = (r.out / "flight.log").read_text()
    assert "height source: barometer from here" in log
    assert "flying the autopilot's z" not in log
    assert replay(r.out / "flight.tlog").identical


@pytest.mark.slow
@pytest.mark.parametrize("output", ["torque", "attitude"])
@pytest.mark.parametrize("controller", ["ptfsmc", "pttsmm", "pid"])
def test_paper_scenario_on_the_gps_profile_lands_in_10_of_10_seeds(tmp_path, controller, output):
    """On the barometer's height, as PX4 SIH is flown (60 of 60 on 18 Dec 2026; on the autopilot's height estimate,
    the client's default, 53 of 60: every controller meets the ground in flight in seed 0, docs/offboard.md)."""
    cfg = tmp_path / "baro.yaml"
    cfg.write_text(BARO)
    failed = []
    for seed in range(10):
        r = fly_gps(tmp_path / f"seed-{seed}", controller, output, seed, config_file=str(cfg))
        ld = landing_of(r.out)
        if not ld.ok:
            failed.append((seed, ld))
    assert not failed, failed
