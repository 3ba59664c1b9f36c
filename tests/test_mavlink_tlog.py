"""tlog writer/reader, and that pymavlink's own tools read our files."""

import os
import subprocess
import sys

import pytest

from quadfo_mav.mavlink.codec import Codec
from quadfo_mav.mavlink.tlog import TlogWriter, read_tlog


def _write(path, n=20, signed=False):
    c = Codec(1, 1)
    if signed:
        c.setup_signing(bytes(range(32)))
    frames = []
    with TlogWriter(path, clock=iter(1.7e9 + i * 0.01 for i in range(10**6)).__next__) as w:
        for i in range(n):
            f = c.encode(c.mav.attitude_encode(i, 0.1, 0.2, 0.3, 0, 0, 0))
            w.write(f)
            frames.append(f)
        w.write(c.encode(c.mav.heartbeat_encode(2, 12, 1, 0x60000, 3)), t_s=1.8e9)
    return frames


def test_round_trip(tmp_path):
    p = tmp_path / "a.tlog"
    frames = _write(p)
    recs = list(read_tlog(p))
    assert [r.frame for r in recs[:-1]] == frames
    assert abs(recs[0].t_us - 1.7e15) <= 20_000 and abs(recs[1].t_us - recs[0].t_us - 10_000) <= 1
    assert recs[-1].t_us == int(1.8e9 * 1e6) and recs[-1].msg.get_type() == "HEARTBEAT"
    assert recs[3].msg.time_boot_ms == 3
    # 8-byte big-endian timestamp prefix
    raw = p.read_bytes()
    assert int.from_bytes(raw[:8], "big") == recs[0].t_us and raw[8] == 0xFD


def test_truncated_tail_is_skipped(tmp_path):
    p = tmp_path / "b.tlog"
    _write(p, 5)
    data = p.read_bytes()
    p.write_bytes(data[:-5])
    assert len(list(read_tlog(p))) == 5


def test_close_idempotent_and_write_after_close_ignored(tmp_path):
    w = TlogWriter(tmp_path / "c.tlog")
    w.close()
    w.close()
    w.write(b"\xfd")


def test_pymavlink_mavutil_reads_our_tlog(tmp_path):
    p = tmp_path / "d.tlog"
    _write(p, 10, signed=True)
    code = (
        "import os,sys\n"
        "os.environ['MAVLINK20']='1'\n"
        "from pymavlink import mavutil\n"
        "m=mavutil.mavlink_connection(sys.argv[1])\n"
        "n=0;bad=0\n"
        "while True:\n"
        "    msg=m.recv_match()\n"
        "    if msg is None: break\n"
        "    if msg.get_type()=='BAD_DATA': bad+=1\n"
        "    elif msg.get_type()=='ATTITUDE': n+=1\n"
        "print(n,bad)\n"
    )
    out = subprocess.run([sys.executable, "-c", code, str(p)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["10", "0"]


def test_mavlogdump_reads_our_tlog(tmp_path):
    tool = None
    import pymavlink

    cand = os.path.join(os.path.dirname(pymavlink.__file__), "tools", "mavlogdump.py")
    if os.path.exists(cand):
        tool = cand
    if tool is None:
        pytest.skip("mavlogdump.py not found")
    p = tmp_path / "e.tlog"
    _write(p, 7)
    out = subprocess.run([sys.executable, tool, "--show-source", str(p)], capture_output=True, text=True, timeout=60,
                         env={**os.environ, "MAVLINK20": "1"})
    assert out.returncode == 0, out.stderr
    lines = [l for l in out.stdout.splitlines() if l.strip()]
    assert sum("ATTITUDE" in l for l in lines) == 7
    assert not any("BAD_DATA" in l for l in lines)
    assert any("HEARTBEAT" in l for l in lines)
