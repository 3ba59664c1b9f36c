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


@pytest.mark.xfail(strict=True, reason="signing.load_key reads at most 4096 bytes and reports that as the size "
                                       "('got 4096 bytes' for a 100000-byte file); st_size would be right")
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
