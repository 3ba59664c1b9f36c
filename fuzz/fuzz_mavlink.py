#!/usr/bin/env python3
"""Long MAVLink fuzz runs, outside the default test run (docs/robustness.md).

    python fuzz/fuzz_mavlink.py                          # every target, 60 s each, seeded random mutation
    python fuzz/fuzz_mavlink.py --target codec --seconds 600 --seed 7
    python fuzz/fuzz_mavlink.py --engine atheris --target codec --seconds 600   # coverage-guided (pip install atheris)

Targets (the same invariants as tests/test_fuzz_mavlink.py):

``codec``      ``Codec.decode`` on mutated valid frames, random bytes, MAVLink 1 frames, splices of several
               frames: never raises, nothing undocumented in the counters, every refused datagram counted,
               every delivered message's bytes were in the input.
``stream``     ``Codec.feed`` on a mutated byte stream cut in random chunks == the whole stream at once.
``signing``    a signing codec: nothing delivered that was not signed with the key, nothing twice.
``telemetry``  the client's ``TelemetryAssembler``: wild values, duplicate/out-of-order/jumping stamps; no NaN
               in a state, controller time strictly increasing, every relevant message accepted or counted.
``sitl``       the SITL's receive path (``quadfo_mav.testing.harness``) flying offboard: no handler
               exception, nothing non-finite in a setpoint or the physics.

Engines: ``random`` (default; seeded, the same seed replays the run) or ``atheris`` (libFuzzer-guided, codec
targets only; any extra arguments go to libFuzzer, e.g. ``-max_len=600``). A failing input is written to
``fuzz/crashes/<target>-<seed>-<n>.bin`` (the datagram, or the seed of the round for the structured targets)
and the run stops with exit code 1. At the end: inputs fuzzed, frames fed, wall time, inputs per second, and
the drop counters by kind, per target.
"""
from __future__ import annotations

import argparse
import asyncio
import math
import os
import random
import sys
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

CRASHES = ROOT / "fuzz" / "crashes"


def save_crash(target: str, seed: int, n: int, data: bytes, why: str) -> Path:
    CRASHES.mkdir(parents=True, exist_ok=True)
    p = CRASHES / f"{target}-{seed}-{n}.bin"
    p.write_bytes(data)
    (p.with_suffix(".txt")).write_text(why + "\n")
    return p


# ==================================================================================== codec targets
def codec_round(rng, fz, Codec, stats: Counter) -> bytes:
    """One datagram built and checked; returns it (for the crash file)."""
    tx = Codec(rng.randrange(1, 256), rng.randrange(256))
    r = rng.random()
    if r < 0.1:
        data = fz.garbage(rng)
    elif r < 0.2:
        data = fz.mavlink1_frame(rng, tx)
    else:
        frames = [fz.random_frame(rng, tx, wild=0.3) for _ in range(rng.choice([1, 1, 1, 2, 3]))]
        data = b"".join(frames)
        if rng.random() < 0.85:
            data, _ = fz.mutate(rng, data)
    check_codec(data, fz, Codec, stats)
    return data


def check_codec(data: bytes, fz, Codec, stats: Counter) -> None:
    rx = Codec(255, 190, accept_mavlink1=bool(len(data) & 1))
    out = rx.decode(data)
    stats["inputs"] += 1
    stats["frames_delivered"] += len(out)
    unknown = set(rx.counters) - fz.ACCOUNTED
    if unknown:
        raise AssertionError(f"undocumented counters {unknown}")
    if data and not out and fz.drops(rx.counters) == 0:
        raise AssertionError("datagram refused without a drop counter")
    if rx.counters["rx_frames"] != len(out):
        raise AssertionError("rx_frames != delivered")
    for m in out:
        if bytes(m.get_msgbuf()) not in data:
            raise AssertionError(f"delivered {m.get_type()} whose bytes were not in the datagram")
    for k in fz.DROP_KINDS:
        stats[f"drop:{k}"] += rx.counters[k]


def stream_round(rng, fz, Codec, stats: Counter) -> bytes:
    tx = Codec(1, 1)
    parts = []
    for _ in range(rng.randint(1, 20)):
        r = rng.random()
        f = fz.random_frame(rng, tx, wild=0.3)
        parts.append(f if r < 0.6 else fz.mutate(rng, f)[0] if r < 0.85 else fz.garbage(rng, rng.randint(1, 40)))
    data = b"".join(parts)
    whole, chunked = Codec(255, 190), Codec(255, 190)
    a = [bytes(m.get_msgbuf()) for m in whole.feed(data)]
    b, i = [], 0
    while i < len(data):
        k = rng.choice([1, 2, 3, 7, 13, 64, 300])
        b += [bytes(m.get_msgbuf()) for m in chunked.feed(data[i:i + k])]
        i += k
    stats["inputs"] += 1
    stats["frames_delivered"] += len(a)
    if a != b:
        raise AssertionError("chunked stream decoded differently from the whole stream")
    ca, cb = dict(whole.counters), dict(chunked.counters)
    ca.pop("garbage", None), cb.pop("garbage", None)
    if ca != cb:
        raise AssertionError(f"counters differ: {ca} vs {cb}")
    if len(chunked._stream_buf) > 280:
        raise AssertionError("stream buffer holds more than one frame")
    return data


