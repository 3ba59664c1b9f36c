"""asyncio MAVLink links from pymavlink-style URLs (no blocking mavutil helpers).

    link = await open_link("udpin:127.0.0.1:14540", source_system=1, source_component=1)
    link.send(link.codec.mav.heartbeat_encode(...))      # encode + write (+ tlog)
    async for rx in link:                                # Received(msg, wall_s, mono_s, peer)
        ...
    rx = await link.recv(timeout=1.0)                    # asyncio.TimeoutError if nothing came
    link.counters                                        # the codec's Counter plus link kinds
    link.close()                                         # idempotent; ends the iterator

URLs (``scheme://`` is accepted too, e.g. ``udpin://0.0.0.0:14540``):

``udpin:HOST:PORT``   bind HOST:PORT (PORT 0: ephemeral, see ``local_address``); send to whoever sent
                      the last datagram that held an accepted frame (before that, sends are dropped
                      and counted ``tx_no_peer``).
``udp:HOST:PORT``     alias of ``udpin:`` (pymavlink's default meaning of ``udp:``).
``udpout:HOST:PORT``  send to HOST:PORT from an ephemeral port of our own (loopback when HOST is),
                      receive replies on it from anyone.
``tcp:HOST:PORT``     connect to a TCP server; the iterator ends if the connection is lost.
``tcpin:HOST:PORT``   listen; every connected client receives what we send.
``/dev/ttyX:BAUD``    serial port (also ``/dev/ttyX,BAUD`` and ``serial:/dev/ttyX:BAUD``), raw 8N1,
                      no flow control, through termios on a non-blocking fd (no pyserial).

Bad URLs raise ``ValueError`` with one line; bind/connect failures raise :class:`LinkError`
(an ``OSError`` whose message names the URL and the cause, e.g. port already in use).

Received frames are decoded by the link's :class:`~quadfo_mav.mavlink.codec.Codec` (one per link;
pass ``codec=`` to share settings such as signing). Instead of iterating, a consumer may call
``set_handler(fn)``: ``fn(Received)`` is then called synchronously for each message (lower latency,
no queue). The queue holds at most ``queue_size`` messages; on overflow the oldest is dropped and
counted ``rx_queue_overflow``. Each accepted frame and each sent frame is written to ``tlog`` (a
:class:`~quadfo_mav.mavlink.tlog.TlogWriter`, may be shared by several links).
"""

from __future__ import annotations

import asyncio
import errno
import os
import re
import socket
import time
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple, Optional

from .codec import Codec

__all__ = ["open_link", "parse_url", "LinkSpec", "Link", "Received", "LinkError"]

MAX_UDP_DATAGRAM = 65535
"""Read size of a UDP link's socket: the largest datagram UDP can carry."""

_EXPECTED = "expected udpin:HOST:PORT, udpout:HOST:PORT, udp:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or /dev/ttyX:BAUD"


class LinkError(OSError):
    """A link that cannot be opened (port in use, host unknown, device missing...)."""

    def __init__(self, message: str, err: Optional[int] = None) -> None:
        super().__init__(message)
        if err is not None:
            self.errno = err

    def __str__(self) -> str:
        return self.args[0]


class Received(NamedTuple):
    msg: Any  # pymavlink message
    wall_s: float  # time.time() when the datagram/chunk was read
    mono_s: float  # time.monotonic() at the same moment
    peer: Any  # (host, port) for UDP/TCP, device path for serial


_new_tuple = tuple.__new__


@dataclass(frozen=True)
class LinkSpec:
    kind: str  # 'udpin' | 'udpout' | 'tcp' | 'tcpin' | 'serial'
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0


_HOSTPORT = re.compile(r"^(?:\[(?P<h6>[^\]]+)\]|(?P<h>[^:\[\]]+)):(?P<p>\d{1,5})$")


