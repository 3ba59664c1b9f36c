"""Codec: round trips, every drop kind counted, never raises, signing."""

import struct

import pytest
from hypothesis import given, settings, strategies as st

from quadfo_mav.mavlink.codec import Codec, Counts, mavlink2, signing_timestamp_now

KEY = bytes(range(32))


def hb(c: Codec):
    return c.mav.heartbeat_encode(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4, 1, 0x00060000, 3)


def att(c: Codec, t=1234):
    return c.mav.attitude_encode(t, 0.1, -0.2, 0.3, 0.01, 0.02, 0.03)


def test_round_trip_ids_and_seq():
    tx, rx = Codec(1, 1), Codec(255, 190)
    frames = [tx.encode(hb(tx)), tx.encode(att(tx))]
    assert frames[0][0] == 0xFD
    msgs = rx.decode(b"".join(frames))
    assert [m.get_type() for m in msgs] == ["HEARTBEAT", "ATTITUDE"]
    assert all(m.get_srcSystem() == 1 and m.get_srcComponent() == 1 for m in msgs)
    assert [m.get_seq() for m in msgs] == [0, 1]
    assert msgs[1].time_boot_ms == 1234 and msgs[1].roll == pytest.approx(0.1)
    assert rx.counters["rx_frames"] == 2 and tx.counters["tx_frames"] == 2


def test_counts_is_a_counter_with_dict_item_assignment():
    """The codec's counters: a Counter (missing kinds read 0, Counter equality and arithmetic), whose item
    assignment is dict's own C slot, not a Python-level dispatch (the point of the class)."""
    from collections import Counter

    c = Counts()
    c["rx_frames"] += 2
    assert c["garbage"] == 0 and "garbage" not in c and c == Counter(rx_frames=2, garbage=0)
    assert isinstance(Codec(1, 1).counters, Counts) and (c + Counter(rx_frames=1))["rx_frames"] == 3
    assert Counts.__setitem__ is dict.__setitem__ and Counts.__delitem__ is dict.__delitem__
    with pytest.raises(KeyError):
        del c["garbage"]


def test_drop_kinds_counted():
    tx, rx = Codec(1, 1), Codec(255, 190)
    good = tx.encode(att(tx))
    bad_crc = bytearray(good)
    bad_crc[12] ^= 0xFF
    assert rx.decode(bytes(bad_crc)) == []
    assert rx.counters["bad_crc"] == 1
    assert rx.decode(good[:-3]) == []
    assert rx.counters["truncated"] == 1
    assert rx.decode(b"\x00\x01garbage") == []
    assert rx.counters["garbage"] == 1 and rx.counters["garbage_bytes"] == 9
    unk = bytearray(good)
    unk[7:10] = (0xEE, 0xEE, 0x0E)  # msgid 0x0EEEEE unknown
    assert rx.decode(bytes(unk)) == []
    assert rx.counters["unknown_id"] == 1
    flags = bytearray(good)
    flags[2] = 0x02
    assert rx.decode(bytes(flags)) == []
    assert rx.counters["bad_incompat_flags"] == 1
    v1 = att(tx).pack(tx.mav, force_mavlink1=True)
    assert v1[0] == 0xFE
    assert rx.decode(v1) == []
    assert rx.counters["mavlink1"] == 1
    # a good frame after garbage in the same datagram is still found
    msgs = rx.decode(b"\x55\x55" + bytes(bad_crc) + good)
    assert [m.get_type() for m in msgs] == ["ATTITUDE"]


def test_mavlink1_accepted_when_asked():
    tx, rx = Codec(1, 1), Codec(255, 190, accept_mavlink1=True)
    v1 = att(tx).pack(tx.mav, force_mavlink1=True)
    (m,) = rx.decode(v1)
    assert m.get_type() == "ATTITUDE"


