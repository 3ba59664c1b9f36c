"""End to end over real UDP against the bundled SITL in lockstep (quadfo-mav fly without --connect).

Tracking bounds, and why:

- ``--output torque`` is the paper's full cascade: the SITL applies the normalised torques and thrust through the
  same model, allocation and plant as ``quadfo-mav sim``; the flight differs from the in-process simulation only
  by the MAVLink path (float32 fields, normalisation, sample-and-hold at the 4 ms lockstep period) and by the
  disturbance origin (the SITL starts it when armed, the scenario starts one period later). So the position
  RMSE over MAVLink must be within 3 % (+ 3 mm) of the simulation with the same 4 ms control period: a
  tighter check of the frames, the scaling and the lockstep than any absolute bound.
- ``--output attitude`` closes the attitude loop in the SITL's PX4-style controller instead. The cascade PID
  (designed for such a vehicle) must track as well as in the simulation (same 3 %, + 1 cm). The sliding-mode
  controllers fly their ``attitude_output`` gains (config/controllers/*.yaml): with their torque-mode gains
  their velocity feedback crossed over near the PX4 attitude loop's bandwidth and limit-cycled at 1 Hz (tilt
  setpoint to 0.35 rad, tilt limit hit, phi/theta RMSE ~200 mrad over 20 s). Bounds, measured on this 4 s
  flight (after the fix): PTFSMC position RMSE within 3.7 % of the torque-mode simulation (bound 8 % + 5 mm),
  PTTSMM, slower by its preset, 1.35-1.72x (bound 2x); no saturation; max airborne phi/theta error 0.019 rad
  (PTFSMC, bound 0.03) and 0.042 rad (PTTSMM, bound 0.06), against 0.17 / 0.43 rad before.
  ``test_attitude_output_does_not_limit_cycle`` flies 20 s (the limit cycle took seconds to grow).
"""
import asyncio
import math
import time

import numpy as np
import pytest

from quadfo_mav.experiment import prepare
from quadfo_mav.mavlink import px4
from quadfo_mav.mavlink.codec import Codec, mavlink2
from quadfo_mav.mavlink.link import open_link
from quadfo_mav.mavlink.tlog import read_tlog
from quadfo_mav.metrics import compute_metrics
from quadfo_mav.offboard.flight import plan_from_options
from quadfo_mav.offboard.replay import replay
from quadfo_mav.offboard.session import run_flight
from quadfo_mav.offboard.state_machine import EXIT_FAILSAFE, EXIT_INTERRUPTED, EXIT_LEFT_OFFBOARD, EXIT_OK

DURATION_S = 4.0
SETPOINTS = ("SET_ATTITUDE_TARGET", "SET_ACTUATOR_CONTROL_TARGET")
RUN_FILES = ("flight.tlog", "ticks.npz", "metrics.json", "config.yaml", "report.md", "flight.log", "summary.json",
             "fig03_positions.png", "fig11_path_2d.png")
_SIM_CACHE: dict = {}


def sim_rmse(controller: str, duration: float = DURATION_S):
    """Position RMSE (x, y, z) of the in-process simulation at the flight's 4 ms control period."""
    key = (controller, duration)
    if key not in _SIM_CACHE:
        exp = prepare(controllers=[controller], duration_s=duration, control_dt_s=0.004)
        m = compute_metrics(exp.run(controller).series)
        _SIM_CACHE[key] = np.array([m[c]["rmse"] for c in ("x", "y", "z")])
    return _SIM_CACHE[key]