def parse_url(url: str) -> LinkSpec:
    """Parse a pymavlink-style link URL; ValueError with one clear line if it is not one."""
    if not isinstance(url, str) or not url.strip():
        raise ValueError(f"bad MAVLink URL {url!r}: {_EXPECTED}")
    u = url.strip()
    bad = ValueError(f"bad MAVLink URL {url!r}: {_EXPECTED}")
    serial_part = None
    if u.startswith("serial:"):
        serial_part = u[len("serial:"):]
        if serial_part.startswith("//"):
            serial_part = serial_part[2:]
    elif u.startswith("/"):
        serial_part = u
    if serial_part is not None:
        m = re.match(r"^(?P<dev>/[^,:]+)[,:](?P<baud>\d+)$", serial_part)
        if not m:
            raise ValueError(f"bad MAVLink URL {url!r}: serial links are /dev/ttyX:BAUD (e.g. /dev/ttyUSB0:921600)")
        baud = int(m.group("baud"))
        if baud <= 0:
            raise ValueError(f"bad MAVLink URL {url!r}: baud rate must be positive")
        return LinkSpec("serial", device=m.group("dev"), baud=baud)
    scheme, sep, rest = u.partition(":")
    if not sep:
        raise bad
    if rest.startswith("//"):
        rest = rest[2:]
    kinds = {"udpin": "udpin", "udp": "udpin", "udpout": "udpout", "tcp": "tcp", "tcpin": "tcpin"}
    kind = kinds.get(scheme.lower())
    if kind is None:
        raise bad
    m = _HOSTPORT.match(rest)
    if not m:
        raise ValueError(f"bad MAVLink URL {url!r}: expected {scheme}:HOST:PORT")
    host = m.group("h6") or m.group("h")
    port = int(m.group("p"))
    if port > 65535 or (port == 0 and kind in ("udpout", "tcp")):
        raise ValueError(f"bad MAVLink URL {url!r}: port must be 1..65535" + ("" if kind in ("udpout", "tcp") else " (or 0 for any)"))
    return LinkSpec(kind, host=host, port=port)


# ====================================================================== base link
class Link:
    """Common part of every link: codec, counters, tlog, receive queue / handler."""

    def __init__(self, url: str, spec: LinkSpec, codec: Codec, tlog=None, queue_size: int = 4096, stream: bool = False) -> None:
        self.url = url
        self.spec = spec
        self.codec = codec
        self.counters = codec.counters
        self.tlog = tlog
        self._stream = stream
        self._queue: deque = deque()
        self._queue_size = queue_size
        self._waiter: Optional[asyncio.Future] = None
        self._handler: Optional[Callable[[Received], None]] = None
        self.closed = False
        self.peer: Any = None
        self.local_address: Any = None

    # --------------------------------------------------------------- sending
    def send(self, msg) -> None:
        """Encode ``msg`` with this link's codec and send it (never raises once the link is open)."""
        if self.closed:
            self.counters["tx_closed"] += 1
            return
        frame = self.codec.encode(msg)
        self._write(frame)
        if self.tlog is not None:
            self.tlog.write(frame)

    def send_frame(self, frame: bytes) -> None:
        """Send already-encoded bytes as they are (tests, fuzzers, relays). Not logged."""
        if self.closed:
            self.counters["tx_closed"] += 1
            return
        self._write(bytes(frame))

    def _write(self, frame: bytes) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    batching = False
    _answer_last = False

    def flush(self) -> None:
        """Send what batching held back (no-op for stream links, whose transports buffer themselves)."""

    # --------------------------------------------------------------- receiving
    def set_handler(self, handler: Optional[Callable[[Received], None]]) -> None:
        """Deliver each message synchronously to ``handler`` instead of the queue."""
        self._handler = handler

    def _on_data(self, data: bytes, peer: Any, buf: Optional[bytearray] = None) -> int:
        """Decode received bytes, deliver messages; return how many were accepted."""
        wall = time.time()
        mono = time.monotonic()
        c = self.counters
        c["rx_bytes"] += len(data)
        if self._stream:
            msgs = self.codec.feed(data, buf)
        else:
            c["rx_datagrams"] += 1
            msgs = self.codec.decode(data)
        if not msgs:
            return 0
        if self._answer_last:
            self.peer = peer  # before delivery, so that a handler can answer this very message
        tlog = self.tlog
        handler = self._handler
        for m in msgs:
            if tlog is not None:
                tlog.write(m._msgbuf)  # the frame as received (get_msgbuf() without the method call)
            rx = _new_tuple(Received, (m, wall, mono, peer))  # Received(...) without its Python-level __new__
            if handler is not None:
                try:
                    handler(rx)
                except Exception:
                    c["handler_errors"] += 1
                    import logging

                    logging.getLogger(__name__).exception("MAVLink link handler failed")
            else:
                q = self._queue
                if len(q) >= self._queue_size:
                    q.popleft()
                    c["rx_queue_overflow"] += 1
                q.append(rx)
        w = self._waiter
        if w is not None and not w.done() and self._queue:
            w.set_result(None)
        return len(msgs)

    async def recv(self, timeout: Optional[float] = None) -> Received:
        """Next received message; asyncio.TimeoutError after ``timeout`` s, EOFError if closed."""
        while not self._queue:
            if self.closed:
                raise EOFError(f"MAVLink link '{self.url}' is closed")
            loop = asyncio.get_running_loop()
            self._waiter = loop.create_future()
            try:
                if timeout is None:
                    await self._waiter
                else:
                    await asyncio.wait_for(self._waiter, timeout)
            finally:
                self._waiter = None
        return self._queue.popleft()

    def drain(self) -> list[Received]:
        """Everything queued right now, without waiting."""
        out = list(self._queue)
        self._queue.clear()
        return out

    def __aiter__(self):
        return self

    async def __anext__(self) -> Received:
        try:
            return await self.recv()
        except EOFError:
            raise StopAsyncIteration from None

    # --------------------------------------------------------------- closing
    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self._close_transport()
        w = self._waiter
        if w is not None and not w.done():
            w.set_result(None)

    def _close_transport(self) -> None:  # pragma: no cover - abstract
        pass

    async def __aenter__(self) -> "Link":
        return self

    async def __aexit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.url} local={self.local_address} peer={self.peer}>"


