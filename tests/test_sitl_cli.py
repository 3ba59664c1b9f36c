"""The quadfo-sitl command line: clean errors (one line, non-zero), clean stop with a flushed tlog."""

import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from quadfo_mav.mavlink.tlog import read_tlog

CMD = [sys.executable, "-m", "sitl"]
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def sitl(*args, timeout=30):
    return subprocess.run(CMD + list(args), capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def one_line(err: str) -> str:
    lines = [l for l in err.strip().splitlines() if l.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize("args,needle,rc", [
    (["--link", "udpx:1"], "bad MAVLink URL 'udpx:1': expected udpin:HOST:PORT", 2),
    (["--link", "udpout:127.0.0.1:0"], "bad MAVLink URL", 2),
    (["--speed", "0"], "bad --speed", 2),
    (["--param", "NOPE=1"], "unknown parameter NOPE", 2),
    (["--param", "COM_OF_LOSS_T=99"], "out of range", 2),
    (["--param", "COM_OF_LOSS_T"], "expected NAME=VALUE", 2),
    (["--signing-key", "/nonexistent/key"], "does not exist", 2),
    (["--vehicle", "/nonexistent.yaml"], "no such configuration file", 2),
    (["--link", "udpout:no-such-host.invalid:14540"], "cannot resolve host", 1),
    (["--link", "/dev/does-not-exist:57600"], "cannot open /dev/does-not-exist", 1),
])
def test_bad_input_one_clear_line(args, needle, rc):
    r = sitl(*args, "--duration", "0.1")
    assert r.returncode == rc, r.stderr
    assert needle in one_line(r.stderr)


def test_key_file_permissions_refused(tmp_path):
    k = tmp_path / "key"
    k.write_bytes(os.urandom(32))
    os.chmod(k, 0o644)
    r = sitl("--signing-key", str(k), "--duration", "0.1")
    assert r.returncode == 2 and "chmod 600" in one_line(r.stderr)


def test_port_in_use():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    try:
        r = sitl("--link", f"udpin:127.0.0.1:{port}", "--duration", "0.1")
    finally:
        s.close()
    assert r.returncode == 1
    assert f"port {port} on 127.0.0.1 is already in use" in one_line(r.stderr)


def test_duration_and_summary(tmp_path):
    r = sitl("--link", "udpin:127.0.0.1:0", "--speed", "10", "--duration", "1", "-q")
    assert r.returncode == 0, r.stderr
    assert "stopped: t=1.000s" in r.stderr


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_stops_cleanly_with_tlog_flushed(tmp_path, sig):
    tlog = tmp_path / "run.tlog"
    p = subprocess.Popen(CMD + ["--link", "udpout:127.0.0.1:9", "--tlog", str(tlog)], cwd=ROOT,
                         stderr=subprocess.PIPE, text=True)
    try:
        line = p.stderr.readline()
        assert "SITL up" in line
        time.sleep(1.5)
        p.send_signal(sig)
        _, err = p.communicate(timeout=10)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, err
    assert "stopped:" in err
    recs = list(read_tlog(tlog))
    types = {r.msg.get_type() for r in recs if r.msg is not None}
    assert {"HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED"} <= types
    assert len(recs) > 500  # ~1.5 s of telemetry, all flushed


def test_python_m_sitl_help():
    r = sitl("--help")
    assert r.returncode == 0 and "--lockstep" in r.stdout and "docs/sitl.md" in r.stdout