def signing_round(rng, fz, Codec, stats: Counter) -> bytes:
    from quadfo_mav.mavlink.codec import signing_timestamp_now

    key = bytes(range(32))
    ts = signing_timestamp_now()
    tx = Codec(1, 191)
    tx.setup_signing(key, sign_outgoing=True, link_id=rng.randrange(256), initial_timestamp=ts)
    rx = Codec(1, 1)
    rx.setup_signing(key, sign_outgoing=True, initial_timestamp=ts)
    frame = fz.random_frame(rng, tx)
    bad, _ = fz.mutate(rng, frame)
    out = rx.decode(bad)
    for m in out:
        if bytes(m.get_msgbuf()) != frame:
            raise AssertionError("a mutated signed frame was delivered")
    again = rx.decode(frame)
    if out and again:
        raise AssertionError("a signed frame was delivered twice")
    stats["inputs"] += 2
    stats["frames_delivered"] += len(out) + len(again)
    for k in ("sig_bad", "sig_replayed", "sig_unsigned_rejected", "bad_crc", "truncated"):
        stats[f"drop:{k}"] += rx.counters[k]
    return bad


# ==================================================================================== structured targets
def telemetry_round(rng, stats: Counter) -> bytes:
    sys.path.insert(0, str(ROOT / "tests"))
    import test_fuzz_mavlink as T  # the generators of the default-run test

    from quadfo_mav.offboard.telemetry import TelemetryAssembler

    cfg = (rng.choice(["ATTITUDE", "ATTITUDE_QUATERNION", "ODOMETRY"]), rng.choice(["LOCAL_POSITION_NED", "ODOMETRY"]),
           rng.choice(["attitude", "attitude_and_position"]))
    asm = TelemetryAssembler(attitude_source=cfg[0], position_source=cfg[1], tick_on=cfg[2], control_period_s=0.004)
    wild = rng.choice([0.0, 0.05, 0.3])
    last_t = -math.inf
    for i, stamp in enumerate(T._stamps(rng, 300)):
        msg = T._telemetry_msg(rng, stamp, wild)
        before = sum(asm.counters.values())
        s = asm.feed(msg, mono_s=float(i))
        stats["inputs"] += 1
        if s is not None:
            vals = [s.t_s, *s.pos_nwu_m, *s.vel_nwu_m_s, *s.euler_rad, *s.euler_rate_rad_s]
            if not all(math.isfinite(v) for v in vals):
                raise AssertionError(f"non-finite state {s}")
            if not s.t_s > last_t:
                raise AssertionError(f"controller time went from {last_t} to {s.t_s}")
            last_t = s.t_s
            stats["ticks"] += 1
        if msg.get_type() in cfg[:2] and sum(asm.counters.values()) == before:
            raise AssertionError(f"{msg.get_type()} neither accepted nor counted")
    for k, v in asm.counters.items():
        stats[f"telemetry:{k}"] += v
    return b""


def sitl_round(rng, stats: Counter, seed: int) -> bytes:
    from quadfo_mav.testing.harness import SitlHarness, random_vehicle_input

    async def go():
        h = await SitlHarness(seed=seed).start()
        try:
            h.take_off_in_offboard()
            h.check()
            for _ in range(2000):
                h.push(random_vehicle_input(rng, h, rng.choice([0.05, 0.3, 0.8])), steps=rng.choice([0, 1, 4]))
                if rng.random() < 0.5:
                    h.send(h.setpoint(0.6), steps=1)
                h.check()
            return h
        finally:
            await h.close()

    import logging

    logging.disable(logging.CRITICAL)
    h = asyncio.run(go())
    stats["inputs"] += h.inputs
    for name, c in h.counters().items():
        for k, v in c.items():
            if not k.startswith(("rx_bytes", "tx_", "io_")):
                stats[f"{name}:{k}"] += v
    return b""


