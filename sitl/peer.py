"""A minimal asyncio MAVLink peer (ground-station-like) for tests, benchmarks and scripts.

    peer = await Peer.open(f"udpout:127.0.0.1:{port}")      # or "udpin:127.0.0.1:14540"
    hb = await peer.wait_for("HEARTBEAT")
    ack = await peer.command(MAV_CMD_COMPONENT_ARM_DISARM, 1)  # -> COMMAND_ACK
    params = await peer.fetch_params()
    peer.close()

Everything received is kept in ``peer.log`` as :class:`quadfo_mav.mavlink.link.Received` (bounded) and the
latest message of each type in ``peer.last``.
"""

from __future__ import annotations

import asyncio
import time
from collections import deque
from typing import Callable, Optional

from quadfo_mav.mavlink import px4
from quadfo_mav.mavlink.link import Received, open_link


class Peer:
    def __init__(self, link, target=(1, 1)) -> None:
        self.link = link
        self.mav = link.codec.mav
        self.target = target
        self.log: deque = deque(maxlen=200_000)
        self.last: dict[str, object] = {}
        self._waiters: list[tuple[Callable, asyncio.Future]] = []
        self.on_message: Optional[Callable[[Received], None]] = None
        link.set_handler(self._on)

    @classmethod
    async def open(cls, url: str, sysid: int = 255, compid: int = 190, **kw) -> "Peer":
        return cls(await open_link(url, source_system=sysid, source_component=compid, **kw))

    def _on(self, rx: Received) -> None:
        self.log.append(rx)
        msg = rx.msg
        self.last[msg.get_type()] = msg
        if self.on_message is not None:
            self.on_message(rx)
        if self._waiters:
            keep = []
            for pred, fut in self._waiters:
                if fut.done():
                    continue
                try:
                    ok = pred(msg)
                except Exception:
                    ok = False
                if ok:
                    fut.set_result(msg)
                else:
                    keep.append((pred, fut))
            self._waiters = keep

    def send(self, msg) -> None:
        self.link.send(msg)

    def heartbeat(self, mav_type: int = px4.MAV_TYPE_GCS) -> None:
        self.send(self.mav.heartbeat_encode(mav_type, px4.MAV_AUTOPILOT_INVALID, 0, 0, px4.MAV_STATE_ACTIVE))

    async def wait_for(self, mtype: str, pred: Optional[Callable] = None, timeout: float = 5.0):
        """The next message of type ``mtype`` (satisfying ``pred``); asyncio.TimeoutError otherwise."""
        fut = asyncio.get_running_loop().create_future()
        self._waiters.append((lambda m: m.get_type() == mtype and (pred is None or pred(m)), fut))
        return await asyncio.wait_for(fut, timeout)

    async def command(self, command: int, *params: float, timeout: float = 2.0, target=None):
        """COMMAND_LONG and its COMMAND_ACK."""
        p = list(params) + [0.0] * (7 - len(params))
        ts, tc = target or self.target
        fut = self.wait_for("COMMAND_ACK", lambda m: m.command == command, timeout)
        task = asyncio.ensure_future(fut)
        await asyncio.sleep(0)
        self.send(self.mav.command_long_encode(ts, tc, command, 0, *p))
        return await task

    async def set_mode(self, main: int, sub: int = 0):
        return await self.command(px4.MAV_CMD_DO_SET_MODE, px4.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)

    async def fetch_params(self, timeout: float = 5.0) -> dict[str, tuple]:
        """PARAM_REQUEST_LIST → {name: (wire_value, type, index, count)}."""
        got: dict[str, tuple] = {}
        done = asyncio.get_running_loop().create_future()

        def pred(m):
            got[px4.param_id_str(m.param_id)] = (m.param_value, m.param_type, m.param_index, m.param_count)
            return len(got) >= m.param_count

        task = asyncio.ensure_future(self.wait_for("PARAM_VALUE", pred, timeout))
        await asyncio.sleep(0)
        self.send(self.mav.param_request_list_encode(*self.target))
        await task
        del done
        return got

    def received(self, mtype: str, since_mono: float = 0.0) -> list[Received]:
        return [r for r in self.log if r.msg.get_type() == mtype and r.mono_s >= since_mono]

    def close(self) -> None:
        self.link.close()


async def until(pred: Callable[[], bool], timeout: float = 5.0, poll: float = 0.005) -> None:
    """Wait until ``pred()`` is true (asyncio.TimeoutError after ``timeout`` s)."""
    t_end = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > t_end:
            raise asyncio.TimeoutError("condition not met in time")
        await asyncio.sleep(poll)
