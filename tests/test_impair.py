"""The UDP impairment relay (quadfo_mav/testing/impair.py) on its own, over loopback.

A plain UDP "controller" socket sends numbered datagrams through the relay to a plain UDP "vehicle"
socket (and back); each test checks one impairment against what arrived and against the counters.
"""

import asyncio
import socket
import struct
import statistics
import time

import pytest

from quadfo_mav.testing.impair import DIRECTIONS, Impairment, ImpairmentRelay


class Sink(asyncio.DatagramProtocol):
    def __init__(self):
        self.got = []  # (monotonic time, bytes, addr)

    def datagram_received(self, data, addr):
        self.got.append((time.monotonic(), data, addr))

    def indices(self):
        return [struct.unpack_from("<I", d)[0] for _t, d, _a in self.got]


async def endpoint(addr=("127.0.0.1", 0)):
    loop = asyncio.get_running_loop()
    sink = Sink()
    tr, _ = await loop.create_datagram_endpoint(lambda: sink, local_addr=addr, family=socket.AF_INET)
    return tr, sink


def payload(i, size=40):
    return struct.pack("<Id", i, time.monotonic()).ljust(size, b"\xaa")


async def pump(tr, dest, n, rate_hz=0.0, size=40):
    """Send n numbered datagrams to dest; rate 0 means as fast as possible (yielding now and then)."""
    for i in range(n):
        tr.sendto(payload(i, size), dest)
        if rate_hz:
            await asyncio.sleep(1.0 / rate_hz)
        elif i % 16 == 15:
            await asyncio.sleep(0.001)  # let the relay read: the kernel's socket buffer is finite


async def settle(sink, n_expected, timeout=2.0, quiet=0.15):
    """Wait until n_expected arrived, or nothing arrived for `quiet` s, or timeout."""
    t_end = time.monotonic() + timeout
    last = len(sink.got)
    t_last = time.monotonic()
    while time.monotonic() < t_end and len(sink.got) < n_expected:
        await asyncio.sleep(0.01)
        if len(sink.got) != last:
            last, t_last = len(sink.got), time.monotonic()
        elif time.monotonic() - t_last > quiet:
            break


async def rig(**kw):
    """A vehicle listening (udpin) at a fixed address, a controller sending (udpout) through the relay."""
    vtr, vsink = await endpoint()
    ctr, csink = await endpoint()
    relay = ImpairmentRelay(vehicle_peer=vtr.get_extra_info("sockname"), **kw)
    await relay.start()
    return relay, (ctr, csink), (vtr, vsink)


def run(coro):
    return asyncio.run(asyncio.wait_for(coro, 20))


def test_clean_relay_forwards_both_ways_in_order():
    async def go():
        relay, (ctr, csink), (vtr, vsink) = await rig()
        await pump(ctr, relay.controller_address, 200)
        await settle(vsink, 200)
        assert vsink.indices() == list(range(200))
        # the vehicle answers whoever spoke last: the relay's vehicle side; it goes back to the controller
        assert vsink.got[0][2] == relay.vehicle_address
        for i in range(50):
            vtr.sendto(payload(i), vsink.got[0][2])
        await settle(csink, 50)
        assert csink.indices() == list(range(50))
        assert csink.got[0][2] == relay.controller_address
        c = relay.counters
        assert c["to_vehicle"]["received"] == c["to_vehicle"]["forwarded"] == 200
        assert c["to_controller"]["forwarded"] == 50
        assert c["to_vehicle"]["received_bytes"] == c["to_vehicle"]["forwarded_bytes"] == 200 * 40
        relay.close(), ctr.close(), vtr.close()

    run(go())


