"""The ground-truth listener of a flight (``quadfo-mav fly --truth URL``): an observer, never an input.

It records every HIL_STATE_QUATERNION on its own link (PX4 SIH and the bundled SITL send it to
127.0.0.1:19410) with its arrival time, and watches the vehicle link for what is needed to put the truth in
the estimate's frame and on the vehicle's clock: GPS_GLOBAL_ORIGIN, HOME_POSITION and the (arrival,
``time_boot_ms``) pairs of ATTITUDE. Nothing it sees reaches the pilot, so a flight with or without it sends
the same setpoints and ``quadfo-mav replay`` is unaffected. The conversion is :mod:`quadfo_mav.truth`.
"""
from __future__ import annotations

import asyncio
import math
from array import array
from typing import Any

import numpy as np

from ..mavlink.codec import Codec, mavlink2 as m
from ..mavlink.link import Link, Received, open_link
from ..timeseries import TimeSeries
from ..truth import TRUTH_COLUMNS, GeoReference, at_times, start_offset, truth_track, vehicle_time_from_arrival

_HIL = m.MAVLINK_MSG_ID_HIL_STATE_QUATERNION
_ATT = m.MAVLINK_MSG_ID_ATTITUDE


class TruthRecorder:
    """Collects truth samples (:meth:`on_truth`) and the vehicle facts (:meth:`on_vehicle`) of one flight."""

    def __init__(self, url: str | None = None) -> None:
        self.url = url
        self.link: Link | None = None
        self._rows = array("d")
        self._est = array("d")  # (arrival mono, stamp s) pairs of ATTITUDE
        self.origin: tuple[float, float, float] | None = None  # GPS_GLOBAL_ORIGIN lat, lon (deg), alt (m)
        self.home: tuple[float, float, float, tuple[float, float, float]] | None = None
        self.counters = {"truth_samples": 0, "truth_dropped": 0}

    # ------------------------------------------------------------------ shell
    async def open(self, url: str | None = None) -> "TruthRecorder":
        """Open the truth link (``udpin:...``; raises LinkError)."""
        self.url = url or self.url
        codec = Codec(255, 191, accept_mavlink1=True)
        self.link = await open_link(self.url, codec=codec)
        self.link.set_handler(self.on_truth)
        return self

    @property
    def local_port(self) -> int | None:
        return self.link.local_address[1] if self.link is not None else None

    @property
    def last_stamp_us(self) -> float | None:
        """``time_usec`` of the last truth sample recorded (None before the first)."""
        return self._rows[-len(TRUTH_COLUMNS)] if self._rows else None

    async def drain(self, until_us: float, timeout_s: float = 1.0) -> bool:
        """Keep reading until a sample stamped ``until_us`` or later has arrived, or ``timeout_s`` of wall time has
        passed (then False): the event loop reads one datagram per turn, so a flight that ends with a backlog of
        truth datagrams (a loaded machine) would otherwise lose its last tenths of a second, the touchdown with
        them (3 of 240 gps flights on 18 Dec 2026 were judged not landed that way, docs/offboard.md)."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while (self.last_stamp_us is None or self.last_stamp_us < until_us) and loop.time() < deadline:
            await asyncio.sleep(0.001)
        return self.last_stamp_us is not None and self.last_stamp_us >= until_us

    def close(self) -> None:
        if self.link is not None:
            self.link.close()
            self.link = None

    # ------------------------------------------------------------------ intake
    def on_truth(self, rx: Received) -> None:
        msg = rx.msg
        if msg.get_msgId() != _HIL:
            return
        q = msg.attitude_quaternion
        row = (float(msg.time_usec), float(msg.lat), float(msg.lon), float(msg.alt), q[0], q[1], q[2], q[3],
               float(msg.vx), float(msg.vy), float(msg.vz), rx.mono_s)
        if not all(math.isfinite(v) for v in row) or not any(q):
            self.counters["truth_dropped"] += 1
            return
        self._rows.extend(row)
        self.counters["truth_samples"] += 1

    def on_vehicle(self, rx: Received) -> None:
        """Every message of the vehicle link, before the pilot sees it (cheap: most return at the first test)."""
        msg = rx.msg
        mid = msg.get_msgId()
        if mid == _ATT:
            self._est.append(rx.mono_s)
            self._est.append(msg.time_boot_ms * 1e-3)
        elif mid == m.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN:
            self.origin = (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
        elif mid == m.MAVLINK_MSG_ID_HOME_POSITION:
            self.home = (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3, (msg.x, msg.y, msg.z))

    # ------------------------------------------------------------------ results
    def samples(self) -> np.ndarray:
        return np.frombuffer(self._rows, dtype=np.float64).reshape(-1, len(TRUTH_COLUMNS)).copy()

    def reference(self, samples: np.ndarray) -> GeoReference | None:
        if self.origin is not None:
            return GeoReference(*self.origin, source="GPS_GLOBAL_ORIGIN")
        if self.home is not None:
            lat, lon, alt, local = self.home
            return GeoReference(lat, lon, alt, source="HOME_POSITION", local_ned_m=tuple(float(v) for v in local))
        if len(samples):
            s = samples[0]
            return GeoReference(s[1] * 1e-7, s[2] * 1e-7, s[3] * 1e-3, source="first truth sample")
        return None

    def track(self):
        """The :class:`~quadfo_mav.truth.TruthTrack` of the flight on vehicle time, or None without samples."""
        s = self.samples()
        ref = self.reference(s)
        if ref is None or len(s) < 2:
            return None
        if np.all(s[:, 0] > 0):  # stamped by the vehicle (the bundled SITL)
            t, timing = None, "time_usec"
        else:  # PX4 SIH: time_usec is 0, stamped by arrival on the estimate stream's clock
            e = np.frombuffer(self._est, dtype=np.float64).reshape(-1, 2)
            t, timing = vehicle_time_from_arrival(s[:, 11], e[:, 0], e[:, 1]), "arrival, mapped onto ATTITUDE time_boot_ms"
        tr = truth_track(s, ref, t)
        tr.meta.update(timing=timing, samples_received=int(len(s)), samples_used=int(tr.t_s.size), url=self.url)
        return tr

    def summary(self) -> dict[str, Any]:
        return {"url": self.url, **self.counters, "origin": self.origin is not None, "home": self.home is not None}


def attach_truth(series: TimeSeries, ticks: dict[str, np.ndarray], track, t0_vehicle_s: float) -> TimeSeries:
    """``series`` (scenario time) with the true state at each sample, the truth shifted by the estimate's
    offset at the start (:func:`quadfo_mav.truth.start_offset` over the ticks before the scenario started)."""
    tv = ticks["t_vehicle_s"]
    tp_all, _, _ = at_times(track, tv)
    off = start_offset(tv, ticks["pos_nwu_m"], tp_all, t0_vehicle_s)
    t_vehicle = series.t_s + t0_vehicle_s
    pos, vel, eul = at_times(track, t_vehicle)
    if off is not None:
        pos = pos + off
    meta = {**series.meta, "truth_reference": track.meta.get("reference"), "truth_timing": track.meta.get("timing"),
            "truth_offset_at_start_m": None if off is None else [float(v) for v in off]}
    kw = {k: getattr(series, k) for k in series.__dataclass_fields__ if k != "meta"}
    kw.update(true_pos_nwu_m=pos, true_vel_nwu_m_s=vel, true_euler_rad=eul)
    return TimeSeries(**kw, meta=meta)