def fly(tmp_path, *, controller="ptfsmc", output="torque", duration=DURATION_S, knob=None, at_s=None, plots=False,
        extra_links=(), dry_run=False, timeout=60.0, config_file=None):
    """One flight against the embedded SITL; ``knob(sitl, client, marks)`` runs once ``at_s`` s of the scenario
    have been flown (vehicle time)."""
    async def main():
        plan = plan_from_options(connect=None, controller=controller, output=output, duration_s=duration,
                                 dry_run=dry_run, config_file=config_file)
        marks: dict = {}

        def on_client(client, sitl):
            marks["sitl"] = sitl
            if knob is None:
                return

            async def watch():
                seq = client.pilot.seq
                while seq.fly_t0_s is None or sitl.vehicle.t_us / 1e6 < seq.fly_t0_s + at_s:
                    await asyncio.sleep(0)
                marks["knob_mono"] = time.monotonic()
                marks["knob_unix"] = time.time()
                marks["knob_t_us"] = sitl.vehicle.t_us
                await knob(sitl, client, marks)

            marks["task"] = asyncio.create_task(watch())

        try:
            r = await asyncio.wait_for(run_flight(plan, tmp_path / "run", plots=plots, on_client=on_client,
                                                  sitl_options={"extra_links": tuple(extra_links)}), timeout)
        finally:
            if "task" in marks:
                marks["task"].cancel()
        marks["end_mono"] = time.monotonic()
        return r, marks

    return asyncio.run(main())


def exchanged_until_release(run_dir, types=None):
    """(component, type, payload) of every message in the run's tlog until the client hands the lockstep clock back
    (SET_MESSAGE_INTERVAL(ATTITUDE, -1)): all of them but the client's own wall-clock heartbeats, or only ``types``."""
    out = []
    for rec in read_tlog(run_dir / "flight.tlog"):
        m = rec.msg
        if m is None:
            continue
        if m.get_type() == "COMMAND_LONG" and m.command == px4.MAV_CMD_SET_MESSAGE_INTERVAL and m.param2 == -1 \
                and int(m.param1) == mavlink2.MAVLINK_MSG_ID_ATTITUDE:
            break
        if (m.get_type() in types) if types is not None else (m.get_type() != "HEARTBEAT" or m.get_srcComponent() == 1):
            out.append((m.get_srcComponent(), m.get_type(), bytes(rec.frame[10:10 + rec.frame[1]])))
    return out


def tlog_setpoints(path):
    return [rec for rec in read_tlog(path) if rec.msg is not None and rec.msg.get_type() in SETPOINTS]


@pytest.mark.parametrize("controller,output", [("ptfsmc", "torque"), ("pttsmm", "torque"), ("pid", "torque"),
                                               ("pid", "attitude"), ("ptfsmc", "attitude"), ("pttsmm", "attitude")])
def test_shortened_scenario_with_each_controller_and_output(tmp_path, controller, output):
    r, marks = fly(tmp_path, controller=controller, output=output, plots=(controller, output) == ("ptfsmc", "torque"))
    assert r.code == EXIT_OK, r.reason
    sitl = marks["sitl"]
    assert not sitl.autopilot.armed and sitl.vehicle.on_ground()
    m = r.metrics["controllers"][controller]
    rmse = np.array([m[c]["rmse"] for c in ("x", "y", "z")])
    ref = sim_rmse(controller)
    if output == "torque":
        assert np.all(np.abs(rmse - ref) <= 0.03 * ref + 0.003), (rmse, ref)
    elif controller == "pid":
        assert np.all(np.abs(rmse - ref) <= 0.03 * ref + 0.01), (rmse, ref)
    else:
        if controller == "ptfsmc":
            assert np.all(np.abs(rmse - ref) <= 0.08 * ref + 0.005), (rmse, ref)
        else:
            assert np.all(rmse <= 2.0 * ref), (rmse, ref)
        assert m["saturation_s"]["any"] == 0.0, m["saturation_s"]
        ang = max(m[c]["max_abs_err_airborne"] for c in ("phi", "theta"))
        assert ang <= {"ptfsmc": 0.03, "pttsmm": 0.06}[controller], ang
    # every setpoint finite and acknowledging a lockstep frame; the SITL applied all of them
    sps = tlog_setpoints(r.out / "flight.tlog")
    assert len(sps) == r.summary["setpoints_sent"] and sitl.counters["setpoint_ok"] == len(sps)
    vals = [v for rec in sps for v in (rec.msg.controls[:4] if output == "torque" else [*rec.msg.q, rec.msg.thrust])]
    assert all(math.isfinite(v) for v in vals)
    files = RUN_FILES if (controller, output) == ("ptfsmc", "torque") else RUN_FILES[:7]
    for f in files + (f"timeseries-{controller}.npz",):
        assert (r.out / f).exists(), f
    # and the flight replays bit for bit
    rep = replay(r.out / "flight.tlog")
    assert rep.identical, rep.difference


