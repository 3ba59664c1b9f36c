"""Links over real loopback sockets (ephemeral ports only)."""

import asyncio
import os
import socket

import pytest

from quadfo_mav.mavlink.codec import mavlink2
from quadfo_mav.mavlink.link import LinkError, open_link, parse_url


def run(coro):
    return asyncio.run(asyncio.wait_for(coro, 10))


def att(link, t):
    return link.codec.mav.attitude_encode(t, 0, 0, 0, 0, 0, 0)


@pytest.mark.parametrize(
    "url,kind,host,port",
    [
        ("udpin:127.0.0.1:14540", "udpin", "127.0.0.1", 14540),
        ("udp:0.0.0.0:14550", "udpin", "0.0.0.0", 14550),
        ("udpout:localhost:14540", "udpout", "localhost", 14540),
        ("udpin://0.0.0.0:0", "udpin", "0.0.0.0", 0),
        ("tcp:127.0.0.1:5760", "tcp", "127.0.0.1", 5760),
        ("tcpin:[::1]:5760", "tcpin", "::1", 5760),
    ],
)
def test_parse_url(url, kind, host, port):
    s = parse_url(url)
    assert (s.kind, s.host, s.port) == (kind, host, port)


def test_parse_serial():
    assert parse_url("/dev/ttyUSB0:921600").device == "/dev/ttyUSB0"
    assert parse_url("/dev/ttyACM0,57600").baud == 57600
    assert parse_url("serial:/dev/ttyS1:115200").device == "/dev/ttyS1"


@pytest.mark.parametrize("url", ["udpx:1", "", "udpin:127.0.0.1", "udpout:h:0", "udpin:h:70000", "tcp:h:p", "/dev/ttyS0"])
def test_bad_urls_one_clear_line(url):
    with pytest.raises(ValueError) as e:
        parse_url(url)
    msg = str(e.value)
    assert msg.startswith("bad MAVLink URL") and "\n" not in msg


def test_bad_url_message_lists_forms():
    with pytest.raises(ValueError, match=r"bad MAVLink URL 'udpx:1': expected udpin:HOST:PORT, udpout:HOST:PORT"):
        parse_url("udpx:1")