def test_stream_feed_reassembles_byte_by_byte():
    tx, rx = Codec(1, 1), Codec(255, 190)
    data = b"".join(tx.encode(att(tx, t)) for t in range(5))
    got = []
    for i in range(len(data)):
        got += rx.feed(data[i : i + 1])
    assert [m.time_boot_ms for m in got] == list(range(5))
    assert rx.counters["truncated"] == 0


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=600))
def test_decode_never_raises_on_random_bytes(data):
    rx = Codec(255, 190)
    rx.decode(data)
    rx.feed(data)


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 39), st.integers(0, 7), st.integers(1, 39))
def test_bitflip_or_cut_frames_are_dropped_and_counted(pos, bit, cut):
    tx, rx = Codec(1, 1), Codec(255, 190)
    good = bytearray(tx.encode(att(tx)))
    flipped = bytearray(good)
    flipped[pos % len(good)] ^= 1 << bit
    msgs = rx.decode(bytes(flipped)) + rx.decode(bytes(good[:cut]))
    dropped = sum(rx.counters[k] for k in ("bad_crc", "truncated", "garbage", "unknown_id", "bad_incompat_flags", "mavlink1"))
    # a bit flip in a MAVLink frame can never survive the CRC undetected
    assert all(m.get_type() == "ATTITUDE" and m.get_payload() == good[10:-2] for m in msgs) or not msgs
    assert len(msgs) + dropped >= 2


def _signed_pair(**kw):
    tx, rx = Codec(1, 1), Codec(255, 190)
    tx.setup_signing(KEY, sign_outgoing=True, **kw)
    rx.setup_signing(KEY, sign_outgoing=False)
    return tx, rx


def test_signing_good_bad_replay_unsigned():
    tx, rx = _signed_pair()
    f1 = tx.encode(att(tx))
    assert f1[2] & 1 and len(f1) == 10 + f1[1] + 2 + 13
    (m,) = rx.decode(f1)
    assert m.get_signed()
    # replay of the same frame: old timestamp
    assert rx.decode(f1) == []
    assert rx.counters["sig_replayed"] == 1
    # bad signature (wrong key)
    evil = Codec(1, 1)
    evil.setup_signing(bytes(32), sign_outgoing=True)
    assert rx.decode(evil.encode(att(evil))) == []
    assert rx.counters["sig_bad"] == 1
    # unsigned when signing is required
    plain = Codec(1, 1)
    assert rx.decode(plain.encode(att(plain))) == []
    assert rx.counters["sig_unsigned_rejected"] == 1
    # the real sender is still accepted afterwards
    assert len(rx.decode(tx.encode(att(tx)))) == 1
    assert rx.signing_counters() == {"goodsig": 2, "badsig": 1, "unsigned": 0, "reject": 3}


def test_forged_future_timestamp_does_not_lock_out_sender():
    tx, rx = _signed_pair()
    good = bytearray(tx.encode(att(tx)))
    forged = bytearray(good)
    struct.pack_into("<IH", forged, len(forged) - 12, 0xFFFFFFFF, 0xFFFF)  # far future, signature now wrong
    assert rx.decode(bytes(forged)) == []
    assert rx.counters["sig_bad"] == 1
    assert len(rx.decode(bytes(good))) == 1


def test_unsigned_callback_allows_listed_ids():
    from quadfo_mav.mavlink.signing import allow_unsigned_ids

    rx = Codec(255, 190)
    rx.setup_signing(KEY, sign_outgoing=False, allow_unsigned_callback=allow_unsigned_ids(mavlink2.MAVLINK_MSG_ID_HEARTBEAT))
    plain = Codec(1, 1)
    assert len(rx.decode(plain.encode(hb(plain)))) == 1
    assert rx.decode(plain.encode(att(plain))) == []
    assert rx.signing_counters()["unsigned"] == 1 and rx.signing_counters()["reject"] == 1


def test_old_new_stream_rejected_and_fixed_timestamp_reproducible():
    rx = Codec(255, 190)
    rx.setup_signing(KEY, sign_outgoing=False)
    old = Codec(1, 1)
    old.setup_signing(KEY, initial_timestamp=signing_timestamp_now() - 100 * 100_000)
    assert rx.decode(old.encode(att(old))) == []
    assert rx.counters["sig_replayed"] == 1
    a, b = Codec(1, 1), Codec(1, 1)
    a.setup_signing(KEY, initial_timestamp=42)
    b.setup_signing(KEY, initial_timestamp=42)
    assert a.encode(att(a)) == b.encode(att(b))


def test_bad_key_and_ids():
    with pytest.raises(ValueError):
        Codec(1, 1).setup_signing(b"short")
    with pytest.raises(ValueError):
        Codec(256, 1)


