"""Fuzzing the MAVLink receive paths (default run; a few seconds per target).

Targets, and what must hold for every input:

- ``Codec.decode`` (one UDP datagram) and ``Codec.feed`` (a byte stream): never raises; returns only
  messages; every byte run that is not a delivered frame raises a drop counter of a known kind; valid
  frames, NaN/inf/huge fields included, come back with the same field values; frames split over chunks
  decode the same as whole; signed codecs accept nothing that was not signed with the key, once.
- the offboard client's telemetry assembly (``quadfo_mav.offboard.telemetry``) and the SITL's setpoint
  intake (``sitl``), fed decoded messages of every kind with wild values, wrong ids, duplicated and
  out-of-order stamps: nothing escapes, no NaN reaches a state, a setpoint or the physics, and the
  controller's time never goes backwards.

Inputs come from ``quadfo_mav.testing.mavfuzz`` driven by ``Random`` objects seeded by hypothesis (a failure
prints its seed; ``QUADFO_FUZZ_EXAMPLES=5000`` runs more examples per target). ``pytest -v`` (not ``-q``) prints how many frames each target took and how
long; ``fuzz/fuzz_mavlink.py`` runs the same targets for as long as you like.
"""
from __future__ import annotations

import math
import random
import time
from collections import Counter

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from quadfo_mav.mavlink.codec import Codec, mavlink2, signing_timestamp_now
from quadfo_mav.testing import mavfuzz as fz