# 20 s of the paper scenario, attitude output, embedded SITL (``quadfo-mav --output attitude --controller X
# --duration 20``). Before the attitude_output gains: PTFSMC RMSE x/y/z 13.6/12.8/12.2 cm, phi/theta RMSE
# 176/156 mrad, tilt setpoint oscillating at 1.0 Hz up to 0.35 rad; PTTSMM 19.4/16.3/9.4 cm, 206/227 mrad,
# tilt limit reached. After (measured): PTFSMC 13.8/11.9/12.6 cm, 14.5/18.4 mrad, steady error (last second of
# the 0-10 s and 10-20 s windows) 1.28 cm, no tilt saturation; PTTSMM 16.5/13.3/14.3 cm, 10.2/25.7 mrad, steady
# 3.9 cm (no integral action: the boundary layer leaves a disturbance offset). Bounds ~25 % above these.
ATTITUDE_20S_BOUNDS = {
    "ptfsmc": {"rmse_pos": 0.175, "rmse_ang": 0.025, "steady_pos": 0.016},
    "pttsmm": {"rmse_pos": 0.21, "rmse_ang": 0.033, "steady_pos": 0.05},
}


@pytest.mark.parametrize("controller", list(ATTITUDE_20S_BOUNDS))
def test_attitude_output_does_not_limit_cycle(tmp_path, controller):
    # 19.9 s: a 20 s flight ends on the sample where y steps (20 s), which would count as a steady error
    r, marks = fly(tmp_path, controller=controller, output="attitude", duration=19.9)
    assert r.code == EXIT_OK, r.reason
    b = ATTITUDE_20S_BOUNDS[controller]
    m = r.metrics["controllers"][controller]
    assert m["saturation_s"]["any"] == 0.0, m["saturation_s"]
    for c in ("x", "y", "z"):
        assert m[c]["rmse"] <= b["rmse_pos"], (c, m[c]["rmse"])
        assert max(m[c]["steady_abs_err"][:2]) <= b["steady_pos"], (c, m[c]["steady_abs_err"])
    for c in ("phi", "theta"):
        assert m[c]["rmse"] <= b["rmse_ang"], (c, m[c]["rmse"])
    sp = np.load(r.out / "ticks.npz")["euler_sp_rad"]
    # largest tilt setpoint: 7.5 deg (PTFSMC) / 6.0 deg (PTTSMM) measured; the limit cycle drove it past 20 deg
    assert np.nanmax(np.abs(sp[:, :2])) < np.radians(12.0)


LANDING_SCENARIO = """scenario:
  duration_s: 12.0
  reference:
    waypoints:
      - {t_s: 0.0, pos_nwu_m: [0.0, 0.0, 0.5]}
      - {t_s: 5.0, pos_nwu_m: [0.0, 0.0, 0.0]}
"""
FLY_INTO_THE_GROUND = LANDING_SCENARIO + """offboard:
  landing: {handover: controller}
"""