def test_actuator_scaling_round_trip_and_hover_model():
    from quadfo_mav.config import load_vehicle
    from quadfo_mav.mavlink.actuator_scaling import (actuator_to_wrench, default_hover_thrust,
                                                     normalized_from_thrust, thrust_from_normalized,
                                                     wrench_to_actuator)

    p = load_vehicle()
    t, tq = actuator_to_wrench(p, (0.5, -0.25, 1.0, 0.5))
    assert t == pytest.approx(0.5 * p.thrust_max_n)
    # FRD pitch/yaw -> FLU sign flips
    assert tq == pytest.approx((0.5 * p.torque_max_flu_nm[0], 0.25 * p.torque_max_flu_nm[1], -p.torque_max_flu_nm[2]))
    assert wrench_to_actuator(p, t, tq) == pytest.approx((0.5, -0.25, 1.0, 0.5))
    assert actuator_to_wrench(p, (9, -9, 9, 9))[0] == pytest.approx(p.thrust_max_n)  # clamped
    h = default_hover_thrust(p)
    assert h == pytest.approx(0.5)
    assert thrust_from_normalized(p, h, h) == pytest.approx(p.weight_n)
    assert normalized_from_thrust(p, p.weight_n, 0.4) == pytest.approx(0.4)
    assert thrust_from_normalized(p, 1.0, 0.3) == pytest.approx(p.thrust_max_n)  # clamped to what rotors give


def test_udp_batching_packs_frames_in_one_datagram():
    import asyncio

    from quadfo_mav.mavlink.link import open_link

    async def main():
        srv = await open_link("udpin:127.0.0.1:0", source_system=255, source_component=190)
        cli = await open_link(f"udpout:127.0.0.1:{srv.local_address[1]}", source_system=1, source_component=1)
        cli.batching = True
        for t in range(50):
            cli.send(att(cli.codec, t))
        cli.flush()
        got = [(await srv.recv(timeout=2)).msg.time_boot_ms for _ in range(50)]
        assert got == list(range(50))
        assert 2 <= cli.counters["tx_datagrams"] <= 3 and srv.counters["rx_datagrams"] == cli.counters["tx_datagrams"]
        srv.close()
        cli.close()

    asyncio.run(main())


def _sample_messages(mav):
    import math as _m
    return [
        mav.heartbeat_encode(2, 12, 29, 0x03040000, 3),
        mav.attitude_encode(1234, 0.1, -0.2, 0.3, 0.0, 0.0, 0.0),
        mav.attitude_quaternion_encode(5, 1, 0, 0, 0, 0.1, 0.2, 0.3, [0, 0, 0, 0]),
        mav.local_position_ned_encode(0, 0, 0, 0, 0, 0, 0),
        mav.statustext_encode(2, b"Failsafe: offboard lost", 0, 0),
        mav.param_value_encode(b"COM_OF_LOSS_T", 1.0, 9, 63, 5),
        mav.command_long_encode(1, 1, 511, 0, 30, 4000, 0, 0, 0, 0, 0),
        mav.command_ack_encode(400, 0, 0, 0, 255, 190),
        mav.set_attitude_target_encode(4, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.5),
        mav.set_actuator_control_target_encode(4000, 0, 1, 1, [0.1, -0.2, 0.3, 0.5, 0, 0, 0, 0]),
        mav.odometry_encode(1, 1, 12, 1, 2, 3, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, [_m.nan] + [0.0] * 20,
                            [_m.nan] + [0.0] * 20, 0, 8, 100),
        mav.global_position_int_encode(1, 473977420, 85455940, 488000, 0, 0, 0, 0, 0),
        mav.autopilot_version_encode(1, 2, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 1, 2, 3),
        mav.timesync_encode(0, 123456789),
    ]


def test_fast_encode_is_byte_identical_to_pymavlink():
    ours = Codec(1, 1)
    ref = mavlink2.MAVLink(None, 1, 1)
    for _ in range(3):  # several sequence numbers
        for msg in _sample_messages(ours.mav):
            a = ours.encode(msg)
            b = msg.pack(ref)
            ref.seq = (ref.seq + 1) % 256
            assert a == b, msg.get_type()
            assert not hasattr(msg, "_pack") or msg._pack.__self__ is msg  # no leftover override
    for i in range(300):  # wrap-around of seq
        ours.encode(att(ours, i))
    assert ours.mav.seq == (3 * len(_sample_messages(ours.mav)) + 300) % 256


def _atts(n):
    tx = Codec(1, 1)
    return [tx.encode(att(tx, t)) for t in range(n)]