def test_udpin_udpout_exchange_and_answer_last_peer():
    async def main():
        srv = await open_link("udpin:127.0.0.1:0", source_system=1, source_component=1)
        port = srv.local_address[1]
        cli = await open_link(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
        srv.send(att(srv, 1))  # nobody spoke yet: dropped, counted
        assert srv.counters["tx_no_peer"] == 1
        cli.send(cli.codec.mav.heartbeat_encode(6, 8, 0, 0, 0))
        rx = await srv.recv(timeout=2)
        assert rx.msg.get_type() == "HEARTBEAT" and rx.peer == cli.local_address
        assert rx.mono_s > 0 and rx.wall_s > 1e9
        srv.send(att(srv, 7))
        rx2 = await cli.recv(timeout=2)
        assert rx2.msg.time_boot_ms == 7 and rx2.msg.get_srcSystem() == 1
        # a second client speaks: the server answers it
        cli2 = await open_link(f"udpout:127.0.0.1:{port}", source_system=254, source_component=190)
        cli2.send(cli2.codec.mav.heartbeat_encode(6, 8, 0, 0, 0))
        await srv.recv(timeout=2)
        srv.send(att(srv, 9))
        assert (await cli2.recv(timeout=2)).msg.time_boot_ms == 9
        # garbage from a stranger does not steal the peer
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.sendto(b"\xfd\x00junk", ("127.0.0.1", port))
        await asyncio.sleep(0.05)
        assert srv.peer == cli2.local_address
        assert sum(srv.counters[k] for k in ("truncated", "bad_crc", "unknown_id", "bad_incompat_flags")) >= 1
        s.close()
        for l in (srv, cli, cli2):
            l.close()
        with pytest.raises(EOFError):
            await srv.recv()

    run(main())


def test_async_iterator_and_handler():
    async def main():
        srv = await open_link("udpin:127.0.0.1:0", source_system=1, source_component=1)
        cli = await open_link(f"udpout:127.0.0.1:{srv.local_address[1]}", source_system=255, source_component=190)
        for t in range(5):
            cli.send(att(cli, t))
        got = []
        async for rx in srv:
            got.append(rx.msg.time_boot_ms)
            if len(got) == 5:
                break
        assert got == list(range(5))
        seen = []
        srv.set_handler(lambda rx: seen.append(rx.msg.time_boot_ms))
        cli.send(att(cli, 42))
        for _ in range(100):
            if seen:
                break
            await asyncio.sleep(0.005)
        assert seen == [42]
        srv.close()
        cli.close()

    run(main())


def test_port_in_use_clear_error():
    async def main():
        a = await open_link("udpin:127.0.0.1:0", source_system=1, source_component=1)
        port = a.local_address[1]
        with pytest.raises(LinkError, match=f"port {port} on 127.0.0.1 is already in use") as e:
            await open_link(f"udpin:127.0.0.1:{port}", source_system=1, source_component=1)
        assert isinstance(e.value, OSError)
        a.close()

    run(main())


def test_unresolvable_host_clear_error():
    async def main():
        with pytest.raises(LinkError, match="cannot resolve host"):
            await open_link("udpout:no-such-host.invalid:14540", source_system=1, source_component=1)

    run(main())


def test_tcp_link_stream_reassembly():
    async def main():
        srv = await open_link("tcpin:127.0.0.1:0", source_system=1, source_component=1)
        cli = await open_link(f"tcp:127.0.0.1:{srv.local_address[1]}", source_system=255, source_component=190)
        for t in range(20):
            cli.send(att(cli, t))
        got = [(await srv.recv(timeout=2)).msg.time_boot_ms for _ in range(20)]
        assert got == list(range(20))
        srv.send(att(srv, 99))
        assert (await cli.recv(timeout=2)).msg.time_boot_ms == 99
        cli.close()
        srv.close()

    run(main())


def test_tcp_connect_refused_clear_error():
    async def main():
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        s.close()
        with pytest.raises(LinkError, match="cannot connect"):
            await open_link(f"tcp:127.0.0.1:{port}", source_system=1, source_component=1)

    run(main())


def test_serial_over_pty():
    pytest.importorskip("termios")

    async def main():
        master, slave = os.openpty()
        name = os.ttyname(slave)
        link = await open_link(f"{name}:57600", source_system=1, source_component=1)
        other = mavlink2.MAVLink(None, 255, 190)
        frame = other.attitude_encode(5, 0, 0, 0, 0, 0, 0).pack(other)
        os.write(master, frame[:7])
        await asyncio.sleep(0.02)
        os.write(master, frame[7:])
        rx = await link.recv(timeout=2)
        assert rx.msg.time_boot_ms == 5 and rx.peer == name
        link.send(att(link, 6))
        await asyncio.sleep(0.05)
        data = os.read(master, 1000)
        rxc = mavlink2.MAVLink(None)
        assert rxc.parse_buffer(data)[0].time_boot_ms == 6
        link.close()
        os.close(master)
        os.close(slave)

    run(main())


def test_serial_missing_device_clear_error():
    async def main():
        with pytest.raises(LinkError, match="cannot open /dev/does-not-exist"):
            await open_link("/dev/does-not-exist:57600", source_system=1, source_component=1)
        with pytest.raises(ValueError, match="unsupported baud"):
            await open_link("/dev/null:12345", source_system=1, source_component=1)

    run(main())


def test_open_link_requires_ids():
    async def main():
        with pytest.raises(ValueError, match="source_system"):
            await open_link("udpin:127.0.0.1:0")

    run(main())


def test_udpin_handler_can_answer_the_first_message_of_a_new_peer():
    async def main():
        srv = await open_link("udpin:127.0.0.1:0", source_system=1, source_component=1)
        srv.set_handler(lambda rx: srv.send(att(srv, 77)))
        cli = await open_link(f"udpout:127.0.0.1:{srv.local_address[1]}", source_system=255, source_component=190)
        cli.send(att(cli, 1))
        assert (await cli.recv(timeout=2)).msg.time_boot_ms == 77
        assert srv.counters["tx_no_peer"] == 0
        srv.close()
        cli.close()

    run(main())


def test_udp_handler_gets_received_tuples_and_the_tlog_holds_both_directions_in_order(tmp_path):
    """The receive path builds each Received without its NamedTuple constructor and logs m._msgbuf: still a
    Received, field by field, and the tlog holds each accepted frame as received, before what its handler sent."""
    from quadfo_mav.mavlink.link import Received
    from quadfo_mav.mavlink.tlog import TlogWriter, read_tlog

    async def main():
        tlog = TlogWriter(tmp_path / "c.tlog")
        srv = await open_link("udpin:127.0.0.1:0", source_system=1, source_component=1)
        cli = await open_link(f"udpout:127.0.0.1:{srv.local_address[1]}", source_system=255, source_component=190,
                              tlog=tlog)
        seen = []

        def on_rx(rx):
            seen.append(rx)
            cli.send(cli.codec.mav.heartbeat_encode(6, 8, 0, 0, 0))  # an answer per message

        cli.set_handler(on_rx)
        cli.send(att(cli, 1))  # so that the server has a peer
        await srv.recv(timeout=2)
        srv.batching = True
        srv.send(att(srv, 5))
        srv.send(att(srv, 6))
        srv.flush()  # one datagram, two frames
        for _ in range(200):
            if len(seen) == 2:
                break
            await asyncio.sleep(0.005)
        srv.close()
        cli.close()
        tlog.close()
        assert [type(rx) for rx in seen] == [Received, Received]
        a, b = seen
        assert (a.msg.time_boot_ms, b.msg.time_boot_ms) == (5, 6) and a.wall_s == b.wall_s and a.mono_s == b.mono_s
        assert a == Received(a.msg, a.wall_s, a.mono_s, a.peer) and a.peer == srv.local_address
        types = [(r.msg.get_type(), r.msg.get_srcSystem()) for r in read_tlog(tmp_path / "c.tlog")]
        assert types == [("ATTITUDE", 255), ("ATTITUDE", 1), ("HEARTBEAT", 255), ("ATTITUDE", 1), ("HEARTBEAT", 255)]
        assert [r.frame for r in read_tlog(tmp_path / "c.tlog")][1] == bytes(a.msg.get_msgbuf())

    run(main())