@pytest.mark.parametrize("controller,output", [("ptfsmc", "torque"), ("pttsmm", "attitude"), ("pid", "attitude")])
def test_final_descent_is_handed_over_to_the_vehicles_land_and_ends_on_its_landed_state(tmp_path, controller,
                                                                                       output):
    """``landing.handover: autopilot`` (the default): at the start of the final descent (5 s) the client asks the
    vehicle's LAND, stops its setpoints once it is accepted, and disarms when EXTENDED_SYS_STATE says ON_GROUND;
    no setpoint of ours flies the descent. The bundled SITL lands where it was (AUTO.LAND holds x, y)."""
    cfg = tmp_path / "land.yaml"
    cfg.write_text(LANDING_SCENARIO)
    r, marks = fly(tmp_path, controller=controller, output=output, duration=None, config_file=str(cfg))
    assert r.code == EXIT_OK, r.reason
    sitl = marks["sitl"]
    assert not sitl.autopilot.armed and sitl.vehicle.on_ground()
    log = (r.out / "flight.log").read_text()
    assert "final descent at scenario time 5.000 s: handing over to the vehicle's LAND" in log, log
    assert "land detector" not in log and "landed and disarmed" in log
    ticks = np.load(r.out / "ticks.npz")
    # the last answered samples: at most the few between the LAND command and its acknowledgement
    assert np.nanmax(ticks["t_scenario_s"]) < 5.0 + 0.1
    # held the pre-descent reference (z 0.5 m) while the command was on its way
    assert np.all(ticks["ref_pos_nwu_m"][:, 2][ticks["t_scenario_s"] >= 5.0] > 0.4)
    recs = list(read_tlog(r.out / "flight.tlog"))
    pos = [(rec.msg.x, rec.msg.y) for rec in recs if rec.msg.get_type() == "LOCAL_POSITION_NED"]
    start = pos[0]
    assert len(pos) > 1000 and max(math.hypot(x - start[0], y - start[1]) for x, y in pos[-50:]) < 0.1
    assert replay(r.out / "flight.tlog").identical


@pytest.mark.parametrize("controller,output", [("ptfsmc", "torque"), ("pid", "attitude"), ("ptfsmc", "attitude")])
def test_touchdown_under_our_setpoints_ends_the_scenario_landed_and_disarmed(tmp_path, controller, output):
    """``landing.handover: controller``: a scenario whose reference goes to the ground (z = 0 from 5 s of 12 s),
    flown into the ground by our setpoints: the land detector sees the
    vehicle landed within its hold time (1 s) of touching down, the scenario stops there (not at 12 s), no
    controller setpoint pushes the grounded vehicle afterwards, and the sequence lands and disarms it."""
    cfg = tmp_path / "land.yaml"
    cfg.write_text(FLY_INTO_THE_GROUND)
    r, marks = fly(tmp_path, controller=controller, output=output, duration=None, config_file=str(cfg))
    assert r.code == EXIT_OK, r.reason
    sitl = marks["sitl"]
    assert not sitl.autopilot.armed and sitl.vehicle.on_ground()
    log = (r.out / "flight.log").read_text()
    assert "land detector: landed at scenario time" in log and "landed and disarmed" in log
    t_land = float(log.split("land detector: landed at scenario time ")[1].split(" s")[0])
    assert 5.0 + 1.0 <= t_land <= 9.0, t_land
    assert "scenario complete" not in log
    ticks = np.load(r.out / "ticks.npz")
    t = ticks["t_scenario_s"] if "t_scenario_s" in ticks.files else None
    if t is not None:
        assert np.nanmax(t) <= t_land + 1e-6
    assert replay(r.out / "flight.tlog").identical


def test_sitl_going_silent_makes_the_client_land_and_exit_within_the_timeout(tmp_path):
    async def silence(sitl, client, marks):
        sitl.request_stop()  # the vehicle dies: its clock stops and nothing more comes out
        for ls in sitl.links:
            ls.link.close()

    r, marks = fly(tmp_path, knob=silence, at_s=1.0)
    assert r.code == EXIT_FAILSAFE and "telemetry lost" in r.reason
    reaction = marks["end_mono"] - marks["knob_mono"]
    # 0.5 s without state → failsafe (NAV_LAND), its answer awaited at most 2 s (the vehicle is gone), exit
    assert 0.5 <= reaction <= 0.5 + 2.0 + 0.5, reaction
    recs = [rec for rec in read_tlog(r.out / "flight.tlog") if rec.msg is not None]
    lands = [rec for rec in recs if rec.msg.get_type() == "COMMAND_LONG" and rec.msg.command == px4.MAV_CMD_NAV_LAND]
    assert lands, "no LAND commanded"
    assert not [rec for rec in recs if rec.msg.get_type() in SETPOINTS and rec.t_us > lands[0].t_us]