# A hypothesis-drawn seed for a plain Random: fast enough for thousands of frames a second, and a failure
# prints the seed that replays it (hypothesis' own shrinking is lost; the mutation names are in the message).
RANDOMS = st.integers(0, 2**64 - 1).map(random.Random)
EXAMPLES = int(__import__("os").environ.get("QUADFO_FUZZ_EXAMPLES", "500"))
FAST = settings(max_examples=EXAMPLES, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
KEY = bytes(range(100, 132))

TALLY: Counter = Counter()  # frames (or messages) fuzzed per target
TIME: Counter = Counter()


@pytest.fixture(scope="module", autouse=True)
def _report(request):
    yield
    if request.config.option.verbose > 0 and TALLY:
        lines = [f"fuzz {k}: {TALLY[k]} inputs in {TIME[k]:.2f} s" for k in sorted(TALLY)]
        lines.append(f"fuzz total: {sum(TALLY.values())} inputs in {sum(TIME.values()):.2f} s")
        capman = request.config.pluginmanager.getplugin("capturemanager")
        with capman.global_and_fixture_disabled():
            print("\n" + "\n".join(lines))


class timed:
    def __init__(self, name):
        self.name = name

    def __enter__(self):
        self.t = time.perf_counter()

    def __exit__(self, *exc):
        TIME[self.name] += time.perf_counter() - self.t


def check_accounting(c: Counter) -> None:
    unknown = set(c) - fz.ACCOUNTED
    assert not unknown, f"codec counters outside the documented kinds: {unknown}"
    assert all(v >= 0 for v in c.values())


def same_fields(a, b) -> bool:
    for name, t, n in fz.field_specs(type(a)):
        va, vb = getattr(a, name), getattr(b, name)
        if t in ("float", "double"):
            xs, ys = (va, vb) if n else ([va], [vb])
            for x, y in zip(xs, ys):
                if not (x == y or (math.isnan(x) and math.isnan(y))):
                    return False
        elif va != vb:
            return False
    return True


# ================================================================================================ codec
@FAST
@given(data=st.binary(max_size=600))
def test_codec_random_bytes(data):
    with timed("codec random bytes"):
        rx = Codec(255, 190)
        out = rx.decode(data)
        TALLY["codec random bytes"] += 1
        assert isinstance(out, list)
        check_accounting(rx.counters)
        if data and not out:
            assert fz.drops(rx.counters) >= 1, (data, rx.counters)
        assert rx.counters["rx_frames"] == len(out)


@FAST
@given(rng=RANDOMS)
def test_codec_valid_frames_with_wild_fields_round_trip(rng):
    """Any message of the dialect, NaN/inf/huge/denormal floats and extreme ints included."""
    with timed("codec valid wild frames"):
        tx, rx = Codec(rng.randrange(1, 256), rng.randrange(256)), Codec(255, 190)
        cls = rng.choice(fz.MSG_CLASSES)
        msg = fz.build_message(cls, fz.random_message_args(rng, cls, wild=0.5))
        frame = tx.encode(msg)
        out = rx.decode(frame)
        TALLY["codec valid wild frames"] += 1
        assert len(out) == 1 and out[0].get_msgId() == cls.id
        back = out[0]
        ref = rx.decode(frame)  # decoding is repeatable
        assert same_fields(back, ref[0])
        # what was sent is what arrives (the encoder's own view of its fields)
        sent = mavlink2.MAVLink(None).decode(bytearray(frame))
        assert same_fields(back, sent)
        assert back.get_srcSystem() == tx.source_system and back.get_srcComponent() == tx.source_component
        assert fz.drops(rx.counters) == 0


@FAST
@given(rng=RANDOMS)
def test_codec_mutated_frames_are_dropped_and_counted(rng):
    """Bit flips, truncation, length/flag/msgid corruption, splices: a changed frame is never delivered
    as something else, except where a mutation leaves a valid frame (then it decodes consistently)."""
    with timed("codec mutated frames"):
        tx, rx = Codec(1, 1), Codec(255, 190)
        frame = fz.random_frame(rng, tx)
        bad, names = fz.mutate(rng, frame)
        before = fz.drops(rx.counters)
        out = rx.decode(bad)
        TALLY["codec mutated frames"] += 1
        check_accounting(rx.counters)
        if bad and not out:
            assert fz.drops(rx.counters) > before, (names, bad.hex())
        for m in out:
            # anything delivered re-encodes to bytes that were in the datagram (no invented frames)
            assert bytes(m.get_msgbuf()) in bad, names


@FAST
@given(rng=RANDOMS)
def test_codec_mavlink1_unknown_ids_and_bad_flags(rng):
    with timed("codec mavlink1/unknown/flags"):
        tx = Codec(1, 1)
        strict, lax = Codec(255, 190), Codec(255, 190, accept_mavlink1=True)
        v1 = fz.mavlink1_frame(rng, tx)
        assert strict.decode(v1) == [] and strict.counters["mavlink1"] == 1
        assert len(lax.decode(v1)) == 1
        f = bytearray(fz.random_frame(rng, tx))
        unknown = rng.choice([i for i in (1, 2, 3, 400, 0x123456, 0xFFFFFF, rng.randrange(1 << 24))
                              if i not in mavlink2.mavlink_map] or [0xFFFFFF])
        f[7:10] = bytes((unknown & 0xFF, (unknown >> 8) & 0xFF, unknown >> 16))
        assert strict.decode(bytes(f)) == [] and strict.counters["unknown_id"] == 1
        g = bytearray(fz.random_frame(rng, tx))
        g[2] |= rng.choice([0x02, 0x04, 0x80])
        assert strict.decode(bytes(g)) == [] and strict.counters["bad_incompat_flags"] == 1
        TALLY["codec mavlink1/unknown/flags"] += 3


def _stream(rng, tx, n_pieces):
    pieces, n_good = [], 0
    for _ in range(n_pieces):
        r = rng.random()
        if r < 0.6:
            pieces.append(fz.random_frame(rng, tx))
            n_good += 1
        elif r < 0.85:
            pieces.append(fz.mutate(rng, fz.random_frame(rng, tx))[0])
        else:
            pieces.append(fz.garbage(rng, rng.randint(1, 40)))
    return b"".join(pieces), n_good


@FAST
@given(rng=RANDOMS)
def test_codec_stream_is_independent_of_chunking(rng):
    """TCP/serial: feeding a stream in random chunks gives the same messages as feeding it whole."""
    with timed("codec stream chunking"):
        tx = Codec(1, 1)
        stream, _ = _stream(rng, tx, rng.randint(1, 12))
        whole, chunked = Codec(255, 190), Codec(255, 190)
        a = whole.feed(stream)
        b, i = [], 0
        while i < len(stream):
            k = rng.choice([1, 2, 3, 7, 13, 64, 300])
            b += chunked.feed(stream[i:i + k])
            i += k
        TALLY["codec stream chunking"] += 1
        assert [bytes(m.get_msgbuf()) for m in a] == [bytes(m.get_msgbuf()) for m in b]
        ca, cb = dict(whole.counters), dict(chunked.counters)
        ca.pop("garbage", None), cb.pop("garbage", None)  # a garbage run split by a chunk counts twice
        assert ca == cb
        assert len(chunked._stream_buf) <= 280  # never more than one partial frame held


@FAST
@given(rng=RANDOMS)
def test_codec_duplicates_and_out_of_order_seq_are_delivered_as_is(rng):
    """Sequence numbers are informative only: the codec delivers duplicates and reordered frames (the
    consumers drop stale data by their time stamps; see the telemetry tests below)."""
    with timed("codec seq"):
        tx, rx = Codec(1, 1), Codec(255, 190)
        frames = [tx.encode(tx.mav.attitude_encode(i, 0, 0, 0, 0, 0, 0)) for i in range(20)]
        order = frames + [rng.choice(frames) for _ in range(10)]
        rng.shuffle(order)
        out = [m for f in order for m in rx.decode(f)]
        TALLY["codec seq"] += len(order)
        assert len(out) == len(order) and fz.drops(rx.counters) == 0


@settings(max_examples=10, deadline=None, database=None)
@given(rng=RANDOMS)
def test_codec_flood(rng):
    """A datagram-per-frame flood far above any normal rate: linear cost, nothing lost, nothing kept."""
    with timed("codec flood"):
        tx, rx = Codec(1, 1), Codec(255, 190)
        frames = [fz.random_frame(rng, tx, wild=0.3) for _ in range(20)]
        n = 500
        got = 0
        for i in range(n):
            got += len(rx.decode(frames[i % 20]))
        TALLY["codec flood"] += n
        assert got == n and rx.counters["rx_frames"] == n


# ------------------------------------------------------------------------------------------- signing
def _signed_pair(rng):
    ts = signing_timestamp_now()
    tx = Codec(1, 191)
    tx.setup_signing(KEY, sign_outgoing=True, link_id=rng.randrange(256), initial_timestamp=ts)
    rx = Codec(1, 1)
    rx.setup_signing(KEY, sign_outgoing=True, initial_timestamp=ts)
    return tx, rx


@FAST
@given(rng=RANDOMS)
def test_signed_codec_accepts_only_intact_signed_frames_once(rng):
    with timed("signing"):
        tx, rx = _signed_pair(rng)
        frame = fz.random_frame(rng, tx)
        bad, names = fz.mutate(rng, frame)
        out = rx.decode(bad)
        for m in out:
            # a mutation may leave a shorter valid signed frame only if it kept one intact
            assert bytes(m.get_msgbuf()) == frame, names
        first = rx.decode(frame)
        again = rx.decode(frame)  # replay
        TALLY["signing"] += 3
        assert len(first) == (0 if out else 1)
        assert again == [] and rx.counters["sig_replayed"] >= 1
        unsigned = Codec(1, 191).encode(Codec(1, 191).mav.heartbeat_encode(18, 8, 0, 0, 0))
        assert rx.decode(unsigned) == []
        assert rx.counters["sig_unsigned_rejected"] == 1
        other = Codec(1, 191)
        other.setup_signing(bytes(32), sign_outgoing=True)
        assert rx.decode(fz.random_frame(rng, other)) == []
        assert rx.counters["sig_bad"] >= 1
        check_accounting(rx.counters)


# ------------------------------------------------------------------------------------------- stream noise
def test_one_noise_byte_loses_at_most_one_frame():
    tx = Codec(1, 1)
    frames = [tx.encode(tx.mav.attitude_encode(i, 0.1, 0.2, 0.3, 0, 0, 0)) for i in range(12)]
    stream = frames[0] + b"\xfd" + b"".join(frames[1:])
    got = [m.time_boot_ms for m in Codec(255, 190).feed(stream)]
    assert len(got) >= 11, got


# ================================================================================================ client telemetry
def _telemetry_msg(rng: random.Random, stamp_ms: int, wild: float):
    """One vehicle message the client's assembler reads (or another one it must ignore)."""
    kind = rng.choice(["ATTITUDE", "ATTITUDE", "LOCAL_POSITION_NED", "LOCAL_POSITION_NED", "ATTITUDE_QUATERNION",
                       "ODOMETRY", "other"])
    f = lambda: fz._scalar(rng, "float", wild)  # noqa: E731
    small = lambda s=1.0: rng.uniform(-s, s) if rng.random() > wild else f()  # noqa: E731
    if kind == "ATTITUDE":
        return mavlink2.MAVLink_attitude_message(stamp_ms, small(3.2), small(1.6), small(3.2), small(5), small(5), small(5))
    if kind == "LOCAL_POSITION_NED":
        return mavlink2.MAVLink_local_position_ned_message(stamp_ms, small(50), small(50), small(50), small(5), small(5),
                                                          small(5))
    if kind == "ATTITUDE_QUATERNION":
        q = rng.choice([[1, 0, 0, 0], [0, 0, 0, 0], [f(), f(), f(), f()], [small(), small(), small(), small()],
                        [0.7071068, 0, 0.7071068, 0]])
        return mavlink2.MAVLink_attitude_quaternion_message(stamp_ms, *q, small(5), small(5), small(5))
    if kind == "ODOMETRY":
        cls = mavlink2.MAVLink_odometry_message
        args = fz.random_message_args(rng, cls, wild)
        args[0] = stamp_ms * 1000  # time_usec
        if rng.random() < 0.5:
            args[2] = 12  # child_frame_id MAV_FRAME_BODY_FRD: velocity rotated by q
        return cls(*args)
    cls = rng.choice(fz.MSG_CLASSES)
    return cls(*fz.random_message_args(rng, cls, wild))


def _stamps(rng: random.Random, n: int):
    """Vehicle stamps (ms): mostly increasing by 4 ms, with duplicates, reordering, jumps and reboots."""
    t, out = rng.randrange(0, 10_000), []
    for _ in range(n):
        r = rng.random()
        if r < 0.08:
            out.append(out[-1] if out else t)  # duplicate
            continue
        if r < 0.16 and len(out) > 3:
            out.append(out[-rng.randint(2, 4)])  # late (out of order)
            continue
        if r < 0.18:
            out.append(rng.choice([0, 2**32 - 1, t + 10**6, max(0, t - 10**5)]))  # corrupt / jump / reboot
            continue
        t += rng.choice([1, 2, 4, 4, 4, 8, 20])
        out.append(t)
    return out


ASSEMBLER_DROP = ("duplicate", "out_of_order", "time_jump", "nonfinite", "implausible", "malformed")


@settings(max_examples=max(20, EXAMPLES // 3), deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(rng=RANDOMS, cfg=st.tuples(st.sampled_from(["ATTITUDE", "ATTITUDE_QUATERNION", "ODOMETRY"]),
                                  st.sampled_from(["LOCAL_POSITION_NED", "ODOMETRY"]),
                                  st.sampled_from(["attitude", "attitude_and_position"])))
def test_client_telemetry_never_nan_never_backwards(rng, cfg):
    telemetry = pytest.importorskip("quadfo_mav.offboard.telemetry")
    with timed("client telemetry"):
        asm = telemetry.TelemetryAssembler(attitude_source=cfg[0], position_source=cfg[1], tick_on=cfg[2],
                                           control_period_s=0.004)
        wild = rng.choice([0.0, 0.05, 0.3])
        last_t = -math.inf
        for i, stamp in enumerate(_stamps(rng, 120)):
            msg = _telemetry_msg(rng, stamp, wild)
            before = sum(asm.counters.values())
            st_ = asm.feed(msg, mono_s=float(i))
            TALLY["client telemetry"] += 1
            if st_ is not None:
                vals = [st_.t_s, *st_.pos_nwu_m, *st_.vel_nwu_m_s, *st_.euler_rad, *st_.euler_rate_rad_s]
                assert all(math.isfinite(v) for v in vals), st_
                assert st_.t_s > last_t, f"controller time went from {last_t} to {st_.t_s}"
                last_t = st_.t_s
            relevant = msg.get_type() in (cfg[0], cfg[1])
            if relevant:
                assert sum(asm.counters.values()) > before, f"{msg.get_type()} neither accepted nor counted"
        for k in asm.counters:
            assert k in ("ticks", "ticks_decimated") or k.endswith("_accepted") or k.endswith(ASSEMBLER_DROP), k


def test_client_first_sample_with_corrupt_stamp_does_not_lock_out():
    telemetry = pytest.importorskip("quadfo_mav.offboard.telemetry")
    asm = telemetry.TelemetryAssembler()
    asm.feed(mavlink2.MAVLink_attitude_message(2**32 - 1, 0, 0, 0, 0, 0, 0))
    ticks = 0
    for t in range(1000, 3000, 4):
        asm.feed(mavlink2.MAVLink_local_position_ned_message(t, 0, 0, 0, 0, 0, 0))
        ticks += asm.feed(mavlink2.MAVLink_attitude_message(t, 0, 0, 0, 0, 0, 0)) is not None
    assert ticks > 0, dict(asm.counters)


# ================================================================================================ SITL receive path
def _sitl_run(seed: int, n: int, wild: float, key=None):
    import asyncio

    from quadfo_mav.testing.harness import SitlHarness, random_vehicle_input

    async def go():
        h = await SitlHarness(seed=seed, signing_key=key).start()
        try:
            h.take_off_in_offboard()
            h.check()
            rng = random.Random(seed)
            for _ in range(n):
                h.push(random_vehicle_input(rng, h, wild), steps=rng.choice([0, 1, 4]))
                if rng.random() < 0.5:
                    h.send(h.setpoint(0.6), steps=1)  # keep the offboard stream alive between fuzzed inputs
                h.check()
            return h
        finally:
            await h.close()

    return asyncio.run(go())


@settings(max_examples=int(__import__("os").environ.get("QUADFO_FUZZ_SITL_EXAMPLES", "4")), deadline=None, database=None)
@given(seed=st.integers(0, 2**32 - 1), wild=st.sampled_from([0.05, 0.3, 0.8]))
def test_sitl_receive_path(seed, wild):
    """Random datagrams (handled message kinds with wild fields, any ids, mutations, garbage) into the SITL's
    link while it flies offboard: no handler exception, nothing non-finite in a setpoint or the physics."""
    pytest.importorskip("sitl.server")
    with timed("sitl receive path"):
        h = _sitl_run(seed, 600, wild)
        TALLY["sitl receive path"] += h.inputs
        c = h.counters()
        assert c["link"].get("rx_frames", 0) > 0
        check_accounting(Counter({k: v for k, v in c["link"].items() if not k.startswith(("rx_", "tx_", "io_"))}))


def test_client_telemetry_resumes_after_a_long_gap():
    telemetry = pytest.importorskip("quadfo_mav.offboard.telemetry")
    asm = telemetry.TelemetryAssembler(max_jump_s=1.0)
    ticks = 0
    for t in list(range(0, 1000, 4)) + list(range(2500, 6000, 4)):  # 1.5 s without telemetry
        asm.feed(mavlink2.MAVLink_local_position_ned_message(t, 0, 0, 0, 0, 0, 0), mono_s=t / 1000)
        if asm.feed(mavlink2.MAVLink_attitude_message(t, 0, 0, 0, 0, 0, 0), mono_s=t / 1000) is not None and t > 2500:
            ticks += 1
    assert ticks > 0, dict(asm.counters)


def test_client_telemetry_gap_reanchor_is_counted_and_a_lone_far_future_stamp_moves_nothing():
    """F2: a genuine gap re-anchors forward (counted) within a few samples; one corrupt far-future stamp (or a
    few scattered ones) between steady samples is dropped and never moves the controller's time."""
    telemetry = pytest.importorskip("quadfo_mav.offboard.telemetry")
    asm = telemetry.TelemetryAssembler(max_jump_s=1.0)
    times = []
    for t in range(0, 4000, 4):
        asm.feed(mavlink2.MAVLink_local_position_ned_message(t, 0, 0, 0, 0, 0, 0))
        if t % 400 == 200:  # a corrupt far-future stamp every 100 samples, both streams
            asm.feed(mavlink2.MAVLink_local_position_ned_message(t + 10**6, 0, 0, 0, 0, 0, 0))
            st_ = asm.feed(mavlink2.MAVLink_attitude_message(t + 10**6, 0, 0, 0, 0, 0, 0))
            assert st_ is None
        st_ = asm.feed(mavlink2.MAVLink_attitude_message(t, 0, 0, 0, 0, 0, 0))
        if st_ is not None:
            times.append(st_.t_s)
    assert max(times) < 4.0 and len(times) > 900, (max(times), len(times))
    assert asm.counters["attitude_time_jump"] == 10 and not asm.counters["attitude_gap_reanchor_accepted"]
    # a real gap of 2 s: the stream resumes after at most 8 samples per stream, counted
    resumed = None
    for t in range(6000, 7000, 4):
        asm.feed(mavlink2.MAVLink_local_position_ned_message(t, 0, 0, 0, 0, 0, 0))
        st_ = asm.feed(mavlink2.MAVLink_attitude_message(t, 0, 0, 0, 0, 0, 0))
        if st_ is not None and resumed is None:
            resumed = t
    assert resumed is not None and resumed <= 6000 + 8 * 4, resumed
    assert asm.counters["attitude_gap_reanchor_accepted"] == 1 and asm.counters["position_gap_reanchor_accepted"] == 1


def test_client_telemetry_stream_rate_from_stamps_and_per_stream_staleness():
    """F6: the vehicle's rate is judged on the stamps received (reordered, 20 % lost), not on how many arrive in
    order; F3: a state is stale when either stream is."""
    telemetry = pytest.importorskip("quadfo_mav.offboard.telemetry")
    rng = random.Random(3)
    asm = telemetry.TelemetryAssembler(control_period_s=0.004)
    arrivals = sorted((t + 50 + rng.uniform(-20, 20), t) for t in range(0, 2000, 4) if rng.random() > 0.2)
    ticks = 0
    for a, t in arrivals:
        asm.feed(mavlink2.MAVLink_local_position_ned_message(t, 0, 0, 0, 0, 0, 0), mono_s=a / 1000)
        ticks += asm.feed(mavlink2.MAVLink_attitude_message(t, 0, 0, 0, 0, 0, 0), mono_s=a / 1000) is not None
    assert ticks < 0.6 * len(arrivals)  # most arrive behind a newer one
    assert asm.stream_rate_hz() == pytest.approx(250.0)
    assert telemetry.TelemetryAssembler(control_period_s=0.004).stream_rate_hz() is None
    fast = telemetry.TelemetryAssembler(control_period_s=0.004)
    for t in range(0, 200, 2):  # 500 Hz vehicle, decimated to 250 Hz ticks
        fast.feed(mavlink2.MAVLink_attitude_message(t, 0, 0, 0, 0, 0, 0))
    assert fast.stream_rate_hz() == pytest.approx(250.0)
    last = asm.last_attitude_mono
    assert asm.stale_stream(last + 0.4, 0.5) is None
    for k in range(1, 100):  # positions keep coming, attitude is gone
        asm.feed(mavlink2.MAVLink_local_position_ned_message(2000 + 4 * k, 0, 0, 0, 0, 0, 0), mono_s=last + 0.004 * k)
    assert asm.stale_stream(last + 0.396, 0.5) is None
    name, age = asm.stale_stream(last + 0.5, 0.5)
    assert name == "attitude" and age == pytest.approx(0.5)
    assert asm.stale_stream(last + 0.5, 0.5, since=last + 0.2) is None
