"""MAVLink 2 signing: key files, the codec against pymavlink's own signing, and both ends over UDP.

Key files (``quadfo_mav.mavlink.signing.load_key``): generated contents and modes — a key comes back iff the
file holds 32 raw bytes or 64 hex characters and is not accessible by group/others; anything else is a
SigningKeyError with one line naming the file. The command-line side (``--signing-key`` on both programs)
and the SITL's refusal of unsigned / badly signed / replayed setpoints are further down, skipped until the
programs exist.
"""
from __future__ import annotations

import os
import stat
import string

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from quadfo_mav.mavlink.codec import Codec, mavlink2, signing_timestamp_now
from quadfo_mav.mavlink.signing import SigningKeyError, allow_unsigned_ids, load_key

KEY = bytes.fromhex("6b1d" * 16)
PROPS = settings(max_examples=150, deadline=None, database=None,
                 suppress_health_check=[HealthCheck.function_scoped_fixture])
HEX = set(string.hexdigits.encode())


def keyfile(tmp_path, data: bytes, mode: int = 0o600, name: str = "key"):
    p = tmp_path / name
    if p.exists():
        os.chmod(p, 0o600)
    p.write_bytes(data)
    os.chmod(p, mode)
    return p


def expected_key(data: bytes):
    if len(data) == 32:
        return data
    t = data.strip()
    if len(t) == 64 and all(c in HEX for c in t):
        return bytes.fromhex(t.decode())
    return None


# ============================================================================================ key files
@PROPS
@given(data=st.one_of(
    st.binary(max_size=130),
    st.binary(min_size=32, max_size=32),
    st.binary(min_size=32, max_size=32).map(lambda k: k.hex().encode()),
    st.tuples(st.binary(min_size=32, max_size=32), st.sampled_from([b"\n", b"\r\n", b"  ", b"\t\n", b""]),
              st.booleans()).map(lambda t: (t[0].hex().upper() if t[2] else t[0].hex()).encode() + t[1]),
    st.binary(min_size=31, max_size=33).map(lambda k: k.hex().encode()),  # 62 or 66 hex characters
))
def test_key_contents(tmp_path, data):
    p = keyfile(tmp_path, data)
    want = expected_key(data)
    if want is None:
        with pytest.raises(SigningKeyError) as e:
            load_key(p)
        msg = str(e.value)
        assert "\n" not in msg and str(p) in msg and "32 raw bytes or 64 hex" in msg
    else:
        assert load_key(p) == want and len(want) == 32


@PROPS
@given(mode=st.integers(0, 0o777))
def test_key_permissions(tmp_path, mode):
    p = keyfile(tmp_path, KEY, mode | 0o400)  # readable by its owner, whatever else
    m = stat.S_IMODE(os.stat(p).st_mode)
    if m & 0o077:
        with pytest.raises(SigningKeyError) as e:
            load_key(p)
        msg = str(e.value)
        assert "\n" not in msg and str(p) in msg and "chmod 600" in msg and f"{m:04o}" in msg
    else:
        assert load_key(p) == KEY


def test_key_symlink_follows_target_permissions(tmp_path):
    target = keyfile(tmp_path, KEY, 0o600, "real")
    link = tmp_path / "link"
    link.symlink_to(target)
    assert load_key(link) == KEY
    os.chmod(target, 0o644)
    with pytest.raises(SigningKeyError, match="chmod 600"):
        load_key(link)


def test_key_special_files_refused(tmp_path):
    with pytest.raises(SigningKeyError, match="not a regular file"):
        load_key("/dev/null")
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo, 0o600)
    with pytest.raises(SigningKeyError, match="not a regular file"):
        load_key(fifo)  # must not block reading a pipe


def test_big_file_size_reported_truthfully(tmp_path):
    p = keyfile(tmp_path, b"0" * 100_000)
    with pytest.raises(SigningKeyError) as e:
        load_key(p)
    assert "32 raw bytes or 64 hex" in str(e.value) and "100000" in str(e.value)


# ============================================================================================ pymavlink interop
def _pymav(key, sign=True, ts=None, allow=None):
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=191)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = sign
    mav.signing.link_id = 3
    mav.signing.timestamp = ts or signing_timestamp_now()
    mav.signing.allow_unsigned_callback = allow
    return mav


