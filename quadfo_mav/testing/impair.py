"""A seeded asyncio UDP impairment relay to put between a controller and a vehicle.

::

    from quadfo_mav.testing.impair import Impairment, ImpairmentRelay

    relay = ImpairmentRelay(
        # the controller talks to controller_address; the vehicle to vehicle_address
        vehicle_peer=("127.0.0.1", 14580),            # where the vehicle listens (udpin), or None to learn it
        to_vehicle=Impairment(loss=0.2, delay_s=0.05, jitter_s=0.02, reorder=0.05),
        to_controller=Impairment(loss=0.2, delay_s=0.05, jitter_s=0.02, reorder=0.05),
        seed=1,
    )
    await relay.start()
    ... controller: --connect udpout:127.0.0.1:<relay.controller_address[1]> ...
    relay.cut("to_vehicle", duration_s=3.0)          # one-way cut on demand (or Impairment(cuts=...))
    relay.counters["to_vehicle"]                      # Counter of what was done
    relay.close()

Topology. The relay owns two UDP sockets, one per side. A datagram arriving on the *controller* socket
goes, impaired by ``to_vehicle``, out of the *vehicle* socket to the vehicle's address; a datagram
arriving on the vehicle socket goes, impaired by ``to_controller``, out of the controller socket to the
controller. Each side's peer is either fixed (``controller_peer`` / ``vehicle_peer``: the side is a
``udpin`` listener the relay sends to) or learned from the last datagram that side sent (the side is a
``udpout`` sender). Either side may therefore be ``udpin`` or ``udpout``; a datagram for a side whose
address is not known yet is dropped and counted ``dropped_no_peer``.

Impairments (per direction, :class:`Impairment`), drawn per datagram in arrival order:

- ``loss``: probability that a datagram is dropped (independent, Bernoulli).
- ``delay_s`` and ``jitter_s``: the datagram leaves ``delay_s + U(-jitter_s, +jitter_s)`` seconds after it
  arrived (uniform jitter, clamped at 0: "50 ms ± 20 ms" is ``delay_s=0.05, jitter_s=0.02``). Jitter larger
  than the spacing of the datagrams reorders them by itself.
- ``reorder``: probability that a datagram is held back by a further ``reorder_delay_s`` (explicit
  reordering: later datagrams overtake it).
- ``duplicate``: probability that a second copy is sent, with its own independent delay.
- ``corrupt``: probability that one random bit of the datagram is flipped in flight.
- ``cuts``: scheduled one-way cuts, ``((start_s, end_s), ...)`` in seconds since :meth:`start`; nothing
  gets through a cut direction in that window (datagrams arriving in it, or due to leave in it, are
  dropped, counted ``dropped_cut``). :meth:`cut` and :meth:`restore` cut and restore on demand.

Determinism. Each direction has its own ``random.Random`` seeded from ``(seed, direction)``, and every
datagram consumes the same number of draws whatever happens to it, so the *n*-th datagram of a
direction always gets the same fate (lost, delay, duplicated, corrupted bit) for the same seed; what
varies between runs is only the wall-clock timing of the endpoints. :attr:`trace` (``record=True``)
keeps the fate of every datagram for tests.

Counters (``relay.counters[direction]``, a Counter): ``received``, ``received_bytes``, ``forwarded``
(datagrams sent, duplicates included), ``forwarded_bytes``, ``dropped_loss``, ``dropped_cut``,
``dropped_no_peer``, ``dropped_filter``, ``duplicated``, ``corrupted``, ``reordered`` (sent after a datagram
that arrived later), ``held_back`` (explicit reorder), ``send_errors``, ``injected``.

Hooks: ``relay.arrival_taps`` are called ``(direction, data, t)`` for every datagram received (cut or not),
``relay.taps`` for every datagram sent; ``relay.filters`` are ``(direction, data) -> bool`` predicates, a
datagram any of them refuses is dropped; ``relay.transforms`` are ``(direction, data) -> bytes | None``,
applied in turn (None or empty: dropped, counted ``dropped_filter``; changed: counted ``transformed``), e.g.
:func:`without_msgids` to take one message kind out of batched datagrams (a one-stream outage). :meth:`stats` adds the measured
one-way delay added by the relay (mean, min, max, standard deviation, in seconds) and the loss ratio.

Run by hand: ``python -m quadfo_mav.testing.impair --help``.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import random
import socket
import time
from collections import Counter
from dataclasses import dataclass
from typing import Callable, Optional

__all__ = ["Impairment", "ImpairmentRelay", "DIRECTIONS", "Fate"]

DIRECTIONS = ("to_vehicle", "to_controller")
_BOTH = "both"


@dataclass(frozen=True)
class Impairment:
    """What happens to the datagrams of one direction (see the module docstring)."""

    loss: float = 0.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    reorder_delay_s: float = 0.05
    corrupt: float = 0.0
    cuts: tuple = ()

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate", "reorder", "corrupt"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
                raise ValueError(f"Impairment.{name} must be a probability in [0, 1], got {v!r}")
        for name in ("delay_s", "jitter_s", "reorder_delay_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"Impairment.{name} must be a finite number >= 0, got {v!r}")
        cuts = tuple((float(a), float(b)) for a, b in self.cuts)
        for a, b in cuts:
            if not (0.0 <= a < b):
                raise ValueError(f"Impairment.cuts: each cut is (start_s, end_s) with 0 <= start < end, got {(a, b)}")
        object.__setattr__(self, "cuts", cuts)

    @property
    def clean(self) -> bool:
        return not (self.loss or self.delay_s or self.jitter_s or self.duplicate or self.reorder or self.corrupt or self.cuts)


@dataclass
class Fate:
    """What the relay decided for one datagram (kept in :attr:`ImpairmentRelay.trace`)."""

    index: int
    t_in: float
    lost: bool
    delays: tuple  # one delay per copy sent (empty if lost); seconds
    held_back: bool
    corrupt_bit: Optional[int]
    size: int
    cut: bool = False


class _Direction:
    def __init__(self, name: str, imp: Impairment, seed: int, clock: Callable[[], float]) -> None:
        self.name = name
        self.imp = imp
        self.rng = random.Random(f"quadfo-impair:{seed}:{name}")
        self.counters: Counter = Counter()
        self.clock = clock
        self.index = 0
        self.max_sent_index = -1
        self.manual_cut = False
        self.manual_until: Optional[float] = None
        self.t0 = 0.0
        self.cut_log: list[tuple[float, str]] = []  # (time since start, 'cut' | 'restore')
        self.last_forward_t: Optional[float] = None
        self.first_forward_t: Optional[float] = None
        # added delay statistics
        self.d_n = 0
        self.d_sum = 0.0
        self.d_sq = 0.0
        self.d_min = math.inf
        self.d_max = 0.0

    def is_cut(self, now: float) -> bool:
        if self.manual_cut:
            if self.manual_until is None or now < self.manual_until:
                return True
            self.manual_cut = False
            self.manual_until = None
            self.cut_log.append((now - self.t0, "restore"))
        rel = now - self.t0
        return any(a <= rel < b for a, b in self.imp.cuts)

    def draw(self, size: int) -> tuple[bool, list[float], bool, Optional[int]]:
        """The fate of the next datagram: a fixed number of draws whatever the outcome."""
        r = self.rng
        imp = self.imp
        # exactly seven draws of random() per datagram (randrange would draw a size-dependent number)
        u_loss, u_dup, u_reo, u_cor, u_bit = r.random(), r.random(), r.random(), r.random(), r.random()
        j1, j2 = 2.0 * r.random() - 1.0, 2.0 * r.random() - 1.0
        bit = min(int(u_bit * size * 8), size * 8 - 1) if size else 0
        lost = u_loss < imp.loss
        held = u_reo < imp.reorder
        extra = imp.reorder_delay_s if held else 0.0
        delays = [max(0.0, imp.delay_s + j1 * imp.jitter_s) + extra]
        if u_dup < imp.duplicate:
            delays.append(max(0.0, imp.delay_s + j2 * imp.jitter_s) + extra)
        corrupt_bit = bit if (u_cor < imp.corrupt and size > 0) else None
        return lost, delays, held, corrupt_bit

    def note_delay(self, d: float) -> None:
        self.d_n += 1
        self.d_sum += d
        self.d_sq += d * d
        self.d_min = min(self.d_min, d)
        self.d_max = max(self.d_max, d)


class _SideProto(asyncio.DatagramProtocol):
    def __init__(self, relay: "ImpairmentRelay", side: str) -> None:
        self.relay = relay
        self.side = side

    def datagram_received(self, data: bytes, addr) -> None:
        self.relay._on_datagram(self.side, data, addr)

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable from a peer that is not listening (yet): not the relay's problem
        self.relay._errors[self.side] += 1


class ImpairmentRelay:
    """Seeded UDP relay between a controller side and a vehicle side (see the module docstring)."""

    def __init__(
        self,
        *,
        controller_bind: tuple[str, int] = ("127.0.0.1", 0),
        controller_peer: Optional[tuple[str, int]] = None,
        vehicle_bind: tuple[str, int] = ("127.0.0.1", 0),
        vehicle_peer: Optional[tuple[str, int]] = None,
        to_vehicle: Impairment = Impairment(),
        to_controller: Impairment = Impairment(),
        seed: int = 0,
        record: bool = False,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._bind = {"controller": controller_bind, "vehicle": vehicle_bind}
        self._peer: dict[str, Optional[tuple]] = {"controller": controller_peer, "vehicle": vehicle_peer}
        self._fixed = {"controller": controller_peer is not None, "vehicle": vehicle_peer is not None}
        self.seed = seed
        self._clock = clock
        self._dir = {
            "to_vehicle": _Direction("to_vehicle", to_vehicle, seed, clock),
            "to_controller": _Direction("to_controller", to_controller, seed, clock),
        }
        self._transport: dict[str, Optional[asyncio.DatagramTransport]] = {"controller": None, "vehicle": None}
        self._errors: Counter = Counter()
        self._loop: Optional[asyncio.AbstractEventLoop] = None
        self._timers: set = set()
        self.record = record
        self.trace: dict[str, list[Fate]] = {d: [] for d in DIRECTIONS}
        self.t0: Optional[float] = None
        self.closed = False
        self.taps: list[Callable[[str, bytes, float], None]] = []  # called for every datagram *sent*
        self.arrival_taps: list[Callable[[str, bytes, float], None]] = []  # for every datagram *received*
        self.filters: list[Callable[[str, bytes], bool]] = []  # False: drop it (counted dropped_filter)
        self.transforms: list[Callable[[str, bytes], Optional[bytes]]] = []  # new bytes, or None: drop

    # ------------------------------------------------------------------ lifecycle
    async def start(self) -> "ImpairmentRelay":
        loop = asyncio.get_running_loop()
        self._loop = loop
        for side in ("controller", "vehicle"):
            host, port = self._bind[side]
            fam = socket.AF_INET6 if ":" in host else socket.AF_INET
            transport, _ = await loop.create_datagram_endpoint(
                lambda side=side: _SideProto(self, side), local_addr=(host, port), family=fam
            )
            self._transport[side] = transport
        self.t0 = self._clock()
        for d in self._dir.values():
            d.t0 = self.t0
        return self

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        for h in list(self._timers):
            h.cancel()
        self._timers.clear()
        for t in self._transport.values():
            if t is not None:
                t.close()

    async def __aenter__(self) -> "ImpairmentRelay":
        return await self.start()

    async def __aexit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ addresses
    def _sockname(self, side: str) -> tuple:
        t = self._transport[side]
        if t is None:
            raise RuntimeError("ImpairmentRelay.start() has not been awaited")
        return t.get_extra_info("sockname")[:2]

    @property
    def controller_address(self) -> tuple:
        """Where the controller sends (and, if it is a udpout sender, hears from)."""
        return self._sockname("controller")

    @property
    def vehicle_address(self) -> tuple:
        """Where the vehicle sends (and, if it is a udpout sender, hears from)."""
        return self._sockname("vehicle")

    def peer(self, side: str) -> Optional[tuple]:
        return self._peer[side]

    # ------------------------------------------------------------------ control
    def _dirs(self, direction: str) -> list[_Direction]:
        if direction == _BOTH:
            return list(self._dir.values())
        if direction not in self._dir:
            raise ValueError(f"direction must be one of {DIRECTIONS} or 'both', got {direction!r}")
        return [self._dir[direction]]

    def cut(self, direction: str = _BOTH, duration_s: Optional[float] = None) -> None:
        """Cut a direction (or both) now, for ``duration_s`` seconds or until :meth:`restore`."""
        now = self._clock()
        for d in self._dirs(direction):
            d.manual_cut = True
            d.manual_until = None if duration_s is None else now + duration_s
            d.cut_log.append((now - d.t0, "cut"))

    def restore(self, direction: str = _BOTH) -> None:
        now = self._clock()
        for d in self._dirs(direction):
            if d.manual_cut:
                d.cut_log.append((now - d.t0, "restore"))
            d.manual_cut = False
            d.manual_until = None

    def set_impairment(self, direction: str, imp: Impairment) -> None:
        """Change a direction's impairment from now on (scheduled cuts stay relative to start)."""
        for d in self._dirs(direction):
            d.imp = imp

    def is_cut(self, direction: str) -> bool:
        return self._dir[direction].is_cut(self._clock())

    def inject(self, direction: str, data: bytes) -> bool:
        """Send ``data`` now in ``direction`` as if it came from the other side, unimpaired.
        False (counted ``dropped_no_peer``) if that side's address is unknown."""
        d = self._dir[direction]
        d.counters["injected"] += 1
        return self._send(d, bytes(data), self._clock())

    # ------------------------------------------------------------------ results
    @property
    def counters(self) -> dict[str, Counter]:
        return {name: d.counters for name, d in self._dir.items()}

    def cut_log(self, direction: str) -> list[tuple[float, str]]:
        return list(self._dir[direction].cut_log)

    def last_forward_time(self, direction: str) -> Optional[float]:
        """Clock time of the last datagram sent in ``direction`` (None if none yet)."""
        return self._dir[direction].last_forward_t

    def stats(self) -> dict[str, dict]:
        out = {}
        for name, d in self._dir.items():
            c = d.counters
            mean = d.d_sum / d.d_n if d.d_n else 0.0
            var = max(0.0, d.d_sq / d.d_n - mean * mean) if d.d_n else 0.0
            recv = c["received"]
            out[name] = {
                "received": recv,
                "forwarded": c["forwarded"],
                "loss_ratio": (c["dropped_loss"] / recv) if recv else 0.0,
                "delay_mean_s": mean,
                "delay_std_s": math.sqrt(var),
                "delay_min_s": d.d_min if d.d_n else 0.0,
                "delay_max_s": d.d_max,
                "counters": dict(c),
            }
        return out

    def summary(self) -> str:
        """One line per direction, for test output and docs."""
        lines = []
        for name, s in self.stats().items():
            c = s["counters"]
            lines.append(
                f"{name}: in {s['received']} out {s['forwarded']} lost {c.get('dropped_loss', 0)} "
                f"({100 * s['loss_ratio']:.1f} %) cut {c.get('dropped_cut', 0)} dup {c.get('duplicated', 0)} "
                f"reordered {c.get('reordered', 0)} corrupted {c.get('corrupted', 0)} "
                f"delay {1000 * s['delay_mean_s']:.1f} ± {1000 * s['delay_std_s']:.1f} ms "
                f"[{1000 * s['delay_min_s']:.1f}, {1000 * s['delay_max_s']:.1f}]"
            )
        return "\n".join(lines)

    # ------------------------------------------------------------------ data path
    def _on_datagram(self, side: str, data: bytes, addr) -> None:
        if self.closed:
            return
        if not self._fixed[side]:
            self._peer[side] = addr
        d = self._dir["to_vehicle" if side == "controller" else "to_controller"]
        now = self._clock()
        c = d.counters
        c["received"] += 1
        c["received_bytes"] += len(data)
        for tap in self.arrival_taps:
            tap(d.name, data, now)
        index = d.index
        d.index += 1
        lost, delays, held, bit = d.draw(len(data))
        cut = d.is_cut(now)
        if self.record:
            self.trace[d.name].append(Fate(index, now - (self.t0 or now), lost, () if lost else tuple(delays), held, bit, len(data), cut))
        if cut:
            c["dropped_cut"] += 1
            return
        if self.filters and not all(f(d.name, data) for f in self.filters):
            c["dropped_filter"] += 1
            return
        for tf in self.transforms:
            out = tf(d.name, data)
            if out is None or not out:
                c["dropped_filter"] += 1
                return
            if out != data:
                c["transformed"] += 1
            data = bytes(out)
        if lost:
            c["dropped_loss"] += 1
            return
        if bit is not None:
            b = bytearray(data)
            b[bit // 8] ^= 1 << (bit % 8)
            data = bytes(b)
            c["corrupted"] += 1
        if held:
            c["held_back"] += 1
        if len(delays) > 1:
            c["duplicated"] += 1
        for delay in delays:
            if delay <= 0.0:
                self._deliver(d, data, index, now)
            else:
                self._schedule(delay, d, data, index, now)

    def _schedule(self, delay: float, d: _Direction, data: bytes, index: int, t_in: float) -> None:
        loop = self._loop
        assert loop is not None
        holder: list = []

        def fire() -> None:
            self._timers.discard(holder[0])
            self._deliver(d, data, index, t_in)

        h = loop.call_later(delay, fire)
        holder.append(h)
        self._timers.add(h)

    def _deliver(self, d: _Direction, data: bytes, index: int, t_in: float) -> None:
        if self.closed:
            return
        now = self._clock()
        if d.is_cut(now):
            d.counters["dropped_cut"] += 1
            return
        if self._send(d, data, now):
            if index < d.max_sent_index:
                d.counters["reordered"] += 1
            else:
                d.max_sent_index = index
            d.note_delay(now - t_in)

    def _send(self, d: _Direction, data: bytes, now: float) -> bool:
        side = "vehicle" if d.name == "to_vehicle" else "controller"
        peer = self._peer[side]
        t = self._transport[side]
        c = d.counters
        if peer is None or t is None:
            c["dropped_no_peer"] += 1
            return False
        try:
            t.sendto(data, peer)
        except OSError:
            c["send_errors"] += 1
            return False
        c["forwarded"] += 1
        c["forwarded_bytes"] += len(data)
        if d.first_forward_t is None:
            d.first_forward_t = now
        d.last_forward_t = now
        for tap in self.taps:
            tap(d.name, data, now)
        return True


def without_msgids(*msgids: int) -> Callable[[str, bytes], Optional[bytes]]:
    """A transform removing the MAVLink 2 frames of the given message ids from datagrams (any direction);
    bytes that do not parse as frames are kept as they are."""
    drop = frozenset(msgids)

    def tf(_direction: str, data: bytes) -> Optional[bytes]:
        out = bytearray()
        i, n = 0, len(data)
        while i < n:
            if data[i] == 0xFD and n - i >= 12:
                flen = 12 + data[i + 1] + (13 if data[i + 2] & 1 else 0)
                msgid = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
                if msgid not in drop:
                    out += data[i:i + flen]
                i += flen
            else:
                out += data[i:]
                break
        return bytes(out) or None

    return tf


# ====================================================================== command line
def _hostport(s: str) -> tuple[str, int]:
    host, _, port = s.rpartition(":")
    if not host or not port.isdigit():
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {s!r}")
    return host.strip("[]"), int(port)


def _cut(s: str) -> tuple[float, float]:
    a, _, b = s.partition("-")
    try:
        return float(a), float(b)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected START-END in seconds, got {s!r}") from None


def main(argv: Optional[list[str]] = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m quadfo_mav.testing.impair",
        description="Seeded UDP impairment relay between a MAVLink controller and a vehicle.",
    )
    p.add_argument("--controller-bind", type=_hostport, default=("127.0.0.1", 14541), help="HOST:PORT the controller sends to")
    p.add_argument("--controller-peer", type=_hostport, help="HOST:PORT the controller listens on (udpin); default: learn it")
    p.add_argument("--vehicle-bind", type=_hostport, default=("127.0.0.1", 0), help="HOST:PORT the vehicle sends to")
    p.add_argument("--vehicle-peer", type=_hostport, help="HOST:PORT the vehicle listens on (udpin); default: learn it")
    p.add_argument("--loss", type=float, default=0.0, help="loss probability, both directions")
    p.add_argument("--delay", type=float, default=0.0, help="one-way delay, s")
    p.add_argument("--jitter", type=float, default=0.0, help="uniform jitter ±, s")
    p.add_argument("--duplicate", type=float, default=0.0)
    p.add_argument("--reorder", type=float, default=0.0)
    p.add_argument("--corrupt", type=float, default=0.0)
    p.add_argument("--cut-to-vehicle", type=_cut, action="append", default=[], metavar="START-END")
    p.add_argument("--cut-to-controller", type=_cut, action="append", default=[], metavar="START-END")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=0.0, help="stop after this many seconds (0: run until Ctrl-C)")
    a = p.parse_args(argv)
    base = dict(loss=a.loss, delay_s=a.delay, jitter_s=a.jitter, duplicate=a.duplicate, reorder=a.reorder, corrupt=a.corrupt)
    try:
        tv = Impairment(**base, cuts=tuple(a.cut_to_vehicle))
        tc = Impairment(**base, cuts=tuple(a.cut_to_controller))
    except ValueError as e:
        p.error(str(e))

    async def run() -> None:
        relay = ImpairmentRelay(
            controller_bind=a.controller_bind, controller_peer=a.controller_peer,
            vehicle_bind=a.vehicle_bind, vehicle_peer=a.vehicle_peer,
            to_vehicle=tv, to_controller=tc, seed=a.seed,
        )
        try:
            await relay.start()
        except OSError as e:
            raise SystemExit(f"impair: cannot bind: {e.strerror or e}")
        print(f"impair: controller side {relay.controller_address}, vehicle side {relay.vehicle_address}", flush=True)
        try:
            if a.duration > 0:
                await asyncio.sleep(a.duration)
            else:
                await asyncio.Event().wait()
        finally:
            print(relay.summary(), flush=True)
            relay.close()

    try:
        asyncio.run(run())
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