# ====================================================================== UDP
class _UdpProto(asyncio.DatagramProtocol):
    def __init__(self, link: "UdpLink") -> None:
        self.link = link
        # asyncio calls protocol.datagram_received(data, addr): the link's own receive path, one call less
        self.datagram_received = link._on_data

    def error_received(self, exc: Exception) -> None:
        self.link.counters["io_errors"] += 1

    def connection_lost(self, exc) -> None:
        pass


class UdpLink(Link):
    """UDP link. With ``batching`` on, frames are packed into one datagram (up to ``MAX_DATAGRAM``
    bytes) until :meth:`flush`, like PX4 does; every MAVLink receiver parses several frames per datagram."""

    MAX_DATAGRAM = 1400

    def __init__(self, url, spec, codec, tlog, queue_size) -> None:
        super().__init__(url, spec, codec, tlog, queue_size, stream=False)
        self.transport: Optional[asyncio.DatagramTransport] = None
        self._answer_last = spec.kind == "udpin"
        self.batching = False
        self._txbuf = bytearray()

    def _write(self, frame: bytes) -> None:
        if self.batching:
            if len(self._txbuf) + len(frame) > self.MAX_DATAGRAM:
                self.flush()
            self._txbuf += frame
            return
        self._sendto(frame)

    def _sendto(self, data: bytes) -> None:
        peer = self.peer
        if peer is None:
            self.counters["tx_no_peer"] += 1
            return
        try:
            self.transport.sendto(data, peer)  # type: ignore[union-attr]
            self.counters["tx_datagrams"] += 1
        except OSError:
            self.counters["io_errors"] += 1

    def flush(self) -> None:
        if self._txbuf:
            data = bytes(self._txbuf)
            self._txbuf.clear()
            if not self.closed:
                self._sendto(data)

    def _close_transport(self) -> None:
        if self.transport is not None:
            self.flush_before_close()
            self.transport.close()

    def flush_before_close(self) -> None:
        if self._txbuf:
            data = bytes(self._txbuf)
            self._txbuf.clear()
            self._sendto(data)


async def _resolve(url: str, host: str, port: int, passive: bool):
    loop = asyncio.get_running_loop()
    try:
        infos = await loop.getaddrinfo(host, port, type=socket.SOCK_DGRAM, flags=socket.AI_PASSIVE if passive else 0)
    except socket.gaierror as e:
        raise LinkError(f"MAVLink link '{url}': cannot resolve host '{host}' ({e.strerror})") from None
    fam, _t, _p, _c, addr = infos[0]
    return fam, addr


def _bind_error(url: str, host: str, port: int, e: OSError) -> LinkError:
    if e.errno == errno.EADDRINUSE:
        return LinkError(f"MAVLink link '{url}': port {port} on {host} is already in use", e.errno)
    if e.errno == errno.EADDRNOTAVAIL:
        return LinkError(f"MAVLink link '{url}': address {host} is not on this machine", e.errno)
    if e.errno in (errno.EACCES, errno.EPERM):
        return LinkError(f"MAVLink link '{url}': not allowed to bind {host}:{port}", e.errno)
    return LinkError(f"MAVLink link '{url}': cannot open socket: {e.strerror or e}", e.errno)