def test_our_signed_frames_verify_in_pymavlink_and_back():
    ts = signing_timestamp_now()
    ours = Codec(1, 1)
    ours.setup_signing(KEY, sign_outgoing=True, initial_timestamp=ts)
    theirs = _pymav(KEY, ts=ts)
    # ours -> pymavlink's own signature check
    frame = ours.encode(ours.mav.heartbeat_encode(2, 12, 0x81, 0x00060000, 4))
    rx = _pymav(KEY, ts=ts)
    msgs = rx.parse_buffer(frame)
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"] and rx.signing.goodsig_count == 1
    # pymavlink -> ours
    m = mavlink2.MAVLink_set_attitude_target_message(123, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.5)
    buf = m.pack(theirs)
    out = ours.decode(buf)
    assert len(out) == 1 and out[0].time_boot_ms == 123 and ours.counters["goodsig"] == 1
    assert ours.decode(buf) == [] and ours.counters["sig_replayed"] == 1
    # the other key -> refused by both
    wrong = _pymav(bytes(32), ts=ts + 10)
    buf2 = m.pack(wrong)
    assert ours.decode(buf2) == [] and ours.counters["sig_bad"] == 1
    with pytest.raises(mavlink2.MAVError, match="Invalid signature"):  # pymavlink raises; our codec never does
        rx.parse_buffer(buf2)
    assert rx.signing.badsig_count == 1


def test_replay_of_an_old_stream_and_unsigned_callback():
    now = signing_timestamp_now()
    rx = Codec(1, 1)
    rx.setup_signing(KEY, sign_outgoing=True, initial_timestamp=now, allow_unsigned_callback=allow_unsigned_ids(
        mavlink2.MAVLINK_MSG_ID_RADIO_STATUS))
    # a recording made 2 minutes ago, replayed now: new stream, far behind our clock
    old = Codec(1, 191)
    old.setup_signing(KEY, sign_outgoing=True, initial_timestamp=now - 120 * 100_000, link_id=9)
    old_frame = old.encode(old.mav.set_attitude_target_encode(1, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.9))
    assert rx.decode(old_frame) == [] and rx.counters["sig_replayed"] == 1
    plain = Codec(1, 191)
    assert len(rx.decode(plain.encode(plain.mav.radio_status_encode(1, 2, 3, 4, 5, 6, 7)))) == 1
    assert rx.decode(plain.encode(plain.mav.heartbeat_encode(18, 8, 0, 0, 4))) == []
    sc = rx.signing_counters()
    assert sc == {"goodsig": 0, "badsig": 0, "unsigned": 1, "reject": 2}


# ============================================================================================ the SITL, signing required
def _sitl(key):
    pytest.importorskip("sitl.server")
    from quadfo_mav.testing.harness import SitlHarness

    return SitlHarness(signing_key=key)


def _run(coro):
    import asyncio

    return asyncio.run(asyncio.wait_for(coro, 60))