def test_loss_ratio_and_seeded_fate():
    async def go(seed):
        relay, (ctr, _), (vtr, vsink) = await rig(to_vehicle=Impairment(loss=0.2), seed=seed, record=True)
        await pump(ctr, relay.controller_address, 2000)
        await settle(vsink, 2000)
        c = relay.counters["to_vehicle"]
        got = vsink.indices()
        lost = [f.index for f in relay.trace["to_vehicle"] if f.lost]
        relay.close(), ctr.close(), vtr.close()
        return c, got, lost

    c, got, lost = run(go(7))
    assert c["received"] == 2000
    assert c["dropped_loss"] + c["forwarded"] == 2000
    assert len(got) == c["forwarded"]
    assert 0.17 < c["dropped_loss"] / 2000 < 0.23
    assert sorted(set(range(2000)) - set(got)) == lost
    # same seed, same fate; another seed, another one
    c2, got2, lost2 = run(go(7))
    assert got2 == got and lost2 == lost
    _c3, got3, _ = run(go(8))
    assert got3 != got


def test_delay_and_jitter_bounds_and_reordering():
    async def go():
        imp = Impairment(delay_s=0.05, jitter_s=0.02)
        relay, (ctr, _), (vtr, vsink) = await rig(to_vehicle=imp, seed=3, record=True)
        sent = {}
        for i in range(150):
            sent[i] = time.monotonic()
            ctr.sendto(payload(i), relay.controller_address)
            await asyncio.sleep(0.004)  # 250 Hz: spacing well below the jitter, so reordering happens
        await settle(vsink, 150, timeout=3)
        st = relay.stats()["to_vehicle"]
        got = vsink.indices()
        lat = {i: t - sent[i] for (t, _d, _a), i in zip(vsink.got, got)}
        fates = relay.trace["to_vehicle"]
        relay.close(), ctr.close(), vtr.close()
        return st, got, lat, fates

    st, got, lat, fates = run(go())
    assert sorted(got) == list(range(150))
    assert got != sorted(got)  # jitter > spacing reorders
    assert st["counters"]["reordered"] > 0
    # the delays the relay drew: 50 ms ± 20 ms, uniform (std 11.5 ms)
    drawn = {f.index: f.delays[0] for f in fates}
    assert sorted(drawn) == list(range(150)) and all(len(f.delays) == 1 for f in fates)
    assert all(0.030 <= d <= 0.070 for d in drawn.values())
    assert 0.045 < statistics.fmean(drawn.values()) < 0.055
    assert 0.008 < statistics.pstdev(drawn.values()) < 0.015
    # and what arrived: never before its drawn delay, and on time as a rule. The wall-clock tail is not
    # bounded here: on a busy machine the event loop itself can stall for tens of ms.
    late = [lat[i] - drawn[i] for i in range(150)]
    assert min(late) >= -0.001
    assert statistics.median(late) < 0.005
    assert 0.040 < st["delay_mean_s"] < 0.062
    assert st["delay_min_s"] >= 0.029


def test_explicit_reorder_and_duplicates():
    async def go():
        imp = Impairment(reorder=0.1, reorder_delay_s=0.03, duplicate=0.1)
        relay, (ctr, _), (vtr, vsink) = await rig(to_vehicle=imp, seed=11, record=True)
        await pump(ctr, relay.controller_address, 300, rate_hz=1000)
        await settle(vsink, 10_000, timeout=3)
        c = relay.counters["to_vehicle"]
        got = vsink.indices()
        fates = relay.trace["to_vehicle"]
        relay.close(), ctr.close(), vtr.close()
        return c, got, fates

    c, got, fates = run(go())
    assert sorted(set(got)) == list(range(300))
    dups = sum(1 for f in fates if len(f.delays) == 2)
    assert c["duplicated"] == dups and 15 < dups < 50
    assert len(got) == 300 + dups == c["forwarded"]
    assert c["held_back"] == sum(f.held_back for f in fates) > 10
    assert c["reordered"] > 0 and got != sorted(got)


def test_corruption_flips_exactly_one_bit():
    async def go():
        relay, (ctr, _), (vtr, vsink) = await rig(to_vehicle=Impairment(corrupt=0.5), seed=5, record=True)
        frames = {}
        for i in range(100):
            frames[i] = payload(i)
            ctr.sendto(frames[i], relay.controller_address)
        await settle(vsink, 100)
        c = relay.counters["to_vehicle"]
        fates = relay.trace["to_vehicle"]
        relay.close(), ctr.close(), vtr.close()
        return c, vsink.got, frames, fates

    c, got, frames, fates = run(go())
    assert len(got) == 100
    flipped = 0
    for (_t, data, _a), f in zip(got, fates):
        orig = frames[f.index]
        diff = sum(bin(a ^ b).count("1") for a, b in zip(orig, data))
        assert diff == (1 if f.corrupt_bit is not None else 0)
        flipped += diff
    assert flipped == c["corrupted"] and 30 < flipped < 70


