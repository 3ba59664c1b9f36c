"""The asyncio shell over real UDP against a small fake vehicle (tests/offboard_fake_vehicle.py).

Client-level behaviour that needs precise control of the vehicle side: the whole sequence, replay, telemetry
loss, a pilot takeover, Ctrl-C, --dry-run. The same behaviours against the bundled SITL are in
tests/test_offboard_sitl.py.
"""
import asyncio
import time

import numpy as np

from offboard_fake_vehicle import FakeVehicle
from quadfo_mav.mavlink import px4
from quadfo_mav.mavlink.tlog import read_tlog
from quadfo_mav.offboard.flight import plan_from_options
from quadfo_mav.offboard.replay import replay, replay_command
from quadfo_mav.offboard.session import run_flight
from quadfo_mav.offboard.state_machine import EXIT_FAILSAFE, EXIT_INTERRUPTED, EXIT_LEFT_OFFBOARD, EXIT_OK

SETPOINTS = ("SET_ATTITUDE_TARGET", "SET_ACTUATOR_CONTROL_TARGET")


def fly(tmp_path, duration=2.0, knob=None, at_s=None, dry_run=False, **plan_kw):
    """Fly against a fresh fake vehicle; ``knob(vehicle, client)`` runs ``at_s`` s after the scenario starts."""
    async def main():
        v = FakeVehicle()
        url = await v.start()
        plan = plan_from_options(connect=url, duration_s=duration, rate_hz=100, dry_run=dry_run, **plan_kw)
        marks = {}

        def on_client(client, _sitl):
            if knob is None:
                return

            async def watch():
                while client.pilot.seq.fly_t0_s is None or client.pilot.seq.fly_t0_s + at_s > v.t_ms / 1000:
                    await asyncio.sleep(0.001)
                marks["knob"] = time.monotonic()
                knob(v, client)

            marks["task"] = asyncio.create_task(watch())

        try:
            r = await asyncio.wait_for(run_flight(plan, tmp_path / "run", url=url, plots=False, on_client=on_client),
                                       30)
        finally:
            v.close()
            if "task" in marks:
                marks["task"].cancel()
        marks["end"] = time.monotonic()
        return r, v, marks

    return asyncio.run(main())


def sent_after(tlog, t_unix_s):
    return [rec for rec in read_tlog(tlog) if rec.msg is not None and rec.msg.get_type() in SETPOINTS
            and rec.t_us / 1e6 > t_unix_s]


def test_full_sequence_replays_bit_for_bit_and_a_changed_gain_shows(tmp_path):
    r, v, _ = fly(tmp_path)
    assert r.code == EXIT_OK, r.reason
    out = r.out
    for f in ("flight.tlog", "ticks.npz", "metrics.json", "config.yaml", "report.md", "flight.log", "summary.json",
              "timeseries-ptfsmc.npz"):
        assert (out / f).exists(), f
    assert not v.armed
    rep = replay(out / "flight.tlog")
    assert rep.identical and rep.recorded == rep.replayed > 300 and rep.exit_code == EXIT_OK
    code, line = replay_command(str(out / "flight.tlog"))
    assert code == 0 and line.startswith("identical")
    rep = replay(out / "flight.tlog", overrides={"ptfsmc": {"position": {"gamma": 5.5}}})
    assert not rep.identical and rep.difference.field in ("thrust", "q[0]", "q[1]", "q[2]", "q[3]")
    ticks = np.load(out / "ticks.npz")
    assert np.all(np.diff(ticks["t_vehicle_s"]) > 0)  # controller time never goes backwards


def test_telemetry_loss_lands_and_exits_within_the_timeouts(tmp_path):
    r, v, marks = fly(tmp_path, duration=5.0, knob=lambda veh, c: veh.mute(), at_s=1.0)
    assert r.code == EXIT_FAILSAFE and "telemetry lost" in r.reason
    log = (r.out / "flight.log").read_text()
    assert "failsafe: land" in log
    reaction = marks["end"] - marks["knob"]
    # stale after 0.5 s, then NAV_LAND retried for 2 s without an answer (the vehicle is mute), then exit
    assert 0.5 <= reaction < 3.5, reaction
    lands = [rec for rec in read_tlog(r.out / "flight.tlog") if rec.msg is not None
             and rec.msg.get_type() == "COMMAND_LONG" and rec.msg.command == px4.MAV_CMD_NAV_LAND]
    assert len(lands) == 4
    first_land = lands[0].t_us / 1e6
    assert not sent_after(r.out / "flight.tlog", first_land)  # no setpoint after the failsafe


def test_pilot_takeover_stops_setpoints_at_once(tmp_path):
    marks = {}

    def takeover(veh, client):
        marks["unix"] = time.time()
        veh.force_mode(px4.custom_mode(px4.MAIN_POSCTL))

    r, v, _ = fly(tmp_path, duration=5.0, knob=takeover, at_s=1.0)
    assert r.code == EXIT_LEFT_OFFBOARD and "POSCTL" in r.reason
    # at most the setpoints already in flight when the heartbeat arrived (answers to states sent before it)
    assert len(sent_after(r.out / "flight.tlog", marks["unix"] + 0.005)) == 0
    assert not [c for c in v.commands[-3:] if c == px4.MAV_CMD_NAV_LAND]


def test_ctrl_c_lands_then_exits_130_and_replays(tmp_path):
    r, v, _ = fly(tmp_path, duration=5.0, knob=lambda veh, c: c._on_signal(), at_s=1.0)
    assert r.code == EXIT_INTERRUPTED and "landed" in r.reason
    assert not v.armed and v.pos[2] == 0.0
    rep = replay(r.out / "flight.tlog")
    assert rep.identical, rep.difference


def test_dry_run_never_arms(tmp_path):
    r, v, _ = fly(tmp_path, dry_run=True)
    assert r.code == EXIT_OK and "dry run" in r.reason
    assert px4.MAV_CMD_COMPONENT_ARM_DISARM not in v.commands and px4.MAV_CMD_DO_SET_MODE not in v.commands
    assert not v.armed and v.setpoints == 0
