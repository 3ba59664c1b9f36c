"""The asyncio shell of the SITL: links, receive path, the clock (lockstep or free-running), the tlog.

Clock
-----
Physics steps are 1 ms of simulated time (``vehicle.t_us``). Each step: the autopilot computes rotor
commands from the published state, the plant advances, then every link sends what its scheduler says is
due at the new time.

*Free-running* (default): steps follow the monotonic clock at ``speed`` × real time, in batches when the
event loop wakes (every ~1 ms); the physics rate is 1 kHz of simulated time whatever the clients do. If the
host falls more than 100 ms behind, the backlog is dropped (counted ``overrun_ms``) rather than run in a
burst.

*Lockstep* (``lockstep=True``), see docs/sitl.md for the full protocol:

1. Until a client engages, simulated time is frozen at 0; every link gets a HEARTBEAT beacon once per wall
   second (sent with a separate sequence counter and not logged, so the tlog does not depend on how long
   the client took to appear).
2. A peer engages by SET_MESSAGE_INTERVAL(ATTITUDE, P) with P a whole number of milliseconds. It becomes
   *the lockstep client*; the SITL acks the command and publishes the lockstep frame for the current time
   t: the telemetry due at t, then ATTITUDE and LOCAL_POSITION_NED stamped ``time_boot_ms`` = t/1000.
3. A setpoint from the lockstep client whose time field acknowledges t (SET_ATTITUDE_TARGET.time_boot_ms,
   SET_POSITION_TARGET_LOCAL_NED.time_boot_ms == t/1000, SET_ACTUATOR_CONTROL_TARGET.time_usec == t) is
   applied, then physics steps P/1000 times to t + P and the next frame is published. Everything that
   arrives before the ack is applied at t.
4. If no ack comes for ``lockstep_timeout_s`` of wall time, the SITL says so (STATUSTEXT), forgets the
   client and free-runs, so that its failsafes act; a new SET_MESSAGE_INTERVAL(ATTITUDE) or a setpoint
   acknowledging the latest ATTITUDE re-engages.
"""

from __future__ import annotations

import asyncio
import functools
import logging
import math
import time
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Optional

from quadfo_mav.config import load_vehicle
from quadfo_mav.mavlink import px4
from quadfo_mav.mavlink.codec import DROP_KINDS, Codec
from quadfo_mav.mavlink.codec import mavlink2 as m
from quadfo_mav.mavlink.link import Link, open_link
from quadfo_mav.mavlink.tlog import TlogWriter
from quadfo_mav.model import VehicleParams

from . import params as P
from .autopilot import OFFBOARD, Autopilot
from .dispatch import Dispatcher
from .telemetry import LOCKSTEP_EPOCH_US, STREAMABLE, Builders, Scheduler
from .vehicle import DT_US, Noise, SimVehicle

log = logging.getLogger("sitl")

from . import DEFAULT_LINKS
LOCKSTEP_MSGS = ("ATTITUDE", "LOCAL_POSITION_NED")
PEER_TIMEOUT_S = 5.0


@dataclass
class SitlOptions:
    links: tuple = DEFAULT_LINKS
    vehicle: Optional[VehicleParams] = None
    scenario: Optional[str] = None  # name or path; its disturbances act on the vehicle
    dist_start: str = "offboard"  # disturbance time origin: 'boot' | 'armed' | 'offboard' (first entry)
    lockstep: bool = False
    speed: float = 1.0
    tlog: Optional[str] = None
    seed: int = 0
    params: dict = field(default_factory=dict)
    signing_key: Optional[bytes] = None
    lockstep_timeout_s: float = 5.0
    status_interval_s: float = 10.0  # STATUSTEXT with drop counters, at most this often (simulated s)
    accept_mavlink1: bool = False
    truth_links: tuple = ()
    """Links that get only HIL_STATE_QUATERNION of the true state, at ``truth_rate_hz`` (``quadfo-sitl`` sends it to
    127.0.0.1:19410, as PX4 SIH does); an observer's channel, left out of the tlog."""
    truth_rate_hz: float = 100.0
    sensors: Optional[object] = None
    """A :class:`quadfo_mav.sensing.SensorConfig`; its profile decides what is published (None or ``perfect``: the
    true state, with the SIM_*_NOISE white noise if set). Seeded by ``seed``."""