# ==================================================================================== drivers
def run_random(target: str, seconds: float, seed: int) -> tuple[Counter, float, bool]:
    from quadfo_mav.mavlink.codec import Codec
    from quadfo_mav.testing import mavfuzz as fz

    stats: Counter = Counter()
    t0 = time.perf_counter()
    n = 0
    ok = True
    while time.perf_counter() - t0 < seconds:
        round_seed = seed * 1_000_003 + n
        rng = random.Random(round_seed)
        data = b""
        try:
            if target == "codec":
                data = codec_round(rng, fz, Codec, stats)
            elif target == "stream":
                data = stream_round(rng, fz, Codec, stats)
            elif target == "signing":
                data = signing_round(rng, fz, Codec, stats)
            elif target == "telemetry":
                telemetry_round(rng, stats)
            elif target == "sitl":
                sitl_round(rng, stats, round_seed)
        except Exception as e:  # an invariant broke (AssertionError) or something escaped
            why = f"{target} round seed {round_seed}: {type(e).__name__}: {e}"
            p = save_crash(target, seed, n, data or str(round_seed).encode(), why)
            print(f"FAIL {why}\n  input saved to {p}", flush=True)
            ok = False
            break
        n += 1
        stats["rounds"] += 1
    return stats, time.perf_counter() - t0, ok


def run_atheris(target: str, seconds: float, extra: list[str]) -> int:
    import atheris

    with atheris.instrument_imports():
        from quadfo_mav.mavlink import codec as codec_mod
    from quadfo_mav.testing import mavfuzz as fz

    Codec = codec_mod.Codec
    stats: Counter = Counter()
    t0 = time.perf_counter()

    def one(data: bytes) -> None:
        if target == "stream":
            fdp = atheris.FuzzedDataProvider(data)
            cut = fdp.ConsumeIntInRange(1, 64)
            body = fdp.ConsumeBytes(fdp.remaining_bytes())
            whole, chunked = Codec(255, 190), Codec(255, 190)
            a = [bytes(m.get_msgbuf()) for m in whole.feed(body)]
            b = []
            for i in range(0, len(body), cut):
                b += [bytes(m.get_msgbuf()) for m in chunked.feed(body[i:i + cut])]
            stats["inputs"] += 1
            if a != b:
                raise AssertionError("chunked stream decoded differently")
        else:
            check_codec(data, fz, Codec, stats)

    # seed corpus: valid frames of every message (libFuzzer mutates from there)
    corpus = ROOT / "fuzz" / "corpus" / target
    if not corpus.exists():
        corpus.mkdir(parents=True)
        rng = random.Random(0)
        tx = Codec(1, 1)
        for i, cls in enumerate(fz.MSG_CLASSES):
            (corpus / f"{i:04d}-{cls.name}.bin").write_bytes(fz.random_frame(rng, tx, cls))
    args = [sys.argv[0], str(corpus), f"-max_total_time={int(seconds)}", "-print_final_stats=1", *extra]
    atheris.Setup(args, one)
    try:
        atheris.Fuzz()
    finally:  # libFuzzer exits the process itself; this prints when it returns (it usually does not)
        report({target: (stats, time.perf_counter() - t0, True)})
    return 0


def report(results: dict) -> None:
    total_in, total_t = 0, 0.0
    for target, (stats, dt, ok) in results.items():
        total_in += stats["inputs"]
        total_t += dt
        rate = stats["inputs"] / dt if dt else 0
        print(f"{target:10s} {'ok  ' if ok else 'FAIL'} {stats['inputs']:>10d} inputs {stats['rounds']:>8d} rounds "
              f"{dt:8.1f} s {rate:10.0f} inputs/s  delivered {stats.get('frames_delivered', 0)}", flush=True)
        kinds = {k: v for k, v in sorted(stats.items()) if ":" in k and v}
        if kinds:
            print("           " + " ".join(f"{k}={v}" for k, v in kinds.items()), flush=True)
    print(f"total      {total_in} inputs in {total_t:.1f} s", flush=True)


TARGETS = ("codec", "stream", "signing", "telemetry", "sitl")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--target", choices=TARGETS + ("all",), default="all")
    p.add_argument("--seconds", type=float, default=60.0, help="per target (default 60)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--engine", choices=("random", "atheris"), default="random")
    a, extra = p.parse_known_args(argv)
    targets = TARGETS if a.target == "all" else (a.target,)
    if a.engine == "atheris":
        if len(targets) != 1 or targets[0] not in ("codec", "stream"):
            p.error("--engine atheris takes one of --target codec, --target stream")
        try:
            import atheris  # noqa: F401
        except ImportError:
            p.error("atheris is not installed (pip install atheris); use --engine random")
        return run_atheris(targets[0], a.seconds, extra)
    results = {}
    ok = True
    for t in targets:
        stats, dt, good = run_random(t, a.seconds, a.seed)
        results[t] = (stats, dt, good)
        ok &= good
        if not good:
            break
    report(results)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
