"""The asyncio shell around :class:`~quadfo_mav.offboard.pilot.Pilot`, MAVSDK-style: one task per concern.

- *receive + control*: the link's protocol callback decodes each datagram (or serial/TCP chunk) and hands every
  message to the pilot synchronously; the pilot's answer (a setpoint, a command) is sent before the callback
  returns. Running the controller inline is deliberate: a separate control task could be overtaken by the
  next message, so the live order of "message, answer" would depend on scheduling, and a replay could not
  reproduce it. It is also the shortest path from telemetry datagram to setpoint datagram.
- *heartbeat*: the companion's HEARTBEAT (``MAV_TYPE_ONBOARD_CONTROLLER``) at ``identity.heartbeat_hz``.
- *watchdog*: every ``WATCHDOG_PERIOD_S``, the pilot's wall-clock housekeeping: command retries, phase
  timeouts, telemetry lost or stale for ``telemetry.stale_timeout_s`` → failsafe (LAND, exit non-zero).
- *main*: waits for the pilot to finish, then cancels the tasks, closes the link and flushes the tlog.

Ctrl-C (SIGINT) or SIGTERM: the pilot lands the vehicle if it flies it, then the run ends (exit 130); a second
signal ends at once. Everything received and sent goes to ``flight.tlog`` (both directions, in order).
"""
from __future__ import annotations

import asyncio
import contextlib
import gc
import signal
import time
from dataclasses import dataclass, field
from typing import Any, Callable

from ..mavlink import px4
from ..mavlink.codec import Codec, mavlink2
from ..mavlink.link import Link, open_link
from ..mavlink.tlog import TlogWriter
from .pilot import Pilot
from .state_machine import EXIT_FAILED, EXIT_INTERRUPTED

WATCHDOG_PERIOD_S = 0.01
INTERRUPT_TEXT = "quadfo-mav: interrupted, landing"
"""STATUSTEXT sent to the vehicle on Ctrl-C: tells the pilot/GCS, and marks the moment in the tlog for replay."""


@dataclass
class FlightResult:
    code: int
    reason: str
    wall_s: float
    latency_s: list[float] = field(default_factory=list)
    """Per setpoint: wall time from the telemetry datagram's arrival to the setpoint datagram's send."""
    link_counters: dict[str, int] = field(default_factory=dict)
    reaction: dict[str, float] = field(default_factory=dict)
    """Wall times of notable events relative to the start (first/last setpoint, finish)."""