def test_scheduled_one_way_cut():
    async def go():
        relay, (ctr, csink), (vtr, vsink) = await rig(to_vehicle=Impairment(cuts=((0.15, 0.35),)))
        t0 = time.monotonic()
        times = []
        for i in range(50):  # 0 .. 0.5 s at 100 Hz
            times.append(time.monotonic() - t0)
            ctr.sendto(payload(i), relay.controller_address)
            await asyncio.sleep(0.01)
        await settle(vsink, 50)
        # the other direction is not cut
        vaddr = vsink.got[0][2]
        for i in range(10):
            vtr.sendto(payload(i), vaddr)
        await settle(csink, 10)
        c = relay.counters
        relay.close(), ctr.close(), vtr.close()
        return c, vsink.indices(), times, csink.indices()

    c, got, times, back = run(go())
    missing = sorted(set(range(50)) - set(got))
    assert missing and c["to_vehicle"]["dropped_cut"] == len(missing)
    # everything missing was sent inside the window (a little slack for the scheduler)
    assert all(0.13 <= times[i] <= 0.37 for i in missing)
    assert all(not (0.17 <= times[i] <= 0.33) for i in got)
    assert back == list(range(10)) and c["to_controller"]["dropped_cut"] == 0


def test_cut_on_demand_with_duration_and_restore():
    async def go():
        relay, (ctr, _), (vtr, vsink) = await rig(to_vehicle=Impairment(delay_s=0.02))
        dest = relay.controller_address
        ctr.sendto(payload(0), dest)
        await asyncio.sleep(0.005)
        relay.cut("to_vehicle")  # #0 is in flight: it must not get through a cut link
        assert relay.is_cut("to_vehicle") and not relay.is_cut("to_controller")
        ctr.sendto(payload(1), dest)
        await asyncio.sleep(0.05)
        relay.restore("to_vehicle")
        ctr.sendto(payload(2), dest)
        await asyncio.sleep(0.05)
        relay.cut("both", duration_s=0.1)
        ctr.sendto(payload(3), dest)
        await asyncio.sleep(0.15)
        ctr.sendto(payload(4), dest)
        await settle(vsink, 2)
        c = relay.counters["to_vehicle"]
        log = relay.cut_log("to_vehicle")
        relay.close(), ctr.close(), vtr.close()
        return c, vsink.indices(), log

    c, got, log = run(go())
    assert got == [2, 4]
    assert c["dropped_cut"] == 3
    assert [e for _t, e in log] == ["cut", "restore", "cut", "restore"]


def test_learned_peers_both_sides_udpout():
    """Controller udpin at a fixed port, vehicle udpout to the relay (PX4 SITL's 14540 layout)."""

    async def go():
        ctr, csink = await endpoint()
        vtr, vsink = await endpoint()
        relay = ImpairmentRelay(controller_peer=ctr.get_extra_info("sockname"))
        await relay.start()
        # before the vehicle spoke, the controller's datagrams have nowhere to go
        ctr.sendto(payload(0), relay.controller_address)
        await asyncio.sleep(0.05)
        assert relay.counters["to_vehicle"]["dropped_no_peer"] == 1
        vtr.sendto(payload(1), relay.vehicle_address)
        await settle(csink, 1)
        assert csink.indices() == [1]
        ctr.sendto(payload(2), relay.controller_address)
        await settle(vsink, 1)
        assert vsink.indices() == [2]
        assert relay.peer("vehicle") == vtr.get_extra_info("sockname")
        relay.close(), ctr.close(), vtr.close()

    run(go())