def test_sitl_forced_out_of_offboard_makes_the_client_stop_commanding(tmp_path):
    async def takeover(sitl, client, marks):
        gcs_port = sitl.links[1].link.local_address[1]
        gcs = await open_link(f"udpout:127.0.0.1:{gcs_port}", codec=Codec(255, 190))
        main, sub = px4.MAIN_POSCTL, 0
        gcs.send(mavlink2.MAVLink_command_long_message(1, 1, px4.MAV_CMD_DO_SET_MODE, 0, 1, main, sub, 0, 0, 0, 0))
        gcs.close()

    r, marks = fly(tmp_path, knob=takeover, at_s=1.0, extra_links=("udpin:127.0.0.1:0",))
    assert r.code == EXIT_LEFT_OFFBOARD and "POSCTL" in r.reason
    sitl = marks["sitl"]
    assert sitl.autopilot.mode_name == "POSCTL"
    # the client stopped at the first heartbeat showing the new mode: at most one heartbeat period (1 s of
    # vehicle time) after the switch, plus the answer to the state sample already in flight
    last = tlog_setpoints(r.out / "flight.tlog")[-1].msg
    last_t_us = last.time_usec if hasattr(last, "time_usec") else last.time_boot_ms * 1000
    assert last_t_us - marks["knob_t_us"] <= 1_000_000 + 4000, (last_t_us, marks["knob_t_us"])
    log = (r.out / "flight.log").read_text()
    assert "left OFFBOARD" in log


def test_ctrl_c_lands_the_vehicle_then_exits_130(tmp_path):
    async def interrupt(sitl, client, marks):
        client._on_signal()

    r, marks = fly(tmp_path, knob=interrupt, at_s=1.5)
    assert r.code == EXIT_INTERRUPTED and "landed" in r.reason
    sitl = marks["sitl"]
    assert not sitl.autopilot.armed and sitl.vehicle.on_ground()
    assert (r.out / "flight.tlog").stat().st_size > 0 and (r.out / "ticks.npz").exists()
    assert replay(r.out / "flight.tlog").identical


def test_dry_run_never_arms(tmp_path):
    r, marks = fly(tmp_path, dry_run=True)
    assert r.code == EXIT_OK and "dry run" in r.reason
    sitl = marks["sitl"]
    assert not sitl.autopilot.armed and sitl.autopilot.mode_name != "OFFBOARD"
    cmds = [rec.msg for rec in read_tlog(r.out / "flight.tlog") if rec.msg is not None
            and rec.msg.get_type() == "COMMAND_LONG"]
    assert cmds and all(c.command == px4.MAV_CMD_SET_MESSAGE_INTERVAL for c in cmds)
    assert not tlog_setpoints(r.out / "flight.tlog")


def _signed_flight(tmp_path, client_key, sitl_key, require_signed, config_text=None):
    from quadfo_mav.offboard.session import run_flight

    cfg = None
    if config_text:
        cfg = tmp_path / "short.yaml"
        cfg.write_text(config_text)
    plan = plan_from_options(connect=None, duration_s=1.0, config_file=None if cfg is None else str(cfg))
    marks = {}

    def hook(client, sitl):
        marks["sitl"] = sitl

    async def main():
        # the embedded SITL gets its own key (possibly none), the client its own
        return await asyncio.wait_for(run_flight(plan, tmp_path / "run", plots=False, signing_key=client_key,
                                                 require_signed=require_signed, on_client=hook,
                                                 sitl_options={"signing_key": sitl_key}), 60)

    return asyncio.run(main()), marks["sitl"]


def test_signed_flight_everything_sent_is_signed_and_accepted(tmp_path):
    key = bytes(range(32))
    r, sitl = _signed_flight(tmp_path, key, key, True)
    assert r.code == EXIT_OK, r.reason
    sig = sitl.links[0].link.codec.signing_counters()
    assert sig["goodsig"] == r.summary["link_counters"]["tx_frames"] and sig["reject"] == 0
    assert replay(r.out / "flight.tlog").identical