async def _open_udp(url: str, spec: LinkSpec, codec: Codec, tlog, queue_size: int) -> UdpLink:
    loop = asyncio.get_running_loop()
    link = UdpLink(url, spec, codec, tlog, queue_size)
    if spec.kind == "udpin":
        fam, addr = await _resolve(url, spec.host, spec.port, passive=True)
        local = addr
    else:
        fam, addr = await _resolve(url, spec.host, spec.port, passive=False)
        link.peer = addr
        loop_hosts = ("127.", "::1", "localhost")
        if str(addr[0]).startswith(loop_hosts):
            local = ("127.0.0.1", 0) if fam == socket.AF_INET else ("::1", 0)
        else:
            local = ("0.0.0.0", 0) if fam == socket.AF_INET else ("::", 0)
    try:
        transport, _ = await loop.create_datagram_endpoint(lambda: _UdpProto(link), local_addr=local, family=fam)
    except OSError as e:
        raise _bind_error(url, str(local[0]), local[1], e) from None
    link.transport = transport
    if hasattr(transport, "max_size"):
        # asyncio reads every datagram into a fresh buffer of max_size (256 KiB), which malloc maps and unmaps
        # each time: ~15 us per datagram, a third of a lockstep period's overhead. No UDP datagram exceeds 64 KiB.
        transport.max_size = MAX_UDP_DATAGRAM
    link.local_address = transport.get_extra_info("sockname")
    if spec.kind == "udpout":
        sock = transport.get_extra_info("socket")
        try:
            if str(addr[0]).endswith(".255"):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
        except OSError:
            pass
    return link


# ====================================================================== TCP
class _TcpProto(asyncio.Protocol):
    def __init__(self, link: "TcpLink") -> None:
        self.link = link
        self.transport: Optional[asyncio.Transport] = None
        self.buf = bytearray()
        self.peer = None

    def connection_made(self, transport) -> None:
        self.transport = transport
        self.peer = transport.get_extra_info("peername")
        self.link._conns.append(self)
        if self.link.peer is None or self.link.spec.kind == "tcpin":
            self.link.peer = self.peer
        try:
            transport.get_extra_info("socket").setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except (OSError, AttributeError):
            pass

    def data_received(self, data: bytes) -> None:
        self.link._on_data(data, self.peer, self.buf)

    def connection_lost(self, exc) -> None:
        link = self.link
        if self in link._conns:
            link._conns.remove(self)
        link.counters["disconnects"] += 1
        if link.spec.kind == "tcp":
            link.close()


class TcpLink(Link):
    def __init__(self, url, spec, codec, tlog, queue_size) -> None:
        super().__init__(url, spec, codec, tlog, queue_size, stream=True)
        self._conns: list[_TcpProto] = []
        self._server: Optional[asyncio.AbstractServer] = None

    def _write(self, frame: bytes) -> None:
        if not self._conns:
            self.counters["tx_no_peer"] += 1
            return
        for c in self._conns:
            if c.transport is not None and not c.transport.is_closing():
                c.transport.write(frame)

    def _close_transport(self) -> None:
        for c in list(self._conns):
            if c.transport is not None:
                c.transport.close()
        if self._server is not None:
            self._server.close()


async def _open_tcp(url: str, spec: LinkSpec, codec: Codec, tlog, queue_size: int) -> TcpLink:
    loop = asyncio.get_running_loop()
    link = TcpLink(url, spec, codec, tlog, queue_size)
    if spec.kind == "tcp":
        try:
            transport, _ = await loop.create_connection(lambda: _TcpProto(link), spec.host, spec.port)
        except socket.gaierror as e:
            raise LinkError(f"MAVLink link '{url}': cannot resolve host '{spec.host}' ({e.strerror})") from None
        except OSError as e:
            raise LinkError(f"MAVLink link '{url}': cannot connect to {spec.host}:{spec.port}: {e.strerror or e}", e.errno) from None
        link.local_address = transport.get_extra_info("sockname")
    else:
        try:
            server = await loop.create_server(lambda: _TcpProto(link), spec.host, spec.port, reuse_address=True)
        except socket.gaierror as e:
            raise LinkError(f"MAVLink link '{url}': cannot resolve host '{spec.host}' ({e.strerror})") from None
        except OSError as e:
            raise _bind_error(url, spec.host, spec.port, e) from None
        link._server = server
        link.local_address = server.sockets[0].getsockname()
    return link


