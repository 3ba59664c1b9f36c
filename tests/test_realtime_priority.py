"""The opt-in real-time scheduling of the client (quadfo_mav/offboard/priority.py, control.realtime_priority)."""
import os
import subprocess
import sys

import pytest

from quadfo_mav.cli import main
from quadfo_mav.config import ConfigError
from quadfo_mav.offboard import priority
from quadfo_mav.offboard.priority import realtime
from quadfo_mav.offboard.settings import load_offboard

linux_only = pytest.mark.skipif(not hasattr(os, "SCHED_FIFO"), reason="SCHED_FIFO is Linux only")


def _policy() -> tuple[int, int]:
    return os.sched_getscheduler(0) & ~os.SCHED_RESET_ON_FORK, os.sched_getparam(0).sched_priority


def _refuse(monkeypatch):
    def denied(*_a):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(priority.os, "sched_setscheduler", denied)


def test_default_is_off_and_zero_leaves_the_scheduler_alone():
    assert load_offboard()["control"]["realtime_priority"] == 0
    before = _policy() if hasattr(os, "sched_getscheduler") else None
    with realtime(0):
        if before is not None:
            assert _policy() == before


@linux_only
def test_fifo_inside_the_block_normal_for_children_and_restored_after():
    before = _policy()
    try:
        with realtime(10):
            assert _policy() == (os.SCHED_FIFO, 10)
            child = subprocess.run([sys.executable, "-c", "import os; print(os.sched_getscheduler(0))"],
                                   capture_output=True, text=True, check=True)
            assert int(child.stdout) == os.SCHED_OTHER  # a SITL started from a real-time client is not real-time
    except ConfigError as e:  # not permitted on this machine: the refusal is tested below
        pytest.skip(str(e))
    assert _policy() == before


@linux_only
def test_refused_with_the_key_and_the_reason(monkeypatch):
    _refuse(monkeypatch)
    with pytest.raises(ConfigError) as e:
        with realtime(10):
            pytest.fail("the block must not run without the policy")
    msg = str(e.value)
    assert "control.realtime_priority" in msg and "= 10" in msg and "CAP_SYS_NICE" in msg
    assert "Operation not permitted" in msg and "\n" not in msg


def test_out_of_range_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match=r"control\.realtime_priority.*100"):
        load_offboard(overrides={"control": {"realtime_priority": 100}})


@linux_only
def test_fly_refuses_to_start_and_writes_nothing(monkeypatch, tmp_path, capsys):
    _refuse(monkeypatch)
    cfg = tmp_path / "rt.yaml"
    cfg.write_text("offboard: {control: {realtime_priority: 20}}\n")
    out = tmp_path / "run"
    assert main(["--config", str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "control.realtime_priority" in err and "= 20" in err
    assert not out.exists()