def test_sitl_accepts_signed_and_ignores_unsigned_bad_and_replayed_setpoints():
    async def go():
        h = await _sitl(KEY).start()
        try:
            h.take_off_in_offboard()  # all of it signed by the companion's codec
            sc, lc = h.sitl.counters, h.link.counters
            ok0 = sc["setpoint_ok"]
            assert ok0 > 300 and lc["goodsig"] > 300 and h.sitl.autopilot.mode_name == "OFFBOARD"
            assert h.sitl.autopilot.armed
            sp_before = h.sitl.autopilot.sp

            def cmd_sp(thrust):  # a setpoint the vehicle must NOT take
                return h.setpoint(thrust, q=(0.9238795, 0.3826834, 0.0, 0.0))

            # 1. unsigned
            plain = Codec(1, 191)
            for _ in range(5):
                h.push(plain.encode(cmd_sp(0.9)), steps=4)
            assert lc["sig_unsigned_rejected"] == 5
            # 2. signed with another key
            other = Codec(1, 191)
            other.setup_signing(bytes(32), sign_outgoing=True)
            for _ in range(5):
                h.push(other.encode(cmd_sp(0.9)), steps=4)
            assert lc["sig_bad"] == 5
            # 3. replayed: a frame we captured, sent again; and an old timestamp on a fresh frame
            good = h.companion.encode(h.setpoint(0.6))
            h.push(good, steps=4)
            for _ in range(3):
                h.push(good, steps=4)
            assert lc["sig_replayed"] == 3
            stale = Codec(1, 191)
            stale.setup_signing(KEY, sign_outgoing=True, initial_timestamp=h.companion.mav.signing.timestamp - 1000)
            h.push(stale.encode(cmd_sp(0.9)), steps=4)
            assert lc["sig_replayed"] == 4
            # none of them was applied: every accepted setpoint is ours
            assert sc["setpoint_ok"] == ok0 + 1
            sp = h.sitl.autopilot.sp
            assert abs(sp.euler_nwu[0]) < 1e-6 and sp is not sp_before
            # the counts are reported: in the exit summary, and over MAVLink (STATUSTEXT)
            summary = h.sitl.summary()
            for k in ("sig_unsigned_rejected=5", "sig_bad=5", "sig_replayed=4"):
                assert k in summary, summary
            assert "signing:" in summary and "goodsig=" in summary
            for _ in range(300):  # > status_interval_s of simulated time
                h.send(h.setpoint(0.6), steps=4)
            said = " ".join(t for _t, _s, t in h.sitl.statustexts)
            return said
        finally:
            await h.close()

    said = _run(go())
    assert "rx drops" in said


def test_sitl_reports_every_signing_rejection_kind_over_mavlink():
    async def go():
        h = await _sitl(KEY).start()
        wire = []  # the STATUSTEXT text fields actually sent
        broadcast = h.sitl.broadcast

        def record(msg):
            if msg.get_type() == "STATUSTEXT":
                wire.append(msg.text if isinstance(msg.text, bytes) else msg.text.encode())
            broadcast(msg)

        h.sitl.broadcast = record
        try:
            h.take_off_in_offboard()
            plain, other = Codec(1, 191), Codec(1, 191)
            other.setup_signing(bytes(32), sign_outgoing=True)
            good = h.companion.encode(h.setpoint(0.6))
            h.push(good, steps=1)
            h.push(b"\x00garbage", steps=1)
            h.push(good[:-3], steps=1)
            for f in (plain.encode(h.setpoint(0.6)), other.encode(h.setpoint(0.6)), good):
                h.push(f, steps=1)
            for _ in range(300):
                h.send(h.setpoint(0.6), steps=4)
            return " ".join(t for _t, _s, t in h.sitl.statustexts), wire
        finally:
            await h.close()

    said, wire = _run(go())
    assert all(len(t) <= 50 for t in wire)
    sent = " ".join(t.decode() for t in wire if t.startswith(b"rx drops"))
    for k in ("sig_unsigned_rejected", "sig_bad", "sig_replayed"):
        assert k in said, said
        assert f" {k}=" in sent, sent  # whole k=v items, each in one STATUSTEXT


def test_sitl_unsigned_stream_only_is_an_offboard_loss():
    """With signing required, a vehicle hearing only unsigned setpoints behaves as if it heard none."""
    async def go():
        h = await _sitl(KEY).start()
        try:
            h.take_off_in_offboard()
            plain = Codec(1, 191)
            loss_t = h.sitl.params["COM_OF_LOSS_T"]
            last_good = h.sitl.autopilot.last_live_us
            for _ in range(int((loss_t + 0.5) * 250)):
                h.push(plain.encode(h.setpoint(0.9)), steps=4)
            ap = h.sitl.autopilot
            assert ap.last_live_us == last_good  # no unsigned setpoint counted as live
            return ap.failsafe, ap.mode_name, (ap.failsafe_t_us - last_good) / 1e6, loss_t
        finally:
            await h.close()

    failsafe, mode, after_s, loss_t = _run(go())
    assert failsafe == "offboard_loss" and mode != "OFFBOARD"
    assert loss_t <= after_s <= loss_t + 0.01  # the 1 kHz physics step