class LinkState:
    """One link of the vehicle: its scheduler, its peers, its beacon codec."""

    def __init__(self, sitl: "Sitl", link: Link, index: int) -> None:
        self.sitl = sitl
        self.link = link
        self.index = index
        self.sched = Scheduler(sitl.default_rates())
        self.peers: dict[tuple, dict] = {}
        self.beacon = Codec(sitl.sysid, sitl.compid)
        if sitl.opts.signing_key is not None:
            self.beacon.setup_signing(sitl.opts.signing_key, sign_outgoing=True)

    def send(self, msg) -> None:
        self.link.send(msg)

    def __repr__(self) -> str:
        return f"<link {self.index} {self.link.url}>"


class Sitl:
    sysid = px4.SYSTEM_ID
    compid = px4.AUTOPILOT_COMPONENT_ID

    def __init__(self, opts: SitlOptions) -> None:
        self.opts = opts
        base = opts.vehicle if opts.vehicle is not None else load_vehicle()
        self.base_vehicle = base
        self.params = P.ParamTable(base, opts.params)
        vparams = self.params.vehicle(base)
        dist = None
        if opts.scenario:
            from quadfo_mav.scenario import load_scenario  # the scenario module owns the disturbance profiles

            dist = load_scenario(opts.scenario).disturbance_array
        g = self.params
        sensing = None
        if opts.sensors is not None and opts.sensors.profile != "perfect":
            from quadfo_mav.sensing.regime import SensedState

            sensing = SensedState(opts.sensors, opts.seed, vparams.gravity_m_s2)
        self.vehicle = SimVehicle(vparams, seed=opts.seed, noise=self._noise(), disturbance=dist,
                                  dist_scale=g["SIM_DIST_SCALE"], sensing=sensing)
        self.vehicle.battery_drain_s = g["SIM_BAT_DRAIN"]
        self.vehicle.battery_min = g["SIM_BAT_MIN_PCT"] / 100.0
        if opts.dist_start == "boot":
            self.vehicle.start_disturbance()
        self.autopilot = Autopilot(self.params, vparams)
        self.autopilot.battery_remaining = lambda: self.vehicle.battery_remaining
        self.builders = Builders(self)
        self.dispatcher = Dispatcher(self)
        self.counters: Counter = Counter()  # SITL-level counters (setpoints, acks, targets...)
        self.links: list[LinkState] = []
        self.truth_links: list[Link] = []
        self._truth_iv_us = max(DT_US, int(round(1e6 / opts.truth_rate_hz))) if opts.truth_rate_hz > 0 else 0
        self._truth_due_us = 0 if opts.truth_links and self._truth_iv_us else 1 << 62
        self.statustexts: deque = deque(maxlen=1000)  # (t_us, severity, text) of everything said
        self._text_id = 0  # STATUSTEXT.id of the last chunked (longer than 50 bytes) text
        self.tlog: Optional[TlogWriter] = None
        self.epoch_us = LOCKSTEP_EPOCH_US if opts.lockstep else int(time.time() * 1e6)
        self.params.on_change(self._on_param)
        self._stop: Optional[asyncio.Event] = None
        self._frame_due = False
        self._wake: Optional[asyncio.Event] = None
        self._emitted_t0 = False
        # lockstep
        self.ls: Optional[LinkState] = None
        self.ls_ids: Optional[tuple] = None
        self.ls_period_us = 0
        self.ls_state = "idle" if opts.lockstep else "off"  # off | idle | pending | engaged | lost
        self.ls_frame_t_us: Optional[int] = None
        self.ls_last_ack_mono = 0.0
        self.ls_last_att_t_us: Optional[int] = None
        self.ls_periods = 0
        self.ls_busy_s = 0.0  # time spent advancing (for the cost measurement)
        # free-run
        self._fr_ref: Optional[tuple[float, int]] = None
        self._busy_s = 0.0
        self._busy_window = (time.monotonic(), 0.0)
        self._load = 0
        self._last_status_t_us = 0
        self._status_interval_us = int(opts.status_interval_s * 1e6)
        self._last_status_counts: dict = {}
        self._last_beacon = 0.0
        self._stop_at_us: Optional[int] = None
        self.started_mono = 0.0

    # ================================================================== setup
    def _noise(self) -> Noise:
        g = self.params
        return Noise(g["SIM_POS_NOISE"], g["SIM_VEL_NOISE"], g["SIM_ATT_NOISE"], g["SIM_GYRO_NOISE"])

    def default_rates(self) -> dict[str, float]:
        return {name: self.params[pname] for name, (pname, _) in P.STREAM_RATE_PARAMS.items()}

    def _on_param(self, name: str, value: float) -> None:
        v = self.vehicle
        if name in P.VEHICLE_PARAMS:
            vp = self.params.vehicle(self.base_vehicle)
            v.set_params(vp)
            self.autopilot.set_vehicle(vp)
        elif name.startswith("SIM_") and name.endswith("_NOISE"):
            v.noise = self._noise()
        elif name == "SIM_DIST_SCALE":
            v.dist_scale = value
        elif name == "SIM_BAT_DRAIN":
            v.battery_drain_s = value
        elif name == "SIM_BAT_MIN_PCT":
            v.battery_min = value / 100.0
        else:
            for msg, (pname, _) in P.STREAM_RATE_PARAMS.items():
                if pname == name:
                    for ls in self.links:
                        ls.sched.set_default(msg, value, v.t_us)

    async def start(self) -> None:
        """Open the links (raises LinkError / ValueError with one clear line) and the tlog."""
        self._stop = asyncio.Event()
        self._wake = asyncio.Event()
        if self.opts.tlog:
            self.tlog = TlogWriter(self.opts.tlog)
        try:
            for i, url in enumerate(self.opts.links):
                codec = Codec(self.sysid, self.compid, accept_mavlink1=self.opts.accept_mavlink1)
                if self.opts.signing_key is not None:
                    codec.setup_signing(self.opts.signing_key, sign_outgoing=True)
                link = await open_link(url, codec=codec, tlog=self.tlog)
                link.batching = True
                ls = LinkState(self, link, i)
                link.set_handler(functools.partial(self._on_rx, ls))  # no Python frame of its own per message
                self.links.append(ls)
            for url in self.opts.truth_links:
                tl = await open_link(url, codec=Codec(self.sysid, self.compid))
                tl.batching = True
                self.truth_links.append(tl)
        except BaseException:
            await self.aclose()
            raise
        self.started_mono = time.monotonic()
        log.info("SITL up: %s, %s", ", ".join(f"{ls.link.url} (local {ls.link.local_address})" for ls in self.links),
                 "lockstep" if self.opts.lockstep else f"free-running at {self.opts.speed:g}x")

    def request_stop(self) -> None:
        if self._stop is not None:
            self._stop.set()

    async def aclose(self) -> None:
        for ls in self.links:
            try:
                ls.link.flush()
            except Exception:
                pass
            ls.link.close()
        for tl in self.truth_links:
            try:
                tl.flush()
            except Exception:
                pass
            tl.close()
        if self.tlog is not None:
            self.tlog.close()

    # ================================================================== receive path
    def _on_rx(self, ls: LinkState, rx) -> None:
        t0 = time.perf_counter()
        self.dispatcher.handle(ls, rx)
        if self._frame_due:
            self._frame_due = False
            self._publish_frame()
        for l in self.links:
            l.link.flush()
        self._busy_s += time.perf_counter() - t0

    def peer_heartbeat(self, ls: LinkState, src: tuple, msg, rx) -> None:
        known = src in ls.peers
        ls.peers[src] = {"type": msg.type, "autopilot": msg.autopilot, "wall": rx.mono_s, "t_us": self.vehicle.t_us}
        if not known:
            log.info("peer %d/%d (MAV_TYPE %d) on %s", src[0], src[1], msg.type, ls.link.url)

    def connected_peers(self) -> list[tuple]:
        now = time.monotonic()
        return [(ls.index, src) for ls in self.links for src, p in ls.peers.items() if now - p["wall"] < PEER_TIMEOUT_S]

    def say(self, sev: int, text: str) -> None:
        self.autopilot.say(sev, text)
        self.flush_events()

    def flush_events(self) -> None:
        ev = self.autopilot.events
        if not ev:
            return
        for sev, text in ev:
            log.info("STATUSTEXT %d: %s", sev, text)
            self.statustexts.append((self.vehicle.t_us, sev, text))
            raw = text.encode('ascii', 'replace')
            if len(raw) <= 50:
                self.broadcast(m.MAVLink_statustext_message(sev, raw, 0, 0))
                continue
            # longer than one STATUSTEXT: MAVLink 2 chunks (id != 0, chunk_seq 0..), as PX4 sends them; a
            # chunk shorter than 50 bytes (NUL-padded) ends the text, so a full last chunk gets an empty one
            self._text_id = self._text_id % 0xFFFF + 1
            chunks = [raw[k:k + 50] for k in range(0, len(raw), 50)]
            if len(chunks[-1]) == 50:
                chunks.append(b"")
            for seq, chunk in enumerate(chunks):
                self.broadcast(m.MAVLink_statustext_message(sev, chunk, self._text_id, seq))
        ev.clear()

    def broadcast(self, msg) -> None:
        for ls in self.links:
            ls.link.send(msg)

    # ================================================================== telemetry rates / lockstep setup
    def set_message_interval(self, ls: LinkState, src: tuple, msgid_f: float, interval_f: float) -> int:
        if not (math.isfinite(msgid_f) and msgid_f == int(msgid_f) and 0 <= msgid_f <= 0xFFFFFF):
            return px4.MAV_RESULT_DENIED
        if not math.isfinite(interval_f) or interval_f < -1 or interval_f > 100e6:
            return px4.MAV_RESULT_DENIED
        name = self.builders.by_id.get(int(msgid_f))
        if name is None or name not in STREAMABLE:
            return px4.MAV_RESULT_UNSUPPORTED
        t = self.vehicle.t_us
        if self.opts.lockstep and name == "ATTITUDE":
            is_client = self.ls is ls and self.ls_ids == src
            if interval_f > 0:
                if interval_f % 1000 or not 1000 <= interval_f <= 1_000_000:
                    self.say(px4.MAV_SEVERITY_WARNING, "lockstep: ATTITUDE interval must be whole ms")
                    return px4.MAV_RESULT_DENIED
                if self.ls is None or is_client or self.ls_state in ("idle", "lost"):
                    ls.sched.set_interval(name, interval_f, t)
                    self._lockstep_claim(ls, src, int(interval_f))
                    return px4.MAV_RESULT_ACCEPTED
            elif is_client:
                ls.sched.set_interval(name, interval_f, t)
                self._lockstep_release("lockstep: client stopped ATTITUDE")
                return px4.MAV_RESULT_ACCEPTED
        if self.ls is ls and name in LOCKSTEP_MSGS and self.ls_state in ("pending", "engaged"):
            ls.sched.set_interval(name, interval_f, t)  # remembered; the frame carries it meanwhile
            ls.sched.excluded.update(LOCKSTEP_MSGS)
            return px4.MAV_RESULT_ACCEPTED
        ls.sched.set_interval(name, interval_f, t)
        return px4.MAV_RESULT_ACCEPTED

    def _lockstep_claim(self, ls: LinkState, src: tuple, period_us: int) -> None:
        if self.ls is not None and self.ls is not ls:
            self.ls.sched.excluded.difference_update(LOCKSTEP_MSGS)
        self.ls, self.ls_ids, self.ls_period_us = ls, src, period_us
        ls.sched.excluded.update(LOCKSTEP_MSGS)
        if self.ls_state in ("idle", "lost", "off"):
            self.ls_state = "pending"
            self._fr_ref = None
            self.ls_last_ack_mono = time.monotonic()
            log.info("lockstep: client %d/%d on %s, period %d us", src[0], src[1], ls.link.url, period_us)
            self._frame_due = True  # published after the COMMAND_ACK
        self._kick()

    def _lockstep_release(self, reason: str) -> None:
        if self.ls is not None:
            self.ls.sched.excluded.difference_update(LOCKSTEP_MSGS)
        engaged = self.ls_state == "engaged"
        self.ls = None
        self.ls_ids = None
        self.ls_state = "lost" if engaged else "idle"
        self._fr_ref = None
        self.say(px4.MAV_SEVERITY_WARNING, reason)
        self._kick()

    def _kick(self) -> None:
        if self._wake is not None:
            self._wake.set()

    def setpoint_received(self, ls: LinkState, src: tuple, t_field_us: int) -> None:
        """Called by the dispatcher after any accepted-or-rejected setpoint (its time field in µs)."""
        if self.ls_state == "off":
            return
        if self.ls is ls and self.ls_ids == src and self.ls_state in ("pending", "engaged"):
            if t_field_us == self.ls_frame_t_us:
                self.ls_state = "engaged"
                self.ls_last_ack_mono = time.monotonic()
                self._advance()
            else:
                self.counters["lockstep_stale_ack"] += 1
        elif self.ls_state == "lost" and t_field_us == self.ls_last_att_t_us and self.ls_last_att_t_us is not None:
            self.ls, self.ls_ids = ls, src
            ls.sched.excluded.update(LOCKSTEP_MSGS)
            self.ls_state = "engaged"
            self.ls_last_ack_mono = time.monotonic()
            self.say(px4.MAV_SEVERITY_INFO, "lockstep: client back")
            self._frame_due = True

    # ================================================================== stepping
    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps right now (tests, scripts; no clock involved)."""
        if not self._emitted_t0:
            self._emit_due()
        self._steps(n)
        for ls in self.links:
            ls.link.flush()

    def _pub_state(self):
        return self.vehicle.published().state

    def _steps(self, n: int) -> None:
        """``n`` physics steps, each: autopilot, plant, the telemetry due on every link, events, status.

        One loop for the steps of a lockstep period (lookups hoisted out of it: this is the SITL's hot path),
        with the time of the next status report and whether the disturbance still waits for its start known
        once (only the report itself and the start change them).
        """
        v = self.vehicle
        ap = self.autopilot
        links = self.links
        get_state = self._pub_state
        dist_waits = v.dist_t0_us is None and v.disturbance is not None
        status_at = self._last_status_t_us + self._status_interval_us
        for _ in range(n):
            x = v.x
            omega = ap.update(v.t_us, get_state, x[10] <= 0.0 and x[11] <= 0.0, x[10])  # = plant.on_ground
            v.armed = ap.armed
            if dist_waits:
                if (self.opts.dist_start == "offboard" and ap.mode == OFFBOARD) or (self.opts.dist_start == "armed" and ap.armed):
                    v.start_disturbance()
                    dist_waits = False
            v.step(omega)
            t = v.t_us
            for ls in links:
                if t >= ls.sched.next_any:  # something is due on a link (checked here: most steps send nothing)
                    self._emit_due()
                    break
            if t >= self._truth_due_us:
                self._send_truth()
            if ap.events:
                self.flush_events()
            if t >= status_at:
                self._status_report()
                status_at = self._last_status_t_us + self._status_interval_us

    def _send_truth(self) -> None:
        msg = self.builders.hil_state_quaternion()
        for tl in self.truth_links:
            tl.send(msg)
            tl.flush()
        self._truth_due_us += self._truth_iv_us
        if self._truth_due_us <= self.vehicle.t_us:
            self._truth_due_us = self.vehicle.t_us + self._truth_iv_us

    def _emit_due(self) -> None:
        t = self.vehicle.t_us
        cache: dict = {}
        by_name = self.builders.by_name
        ls_link = self.ls
        for ls in self.links:
            names = ls.sched.due(t)
            if not names:
                continue
            for n in names:
                msg = cache.get(n)
                if msg is None:
                    msg = cache[n] = by_name[n]()
                ls.link.send(msg)
                if n == "ATTITUDE" and ls is ls_link:
                    self.ls_last_att_t_us = t
        self._emitted_t0 = True

    def _publish_frame(self) -> None:
        if not self._emitted_t0:
            self._emit_due()
        link = self.ls.link
        b = self.builders
        link.send(b.attitude())
        link.send(b.local_position_ned())
        self.ls_frame_t_us = self.ls_last_att_t_us = self.vehicle.t_us
        for l in self.links:
            l.link.flush()

    def _advance(self) -> None:
        t0 = time.perf_counter()
        self._steps(self.ls_period_us // DT_US)
        self.ls_periods += 1
        if self._stop_at_us is not None and self.vehicle.t_us >= self._stop_at_us:
            for l in self.links:
                l.link.flush()
            self.request_stop()
        else:
            self._publish_frame()
        dt = time.perf_counter() - t0
        self.ls_busy_s += dt
        self._busy_s += dt

    def _frozen(self) -> bool:
        return self.ls_state in ("idle", "pending", "engaged")

    def _free_run_slice(self) -> float:
        """Run the steps that are due by the wall clock; return seconds until the next one."""
        speed = self.opts.speed
        now = time.monotonic()
        if self._fr_ref is None:
            self._fr_ref = (now, self.vehicle.t_us)
        w0, s0 = self._fr_ref
        target = s0 + (now - w0) * speed * 1e6
        behind = target - self.vehicle.t_us
        if behind > 100_000:
            skip = int(behind - 1000)
            self.counters["overrun_ms"] += skip // 1000
            self._fr_ref = (now, self.vehicle.t_us)
            target = self.vehicle.t_us + 1000
        t0 = time.perf_counter()
        n = 0
        while self.vehicle.t_us + DT_US <= target:
            try:
                self._steps(1)
            except Exception:  # never let one bad step stop the vehicle's clock
                self.counters["step_error"] += 1
                if self.counters["step_error"] == 1:
                    log.exception("SITL step failed (further failures only counted)")
                self.vehicle.t_us += DT_US
            n += 1
            if self._stop_at_us is not None and self.vehicle.t_us >= self._stop_at_us:
                self.request_stop()
                break
        if not self._emitted_t0:
            self._emit_due()
        for ls in self.links:
            ls.link.flush()
        self._busy_s += time.perf_counter() - t0
        return max(0.0, (self.vehicle.t_us + DT_US - target) / (speed * 1e6))

    def load_permille(self) -> int:
        """SYS_STATUS.load: busy fraction of the wall clock (0 in lockstep: it would break repeatability)."""
        return 0 if self.opts.lockstep else self._load

    def _update_load(self) -> None:
        now = time.monotonic()
        w0, b0 = self._busy_window
        if now - w0 >= 1.0:
            self._load = min(1000, int(1000 * (self._busy_s - b0) / (now - w0)))
            self._busy_window = (now, self._busy_s)

    # ================================================================== main loop
    async def run(self, sim_duration_s: Optional[float] = None) -> None:
        """Run until :meth:`request_stop` (or ``sim_duration_s`` of simulated time)."""
        if self._stop is None:
            await self.start()
        if sim_duration_s is not None:
            self._stop_at_us = self.vehicle.t_us + int(sim_duration_s * 1e6)
        stop, wake = self._stop, self._wake
        loop = asyncio.get_running_loop()
        while not stop.is_set():
            self._update_load()
            if self._frozen():
                self._lockstep_housekeeping()
                # until kicked, at most 50 ms: a timer that sets the event costs a third of wait_for (no task,
                # no cancellation), and this wakes every 50 ms of wall time however fast the clients are
                wake.clear()
                timer = loop.call_later(0.05, wake.set)
                try:
                    await wake.wait()
                finally:
                    timer.cancel()
                continue
            delay = self._free_run_slice()
            if delay > 0:
                await asyncio.sleep(delay)
            else:
                await asyncio.sleep(0)

    def _lockstep_housekeeping(self) -> None:
        now = time.monotonic()
        if self.ls_state in ("idle", "pending") and now - self._last_beacon >= 1.0:
            self._last_beacon = now
            hb = self.builders.heartbeat()
            for ls in self.links:
                if ls is self.ls:
                    continue
                ls.link.send_frame(ls.beacon.encode(hb))
                ls.link.flush()  # links batch until a period ends, and while frozen no period ends
        if self.ls_state in ("pending", "engaged") and now - self.ls_last_ack_mono > self.opts.lockstep_timeout_s:
            self.counters["lockstep_timeouts"] += 1
            self._lockstep_release(f"lockstep: no answer for {self.opts.lockstep_timeout_s:g}s, free-running")

    # ================================================================== reporting
    def drop_count(self) -> int:
        n = 0
        for ls in self.links:
            c = ls.link.counters
            n += sum(c[k] for k in DROP_KINDS)
        return n

    def rx_count(self) -> int:
        return sum(ls.link.counters["rx_frames"] for ls in self.links)

    def drop_summary(self) -> dict[str, int]:
        out: Counter = Counter()
        for ls in self.links:
            for k in DROP_KINDS:
                if ls.link.counters[k]:
                    out[k] += ls.link.counters[k]
        for k, v in self.counters.items():
            if v and (k.startswith("setpoint_") and k not in ("setpoint_ok", "setpoint_not_live")
                      or k in ("wrong_target", "handler_error", "param_rejected")):
                out[k] += v
        for k, v in self.vehicle.counters.items():
            out[k] += v
        return dict(out)

    def _status_report(self) -> None:
        self._last_status_t_us = self.vehicle.t_us
        d = self.drop_summary()
        if d and d != self._last_status_counts:
            self._last_status_counts = d
            # one STATUSTEXT holds 50 characters: split the report over as many as needed, each readable
            # alone ("rx drops 1/2: ...", never a k=v cut in two; a lone item too long goes out chunked)
            items = [f"{k}={v}" for k, v in sorted(d.items())]
            lines: list[list[str]] = [[]]
            for it in items:
                if lines[-1] and len(" ".join(lines[-1] + [it])) > 50 - len("rx drops 99/99: "):
                    lines.append([])
                lines[-1].append(it)
            for n, line in enumerate(lines, 1):
                head = "rx drops: " if len(lines) == 1 else f"rx drops {n}/{len(lines)}: "
                self.say(px4.MAV_SEVERITY_NOTICE, head + " ".join(line))

    def battery(self) -> tuple[float, float, float]:
        v = self.vehicle
        cells = int(self.params["BAT1_N_CELLS"])
        rem = v.battery_remaining
        volt = cells * (3.5 + 0.7 * rem)
        if self.autopilot.armed:
            ratio = max(0.0, v.thrust_n() / v.params.weight_n)
            cur = 0.5 + 15.0 * ratio ** 1.5
        else:
            cur = 0.3
        return volt, cur, rem

    def battery_used_mah(self) -> float:
        return (1.0 - self.vehicle.battery_remaining) * self.params["BAT1_CAPACITY"]

    def summary(self) -> str:
        """One line for the log on exit: simulated time, periods, drops by kind, signing counts."""
        d = self.drop_summary()
        parts = [f"t={self.vehicle.t_us / 1e6:.3f}s", f"mode={self.autopilot.mode_name}",
                 f"armed={int(self.autopilot.armed)}"]
        if self.opts.lockstep:
            parts.append(f"lockstep_periods={self.ls_periods}")
        parts.append("drops: " + (" ".join(f"{k}={v}" for k, v in sorted(d.items())) or "none"))
        if self.opts.signing_key is not None:
            sig: Counter = Counter()
            for ls in self.links:
                sig.update(ls.link.codec.signing_counters())
            parts.append("signing: " + " ".join(f"{k}={v}" for k, v in sig.items()))
        return " ".join(parts)


# ====================================================================== benchmark
def measure_lockstep_cost(periods: int = 2500, period_us: int = 4000, mode: str = "actuator",
                          telemetry: str = "default", client: str = "process") -> dict:
    """Measure the SITL side of a lockstep loop over real UDP on loopback.

    A minimal client in another process (``client='process'``; ``'inline'`` runs it in this event loop)
    engages lockstep with ATTITUDE every ``period_us``, arms, switches to OFFBOARD and answers every frame
    with a setpoint (``mode``: 'actuator' = SET_ACTUATOR_CONTROL_TARGET at hover, 'attitude' =
    SET_ATTITUDE_TARGET level at hover thrust). ``telemetry``: 'default' keeps PX4's onboard rates on the
    link, 'lockstep' turns every other stream off.

    Returns per-period costs in µs: ``sitl_cpu_us`` (CPU time of this process per period: codec, physics,
    autopilot, telemetry, asyncio and socket I/O — the SITL side, since the client runs elsewhere),
    ``advance_us`` (time inside the stepping + publishing code), ``wall_us`` (loop period including the
    client), and ``realtime_factor``.
    """
    import multiprocessing as mp

    from quadfo_mav.bench import sitl_client as bench_client

    async def main() -> dict:
        opts = SitlOptions(links=("udpin:127.0.0.1:0",), lockstep=True, lockstep_timeout_s=10.0,
                           params={"COM_DISARM_PRFLT": -1.0})
        sitl = Sitl(opts)
        await sitl.start()
        port = sitl.links[0].link.local_address[1]
        runner = asyncio.create_task(sitl.run())
        ctx = mp.get_context("spawn")
        if client == "process":
            proc = ctx.Process(target=bench_client.run_in_process, args=(port, periods, period_us, mode, telemetry),
                               daemon=True)
            proc.start()
        else:
            proc = None
            loop = asyncio.get_running_loop()
            fut = loop.run_in_executor(None, bench_client.run, port, periods, period_us, mode, telemetry)
        # wait for engagement + warm-up
        t_end = time.monotonic() + 60
        while sitl.ls_periods < 200 and time.monotonic() < t_end:
            await asyncio.sleep(0.01)
        p0, c0, b0, w0 = sitl.ls_periods, time.process_time(), sitl.ls_busy_s, time.perf_counter()
        target = p0 + max(1, periods - 400)
        while sitl.ls_periods < target and time.monotonic() < t_end:
            await asyncio.sleep(0.01)
        p1, c1, b1, w1 = sitl.ls_periods, time.process_time(), sitl.ls_busy_s, time.perf_counter()
        n = max(1, p1 - p0)
        if proc is not None:
            proc.terminate()  # done measuring: do not wait for the client to notice
            proc.join(2)
        else:
            # let the client answer its last frames and return (stopping the SITL first would leave it
            # blocked in recvfrom until its socket timeout)
            try:
                await asyncio.wait_for(fut, 6)
            except Exception:
                pass
        sitl.request_stop()
        await runner
        await sitl.aclose()
        return {
            "periods": n,
            "period_us": period_us,
            "mode": mode,
            "telemetry": telemetry,
            "sitl_cpu_us": 1e6 * (c1 - c0) / n,
            "advance_us": 1e6 * (b1 - b0) / n,
            "wall_us": 1e6 * (w1 - w0) / n,
            "realtime_factor": period_us * 1e-6 * n / max(1e-9, w1 - w0),
            "sim_t_s": sitl.vehicle.t_us / 1e6,
            "mode_at_end": sitl.autopilot.mode_name,
        }

    return asyncio.run(main())


def measure_period_breakdown(periods: int = 2000, period_us: int = 4000, mode: str = "actuator",
                             reps: int = 5, scenario: Optional[str] = None) -> dict:
    """In-process cost of one lockstep period, without sockets (best of ``reps``, µs; CPU-bound loops timed
    with ``perf_counter``, the clock of ``ls_busy_s``, so that the intake is the difference of one clock).

    Each period is what a flight's period costs the SITL: the setpoint datagram handed to the link as a
    socket would (decode, dispatch, validation, the lockstep ack), the physics steps with the autopilot
    and the schedulers, and the frame (ATTITUDE, LOCAL_POSITION_NED) built, encoded and flushed to a
    transport that drops it; only the two socket calls are missing. The link carries no other stream.

    ``period_us_total``: all of it; ``advance_us``: from the ack to the flushed frame (``Sitl._advance``,
    the span a flight's ``ls_busy_s`` measures); ``intake_us`` = total − advance: datagram to ack;
    ``plant_us``: the plant's RK4 steps alone (``quadfo_mav/plant.py``); ``sitl_overhead_us`` = total −
    plant; ``decode_us``: decoding the setpoint datagram. ``mode`` as in :func:`measure_lockstep_cost`;
    ``scenario`` (a name or file): its disturbance acts from the start, as in a flight (None: none).
    """
    from quadfo_mav.mavlink.link import UdpLink, parse_url

    class _DropTransport:
        def sendto(self, data, addr) -> None:
            pass

    steps = period_us // DT_US
    s = Sitl(SitlOptions(links=(), lockstep=True, scenario=scenario, dist_start="boot",
                         params={"COM_DISARM_PRFLT": -1.0}))
    url = "udpin:127.0.0.1:0"
    link = UdpLink(url, parse_url(url), Codec(s.sysid, s.compid), None, 4096)
    link.transport, link.batching = _DropTransport(), True
    ls = LinkState(s, link, 0)
    link.set_handler(functools.partial(s._on_rx, ls))
    s.links.append(ls)
    for name in STREAMABLE:
        ls.sched.set_interval(name, -1, 0)
    ap = s.autopilot
    ap.arm(force=True)
    peer = Codec(255, 190)
    addr = ("127.0.0.1", 14540)
    if mode == "actuator":
        ap.actuator_setpoint(0, 0, (0.0, 0.0, 0.0, 0.5))
        setpoint = lambda t: peer.mav.set_actuator_control_target_encode(t, 0, 1, 1, [0, 0, 0, 0.5, 0, 0, 0, 0])
    else:
        ap.attitude_setpoint(0, 7, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.5, (0.0, 0.0, 0.0))
        setpoint = lambda t: peer.mav.set_attitude_target_encode(t // 1000, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.5)
    ap.set_mode(px4.MAIN_OFFBOARD, 0)
    link._on_data(peer.encode(peer.mav.command_long_encode(1, 1, px4.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                           m.MAVLINK_MSG_ID_ATTITUDE, period_us, 0, 0, 0, 0, 0)), addr)

    total = advance = float("inf")
    for _ in range(reps):
        t = s.ls_frame_t_us
        frames = [peer.encode(setpoint(t + k * period_us)) for k in range(periods)]
        p0, b0 = s.ls_periods, s.ls_busy_s
        t0 = time.perf_counter()
        for f in frames:
            link._on_data(f, addr)
        dt = time.perf_counter() - t0
        if s.ls_periods - p0 != periods:
            raise RuntimeError(f"lockstep did not advance every period (state {s.ls_state})")
        if dt < total * periods:
            total, advance = dt / periods, (s.ls_busy_s - b0) / periods

    def best(fn, n):
        out = float("inf")
        for _ in range(reps):
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            out = min(out, (time.perf_counter() - t0) / n)
        return out * 1e6

    plant, x = s.vehicle.plant, s.vehicle.x
    w = s.vehicle.omega_cmd
    d = (0.0,) * 6
    plant_us = best(lambda: [plant.step(x, w, d, DT_US * 1e-6) for _ in range(steps)], periods)
    frame = peer.encode(setpoint(0))
    rx = Codec(1, 1)
    decode_us = best(lambda: rx.decode(frame), periods)
    total, advance = total * 1e6, advance * 1e6
    return {"mode": mode, "scenario": scenario, "period_us_total": total, "advance_us": advance,
            "intake_us": total - advance, "plant_us": plant_us, "sitl_overhead_us": total - plant_us,
            "decode_us": decode_us, "steps_per_period": steps}
