"""Telemetry logs (.tlog): each record is an 8-byte big-endian microsecond timestamp followed by one
raw MAVLink frame, the format of QGroundControl, MAVProxy and pymavlink's ``mavlogdump.py``.

    w = TlogWriter("run.tlog")          # clock: time.time (wall, UNIX epoch) unless told otherwise
    w.write(frame)                      # or w.write(frame, t_s=...) with an explicit time in seconds
    w.close()                           # flushes; also a context manager; idempotent

    for rec in read_tlog("run.tlog"):   # TlogRecord(t_us, frame, msg); msg None if undecodable
        ...

Both directions go in the same file (the links write what they send and every frame they accept).
Each record is one ``write`` call on a buffered file, flushed when the buffer fills, every
``flush_interval_s`` of the writer's clock and on close, so an interrupted run (Ctrl-C, SIGTERM
handled by the caller with ``close()``) keeps everything up to the interruption and at worst a partial
last record, which the reader (and mavlogdump) skip.
"""

from __future__ import annotations

import os
import struct
import time
from typing import Callable, Iterator, NamedTuple, Optional

from .codec import Codec

__all__ = ["TlogWriter", "TlogRecord", "read_tlog", "frame_length"]

_TS = struct.Struct(">Q")


class TlogWriter:
    """Append-only tlog writer (one file per writer)."""

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        clock: Callable[[], float] = time.time,
        flush_interval_s: float = 1.0,
    ) -> None:
        self.path = os.fspath(path)
        self._f = open(self.path, "wb", buffering=256 * 1024)
        self._clock = clock
        self._flush_interval = flush_interval_s
        self._last_flush = clock()
        self.records = 0
        self.closed = False

    def write(self, frame: bytes, t_s: Optional[float] = None) -> None:
        if self.closed:
            return
        t = self._clock() if t_s is None else t_s
        us = int(t * 1e6)
        if us < 0:
            us = 0
        self._f.write(_TS.pack(us & 0xFFFFFFFFFFFFFFFF) + frame)  # bytes + (bytes or bytearray) is bytes
        self.records += 1
        if t - self._last_flush >= self._flush_interval:
            self._last_flush = t
            self._f.flush()

    def flush(self) -> None:
        if not self.closed:
            self._f.flush()

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        try:
            self._f.flush()
            try:
                os.fsync(self._f.fileno())
            except OSError:
                pass
        finally:
            self._f.close()

    def __enter__(self) -> "TlogWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # best effort if the owner forgot
        try:
            self.close()
        except Exception:
            pass


class TlogRecord(NamedTuple):
    t_us: int
    frame: bytes
    msg: object  # decoded pymavlink message, or None


def frame_length(buf: bytes, i: int = 0) -> Optional[int]:
    """Length of the MAVLink frame starting at buf[i], or None if it is not a frame start."""
    if len(buf) - i < 3:
        return None
    if buf[i] == 0xFD:
        return 12 + buf[i + 1] + (13 if buf[i + 2] & 1 else 0)
    if buf[i] == 0xFE:
        return 8 + buf[i + 1]
    return None


def read_tlog(path: str | os.PathLike, *, decode: bool = True, accept_mavlink1: bool = True) -> Iterator[TlogRecord]:
    """Yield the records of a tlog. A truncated last record ends the iteration silently."""
    with open(path, "rb") as f:
        data = f.read()
    codec = Codec(255, 0, accept_mavlink1=accept_mavlink1) if decode else None
    i, n = 0, len(data)
    while n - i >= 8 + 3:
        (t_us,) = _TS.unpack_from(data, i)
        flen = frame_length(data, i + 8)
        if flen is None or n - i - 8 < flen:
            return
        frame = data[i + 8 : i + 8 + flen]
        msg = None
        if codec is not None:
            msgs = codec.decode(frame)
            msg = msgs[0] if msgs else None
        yield TlogRecord(t_us, frame, msg)
        i += 8 + flen