class Client:
    """Runs one flight of ``pilot`` over the link at ``url``."""

    def __init__(self, pilot: Pilot, url: str, *, tlog_path: str | None = None, signing_key: bytes | None = None,
                 require_signed: bool = False, measure_latency: bool = True,
                 on_link: Callable[[Link], None] | None = None, link: Link | None = None,
                 tlog: TlogWriter | None = None, observer: Callable[[Any], None] | None = None):
        self.pilot = pilot
        self.url = url
        self.tlog_path = tlog_path
        self.signing_key = signing_key
        self.require_signed = require_signed
        self.measure_latency = measure_latency
        self.on_link = on_link
        self.link: Link | None = link
        """An already open link (see :func:`open_client_link`), else opened from ``url`` by :meth:`run`."""
        self._tlog = tlog
        self.observer = observer
        """Called with every received message before the pilot (the truth recorder); never changes what is sent."""
        self.latency_s: list[float] = []
        self._done: asyncio.Event | None = None
        self._signals = 0
        self._forced: tuple[int, str] | None = None
        self._t_start = 0.0
        self.events: dict[str, float] = {}

    # ------------------------------------------------------------------ sending
    def _send(self, msgs: list) -> None:
        link = self.link
        if link is None:
            return
        for m in msgs:
            link.send(m)

    def _check_done(self) -> None:
        if self.pilot.finished is not None and self._done is not None and not self._done.is_set():
            self.events.setdefault("finish", time.monotonic() - self._t_start)
            self._done.set()

    # ------------------------------------------------------------------ tasks
    def _on_rx(self, rx) -> None:
        pilot = self.pilot
        if pilot.finished is not None:
            return
        if self.observer is not None:
            self.observer(rx)
        sent = pilot.sent_setpoints
        try:
            out = pilot.handle(rx.msg, rx.mono_s)
        except Exception as exc:  # the pilot must never raise; if it does, fail safe
            out = pilot.fault(f"internal error: {type(exc).__name__}: {exc}", time.monotonic())
            sent = pilot.sent_setpoints  # what the failed call had counted was not sent
        if out:
            self._send(out)
            if self.measure_latency and pilot.sent_setpoints != sent:  # a setpoint went out (one per answer)
                self.latency_s.append(time.monotonic() - rx.mono_s)
        self._check_done()

    async def _heartbeat(self, period: float) -> None:
        msg = self.pilot.heartbeat_message()
        while True:
            if not self.pilot.heartbeat_on_vehicle_time:  # lockstep streaming: the pilot sends it with its answers
                self._send([msg])
            await asyncio.sleep(period)

    async def _watchdog(self) -> None:
        while True:
            await asyncio.sleep(WATCHDOG_PERIOD_S)
            try:
                out = self.pilot.timer(time.monotonic())
            except Exception as exc:
                out = self.pilot.fault(f"internal error: {type(exc).__name__}: {exc}", time.monotonic())
            self._send(out)
            self._check_done()

    def _on_signal(self) -> None:
        self._signals += 1
        now = time.monotonic()
        if self._signals == 1:
            self._send([mavlink2.MAVLink_statustext_message(px4.MAV_SEVERITY_NOTICE, INTERRUPT_TEXT.encode())])
            self._send(self.pilot.interrupt(now))
        else:
            self._forced = (EXIT_INTERRUPTED, "interrupted twice: exiting at once")
            if self._done is not None:
                self._done.set()
        self._check_done()

    # ------------------------------------------------------------------ main
    async def run(self) -> FlightResult:
        pilot = self.pilot
        ident = pilot.settings["identity"]
        tlog = self._tlog
        self._done = asyncio.Event()
        loop = asyncio.get_running_loop()
        tasks: list[asyncio.Task] = []
        installed: list[int] = []
        frozen = False
        self._t_start = time.monotonic()
        try:
            if self.link is None:
                self.link, tlog = await open_client_link(pilot, self.url, tlog_path=self.tlog_path,
                                                         signing_key=self.signing_key,
                                                         require_signed=self.require_signed)
            if self.on_link is not None:
                self.on_link(self.link)
            self.link.set_handler(self._on_rx)
            for sig in (signal.SIGINT, signal.SIGTERM):
                with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                    loop.add_signal_handler(sig, self._on_signal)
                    installed.append(sig)
            # everything built so far (modules, controller, config) lives for the whole flight: move it out of the
            # collector's reach, so that a full collection in flight does not walk it (a latency spike)
            gc.collect()
            gc.freeze()
            frozen = True
            self._send(pilot.start(time.monotonic()))
            tasks = [asyncio.create_task(self._heartbeat(1.0 / ident["heartbeat_hz"]), name="heartbeat"),
                     asyncio.create_task(self._watchdog(), name="watchdog")]
            await self._done.wait()
        finally:
            for t in tasks:
                t.cancel()
            for t in tasks:
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await t
            for sig in installed:
                with contextlib.suppress(Exception):
                    loop.remove_signal_handler(sig)
            if frozen:
                gc.unfreeze()
            counters = dict(self.link.counters) if self.link is not None else {}
            if self.link is not None:
                self.link.close()
            if tlog is not None:
                tlog.close()
        wall = time.monotonic() - self._t_start
        if self._forced is not None:
            code, reason = self._forced
        elif pilot.finished is not None:
            code, reason = pilot.finished.code, pilot.finished.reason
        else:  # pragma: no cover - the loop only ends when one of the two is set
            code, reason = EXIT_FAILED, "ended without a result"
        return FlightResult(code, reason, wall, self.latency_s, counters, dict(self.events))


async def open_client_link(pilot: Pilot, url: str, *, tlog_path: str | None = None,
                           signing_key: bytes | None = None, require_signed: bool = False):
    """(link, tlog writer or None): the client's link with its ids, signing and tlog (raises LinkError)."""
    ident = pilot.settings["identity"]
    codec = Codec(ident["source_system"], ident["source_component"])
    if signing_key is not None:
        codec.setup_signing(signing_key, sign_outgoing=True,
                            allow_unsigned_callback=None if require_signed else (lambda _c, _m: True))
    tlog = TlogWriter(tlog_path) if tlog_path else None
    try:
        link = await open_link(url, codec=codec, tlog=tlog)
    except BaseException:
        if tlog is not None:
            tlog.close()
        raise
    return link, tlog


async def fly(pilot: Pilot, url: str, **kw: Any) -> FlightResult:
    return await Client(pilot, url, **kw).run()