# ====================================================================== serial
class SerialLink(Link):
    """Raw serial port through termios; writes are queued when the fd would block."""

    def __init__(self, url, spec, codec, tlog, queue_size) -> None:
        super().__init__(url, spec, codec, tlog, queue_size, stream=True)
        self.fd: Optional[int] = None
        self._out = bytearray()
        self._loop: Optional[asyncio.AbstractEventLoop] = None
        self._writing = False
        self.peer = spec.device
        self.local_address = spec.device

    def _on_readable(self) -> None:
        try:
            data = os.read(self.fd, 65536)  # type: ignore[arg-type]
        except BlockingIOError:
            return
        except OSError:
            self.counters["io_errors"] += 1
            self.close()
            return
        if not data:
            self.counters["disconnects"] += 1
            self.close()
            return
        self._on_data(data, self.spec.device)

    def _write(self, frame: bytes) -> None:
        self._out += frame
        self._flush()

    def _flush(self) -> None:
        while self._out:
            try:
                n = os.write(self.fd, self._out)  # type: ignore[arg-type]
            except BlockingIOError:
                n = 0
            except OSError:
                self.counters["io_errors"] += 1
                self._out.clear()
                return
            if n <= 0:
                break
            del self._out[:n]
        if len(self._out) > 1 << 20:  # a stuck port must not eat memory
            self.counters["tx_overflow"] += 1
            self._out.clear()
        if self._out and not self._writing:
            self._loop.add_writer(self.fd, self._flush)  # type: ignore[union-attr]
            self._writing = True
        elif not self._out and self._writing:
            self._loop.remove_writer(self.fd)  # type: ignore[union-attr]
            self._writing = False

    def _close_transport(self) -> None:
        if self.fd is None:
            return
        try:
            self._loop.remove_reader(self.fd)  # type: ignore[union-attr]
            if self._writing:
                self._loop.remove_writer(self.fd)  # type: ignore[union-attr]
        except Exception:
            pass
        try:
            os.close(self.fd)
        except OSError:
            pass
        self.fd = None


def _baud_constant(url: str, baud: int) -> int:
    import termios

    const = getattr(termios, f"B{baud}", None)
    if const is None:
        raise ValueError(f"bad MAVLink URL {url!r}: unsupported baud rate {baud}")
    return const


async def _open_serial(url: str, spec: LinkSpec, codec: Codec, tlog, queue_size: int) -> SerialLink:
    try:
        import termios
        import tty
    except ImportError:  # pragma: no cover - Windows
        raise LinkError(f"MAVLink link '{url}': serial links need termios (POSIX only)") from None
    speed = _baud_constant(url, spec.baud)
    try:
        fd = os.open(spec.device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    except OSError as e:
        raise LinkError(f"MAVLink link '{url}': cannot open {spec.device}: {e.strerror}", e.errno) from None
    try:
        attrs = termios.tcgetattr(fd)
        # raw mode (cfmakeraw), 8N1, receiver on, no modem control, no flow control
        iflag, oflag, cflag, lflag, _isp, _osp, cc = attrs
        iflag &= ~(termios.IGNBRK | termios.BRKINT | termios.PARMRK | termios.ISTRIP | termios.INLCR
                   | termios.IGNCR | termios.ICRNL | termios.IXON | termios.IXOFF | termios.IXANY)
        oflag &= ~termios.OPOST
        lflag &= ~(termios.ECHO | termios.ECHONL | termios.ICANON | termios.ISIG | termios.IEXTEN)
        cflag &= ~(termios.CSIZE | termios.PARENB | termios.CSTOPB | getattr(termios, "CRTSCTS", 0))
        cflag |= termios.CS8 | termios.CREAD | termios.CLOCAL
        cc = list(cc)
        cc[termios.VMIN] = 0
        cc[termios.VTIME] = 0
        termios.tcsetattr(fd, termios.TCSANOW, [iflag, oflag, cflag, lflag, speed, speed, cc])
    except termios.error as e:
        os.close(fd)
        raise LinkError(f"MAVLink link '{url}': {spec.device} is not a serial port ({e.args[-1]})") from None
    del tty
    link = SerialLink(url, spec, codec, tlog, queue_size)
    link.fd = fd
    link._loop = asyncio.get_running_loop()
    link._loop.add_reader(fd, link._on_readable)
    return link


# ====================================================================== factory
async def open_link(
    url: str,
    *,
    source_system: Optional[int] = None,
    source_component: Optional[int] = None,
    codec: Optional[Codec] = None,
    tlog=None,
    accept_mavlink1: bool = False,
    queue_size: int = 4096,
) -> Link:
    """Open a link. Give either ``codec`` or both source ids (pymavlink's 255/0 default is not used)."""
    spec = parse_url(url)
    if codec is None:
        if source_system is None or source_component is None:
            raise ValueError("open_link needs source_system and source_component (or a codec)")
        codec = Codec(source_system, source_component, accept_mavlink1=accept_mavlink1)
    if spec.kind in ("udpin", "udpout"):
        return await _open_udp(url, spec, codec, tlog, queue_size)
    if spec.kind in ("tcp", "tcpin"):
        return await _open_tcp(url, spec, codec, tlog, queue_size)
    return await _open_serial(url, spec, codec, tlog, queue_size)