def test_inject_and_tap():
    async def go():
        relay, (ctr, _), (vtr, vsink) = await rig(to_vehicle=Impairment(loss=1.0))
        seen = []
        relay.taps.append(lambda d, data, t: seen.append((d, data)))
        assert relay.inject("to_vehicle", payload(9))
        ctr.sendto(payload(1), relay.controller_address)  # lost
        await settle(vsink, 1)
        c = relay.counters["to_vehicle"]
        relay.close(), ctr.close(), vtr.close()
        return c, vsink.indices(), seen

    c, got, seen = run(go())
    assert got == [9] and c["injected"] == 1 and c["dropped_loss"] == 1
    assert [d for d, _ in seen] == ["to_vehicle"]


def test_close_cancels_in_flight_and_is_idempotent():
    async def go():
        relay, (ctr, _), (vtr, vsink) = await rig(to_vehicle=Impairment(delay_s=0.1))
        await pump(ctr, relay.controller_address, 20)
        await asyncio.sleep(0.02)
        relay.close()
        relay.close()
        await asyncio.sleep(0.15)
        assert vsink.got == []
        ctr.close(), vtr.close()

    run(go())


@pytest.mark.parametrize("bad", [dict(loss=1.5), dict(loss=-0.1), dict(delay_s=-1), dict(jitter_s=float("nan")),
                                 dict(cuts=((2.0, 1.0),)), dict(duplicate="x")])
def test_bad_impairments_refused(bad):
    with pytest.raises(ValueError, match="Impairment"):
        Impairment(**bad)


def test_directions_and_cli_smoke(capsys):
    from quadfo_mav.testing import impair

    assert DIRECTIONS == ("to_vehicle", "to_controller")
    assert impair.main(["--controller-bind", "127.0.0.1:0", "--loss", "0.1", "--duration", "0.05", "--seed", "2"]) == 0
    out = capsys.readouterr().out
    assert "controller side" in out and "to_vehicle: in 0" in out


def test_arrival_taps_and_filters():
    async def go():
        relay, (ctr, _), (vtr, vsink) = await rig(to_vehicle=Impairment(cuts=((0.0, 0.05),)))
        arrivals = []
        relay.arrival_taps.append(lambda d, data, t: arrivals.append(struct.unpack_from("<I", data)[0]))
        relay.filters.append(lambda d, data: struct.unpack_from("<I", data)[0] % 2 == 0)
        ctr.sendto(payload(99), relay.controller_address)  # inside the cut: seen arriving, not forwarded
        await asyncio.sleep(0.08)
        for i in range(10):
            ctr.sendto(payload(i), relay.controller_address)
        await settle(vsink, 5)
        c = relay.counters["to_vehicle"]
        relay.close(), ctr.close(), vtr.close()
        return c, vsink.indices(), arrivals

    c, got, arrivals = run(go())
    assert arrivals == [99] + list(range(10))
    assert got == [0, 2, 4, 6, 8] and c["dropped_filter"] == 5 and c["dropped_cut"] == 1


def test_transform_removes_one_message_kind_from_batched_datagrams():
    from quadfo_mav.mavlink.codec import Codec
    from quadfo_mav.testing.impair import without_msgids

    tx, rx = Codec(1, 1), Codec(255, 190)
    att = tx.encode(tx.mav.attitude_encode(1, 0, 0, 0, 0, 0, 0))
    pos = tx.encode(tx.mav.local_position_ned_encode(1, 0, 0, 0, 0, 0, 0))
    tf = without_msgids(30)
    assert [m.get_type() for m in rx.decode(tf("to_controller", att + pos + att))] == ["LOCAL_POSITION_NED"]
    assert tf("to_controller", att) is None
    assert tf("to_controller", pos) == pos

    async def go():
        relay, (ctr, _), (vtr, vsink) = await rig()
        relay.transforms.append(tf)
        ctr.sendto(att + pos, relay.controller_address)
        ctr.sendto(att, relay.controller_address)
        await settle(vsink, 1)
        c = relay.counters["to_vehicle"]
        relay.close(), ctr.close(), vtr.close()
        return c, [d for _t, d, _a in vsink.got]

    c, got = run(go())
    assert got == [pos] and c["transformed"] == 1 and c["dropped_filter"] == 1