def test_unsigned_client_is_refused_by_a_signing_vehicle_with_a_clear_reason(tmp_path):
    # the vehicle drops every unsigned frame, so it never even learns where the client is
    r, sitl = _signed_flight(tmp_path, None, bytes(range(32)), False, "offboard: {timeouts: {heartbeat_s: 1.0}}\n")
    assert r.code != EXIT_OK and "no HEARTBEAT" in r.reason and "signing" in r.reason
    assert not sitl.autopilot.armed and sitl.links[0].link.codec.signing_counters()["reject"] > 0


def test_client_requiring_signatures_ignores_an_unsigned_vehicle(tmp_path):
    r, sitl = _signed_flight(tmp_path, bytes(range(32)), None, True, "offboard: {timeouts: {heartbeat_s: 1.0}}\n")
    assert r.code != EXIT_OK and "no HEARTBEAT" in r.reason
    assert r.summary["link_counters"].get("sig_unsigned_rejected", 0) > 0


def test_two_lockstep_flights_are_identical_up_to_the_release(tmp_path):
    """Everything the client sends between frames goes with its next answer (docs/sitl.md, lockstep ordering):
    the same flight twice gives the same vehicle messages and setpoints, byte for byte, until the clock is handed
    back for the landing."""
    a_dir, b_dir = tmp_path / "a", tmp_path / "b"
    a_dir.mkdir()
    b_dir.mkdir()
    ra, _ = fly(a_dir, duration=1.5)
    rb, _ = fly(b_dir, duration=1.5)
    assert ra.code == rb.code == EXIT_OK
    fa, fb = exchanged_until_release(ra.out), exchanged_until_release(rb.out)
    assert len(fa) > 1000 and fa == fb


def test_lockstep_against_a_separate_sitl_process_flies_the_embedded_flight(tmp_path):
    """``quadfo-sitl --lockstep`` in its own process, discovered by its HEARTBEAT beacon, and
    ``quadfo-mav --connect udpin:... --lockstep``: the clock waits for the client as in one process, so the vehicle
    states and setpoints are the embedded flight's, byte for byte, until the clock is handed back."""
    import subprocess
    import sys

    import yaml

    from quadfo_mav.testing.e2e import free_udp_port

    duration = 1.5
    embedded, _ = fly(tmp_path / "embedded", duration=duration)
    assert embedded.code == EXIT_OK, embedded.reason
    port = free_udp_port()
    plan = plan_from_options(connect=None, duration_s=duration)
    scn = tmp_path / "scenario.yaml"
    scn.write_text(yaml.safe_dump(plan.scenario.to_dict(), sort_keys=False), encoding="utf-8")
    sitl = subprocess.Popen([sys.executable, "-m", "sitl", "--lockstep", "--link", f"udpout:127.0.0.1:{port}",
                             "--scenario", str(scn), "--dist-start", "armed", "--param", "COM_DISARM_LAND=-1",
                             "--speed", "50", "-q"], stderr=subprocess.PIPE, text=True)
    try:
        client = subprocess.run([sys.executable, "-m", "quadfo_mav.cli", "fly", "--connect", f"udpin:127.0.0.1:{port}",
                                 "--lockstep", "--duration", str(duration), "--out", str(tmp_path / "separate"),
                                 "--quiet"], capture_output=True, text=True, timeout=120)
    finally:
        sitl.terminate()
        _, sitl_err = sitl.communicate(timeout=10)
    assert client.returncode == EXIT_OK, client.stderr
    assert "lockstep_periods=" in sitl_err and "lockstep_periods=0 " not in sitl_err, sitl_err
    keep = ("ATTITUDE", "LOCAL_POSITION_NED") + SETPOINTS
    a = exchanged_until_release(embedded.out, keep)
    b = exchanged_until_release(tmp_path / "separate", keep)
    assert len(a) > 3 * duration * 250 and a == b