@pytest.mark.parametrize("mode", ["stream", "bytewise", "datagram"])
def test_resync_after_a_noise_magic_byte(mode):
    """F1: one stray 0xFD between frames costs no frame, is counted once, and the stream does not wait for
    the 265 bytes the false start claims."""
    frames = _atts(12)
    data = frames[0] + b"\xfd" + b"".join(frames[1:])
    rx = Codec(255, 190)
    if mode == "datagram":
        got = rx.decode(data)
    elif mode == "stream":
        got = rx.feed(data)
    else:
        got = []
        for k in range(len(frames[0]) + 1 + len(frames[1])):
            got += rx.feed(data[k:k + 1])
        assert [m.time_boot_ms for m in got] == [0, 1]  # frame 1 is out as soon as its last byte is in
        got += rx.feed(data[k + 1:])
    assert [m.time_boot_ms for m in got] == list(range(12))
    c = rx.counters
    assert sum(c[k] for k in ("bad_crc", "bad_incompat_flags", "unknown_id", "truncated", "garbage")) == 1
    assert c["resync_bytes"] == 1 and c["rx_frames"] == 12


@pytest.mark.parametrize("stream", [True, False])
def test_resync_after_a_corrupted_length_byte(stream):
    frames = _atts(12)
    bad = bytearray(frames[1])
    bad[1] = 250  # claims 262 bytes: frames 2.. lie inside
    data = frames[0] + bytes(bad) + b"".join(frames[2:])
    rx = Codec(255, 190)
    got = rx.feed(data) if stream else rx.decode(data)
    assert [m.time_boot_ms for m in got] == [0] + list(range(2, 12))
    c = rx.counters
    assert c["bad_crc"] == 1 and c["truncated"] == 0, dict(c)
    assert c["resync_bytes"] == len(bad) and c["garbage"] == 0


def test_resync_a_corrupted_frame_is_one_drop_and_the_next_frame_is_found():
    frames = _atts(3)
    bad = bytearray(frames[1])
    bad[14] ^= 0x40
    bad[20] = 0xFD  # a magic byte inside the broken payload is a false start too, not counted again
    rx = Codec(255, 190)
    got = rx.decode(frames[0] + bytes(bad) + frames[2])
    assert [m.time_boot_ms for m in got] == [0, 2]
    assert rx.counters["bad_crc"] == 1 and rx.counters["resync_bytes"] == len(bad)
    assert sum(rx.counters[k] for k in ("garbage", "truncated", "unknown_id", "bad_incompat_flags")) == 0


def _same(a, b) -> bool:
    """Equal, NaN equal to NaN, element-wise for lists."""
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and a != a and b != b:
        return True
    return type(a) is type(b) and a == b


def _message_state(m) -> dict:
    state = dict(vars(m))
    state["_header"] = vars(state["_header"])
    return state


@pytest.mark.parametrize("signed", [False, True])
def test_decode_gives_what_pymavlink_decode_gives_for_every_message(signed):
    """Our MAVLink 2 decode builds each message itself (speed): attribute for attribute (fields, strings
    stripped, arrays as lists, NaN and extreme values, header, payload, CRC, buffer) it must be the object
    pymavlink's own ``MAVLink.decode`` returns for the same frame, for every message of the dialect."""
    import random

    from quadfo_mav.testing import mavfuzz as fz

    rng = random.Random(5)
    tx = Codec(7, 42)
    rx = Codec(255, 190)
    if signed:
        tx.setup_signing(KEY, initial_timestamp=1000)
        rx.setup_signing(KEY, initial_timestamp=1000)
    ref = mavlink2.MAVLink(None)
    for cls in fz.MSG_CLASSES:
        for wild in (0.0, 0.0, 0.5, 1.0):
            args = fz.random_message_args(rng, cls, wild=wild)
            if wild == 0.0 and rng.random() < 0.5:
                args = [type(a)() if not isinstance(a, list) else [type(x)() for x in a] for a in args]  # all zeros
            frame = tx.encode(fz.build_message(cls, args))
            ours = rx.decode(frame)
            theirs = ref.decode(bytearray(frame))
            assert len(ours) == 1, (cls.msgname, dict(rx.counters))
            a, b = _message_state(ours[0]), _message_state(theirs)
            if signed:  # our codec checked the signature itself and says so (pymavlink had no key)
                assert a.pop("_signed") is True and a.pop("_link_id") == 0
                b.pop("_signed"), b.pop("_link_id")
            assert a.keys() == b.keys(), cls.msgname
            for k in a:
                assert _same(a[k], b[k]), (cls.msgname, k, a[k], b[k])
