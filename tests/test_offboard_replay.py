"""Replay of a flight recorded in tests/data/offboard_flight (PTFSMC, torque output, bundled SITL, lockstep).

The recording was made by tests/data/make_offboard_flight.py. If the controller or its configuration changes
on purpose, the first test fails with the first differing setpoint: re-record then (see that script).
"""
from pathlib import Path


from quadfo_mav.cli import main as cli_main
from quadfo_mav.offboard.replay import replay

DATA = Path(__file__).resolve().parent / "data" / "offboard_flight"
TLOG = DATA / "flight.tlog"


def test_recorded_flight_replays_bit_for_bit():
    r = replay(TLOG)
    assert r.recorded > 500
    assert r.identical, (f"{r.difference}: the controller or its configuration changed since the recording; "
                         "if that is intended, re-record with `python tests/data/make_offboard_flight.py`")
    assert r.exit_code == 0


def test_a_changed_gain_makes_replay_report_the_first_difference():
    r = replay(TLOG, overrides={"ptfsmc": {"attitude": {"gamma": 11.0}}})
    assert not r.identical
    d = r.difference
    assert d.field.startswith("controls[") and d.recorded != d.replayed
    assert 0 < d.index < r.recorded and d.t_vehicle_s is not None


def test_replay_command_line(capsys, tmp_path):
    assert cli_main(["replay", str(TLOG)]) == 0
    assert capsys.readouterr().out.startswith("identical")
    cfg = tmp_path / "change.yaml"
    cfg.write_text("ptfsmc: {position: {gamma: 4.0}}\n")
    assert cli_main(["replay", str(TLOG), "--config", str(cfg)]) == 1
    out = capsys.readouterr().out
    assert out.startswith("different: setpoint #") and "recorded" in out and "replayed" in out
    assert cli_main(["replay", str(tmp_path / "nope.tlog")]) == 2
