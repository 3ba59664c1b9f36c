"""One ``quadfo-mav --connect`` flight against PX4 SIH, started for it, with its outcome measured.

::

    res = await fly_px4(workdir, "pttsmm", speed_factor=4)              # the paper scenario, attitude output
    res.rc, res.landed, res.disarmed, res.landing, res.rmse_cm, res.rmse_cm_10_50
    res = await fly_px4(workdir, "pid", to_vehicle=Impairment(delay_s=0.005), during=cut_after(8.0, "to_vehicle"))

Each flight has a PX4 of its own (:class:`~quadfo_mav.testing.autopilots.Px4Sih`, ~2 s to start), so no
flight inherits another's drifted EKF2 or parameters. Without impairments the client talks to PX4 directly
(``udpin:127.0.0.1:14540``); with them, or with ``during``, an :class:`~.impair.ImpairmentRelay` takes PX4's
companion port (14540) and forwards to PX4's 14580, and the client sends to the relay. Relay delays are wall
clock: at ``PX4_SIM_SPEED_FACTOR`` k they are k times longer in vehicle time.

What is measured, from the client's tlog (vehicle messages as received) and from SIH's ground truth
(HIL_STATE_QUATERNION on UDP 19410, which this module listens to):

- ``landed``: PX4's EXTENDED_SYS_STATE said ON_GROUND after the client's LAND command; ``disarmed``: the last
  PX4 HEARTBEAT in the tlog is disarmed, or PX4's console logged a disarm after the arming;
- :class:`Landing`: from the LAND command to the first ON_GROUND, the largest horizontal distance the vehicle
  moved from where it was at the command, on the estimate (LOCAL_POSITION_NED) and on the truth (braking
  included), how far the truth slid once within ``NEAR_GROUND_M`` of the ground, and how far it climbed above
  its height at the command (a bounce or a climb-back);
- tracking RMSE (cm) on the estimate, whole flight (``metrics.json``) and 10-50 s of scenario time
  (``ticks.npz``);
- over scenario time 0-50 s (:func:`truth_window`): tracking RMSE on the estimate, on the truth, and EKF2's own
  error (estimate − truth), the truth put on vehicle time through the tlog's ATTITUDE (arrival, ``time_boot_ms``)
  pairs and shifted by the estimate's offset at the start (:mod:`quadfo_mav.truth`, as ``fly --truth`` does);
- ground contacts in flight on the truth: the vehicle within ``CONTACT_HEIGHT_M`` of its height at the start,
  after ``CONTACT_FROM_S`` of scenario time (the takeoff) and before the hand-over to PX4's LAND. EKF2's height
  can be a metre off, and PX4's land detector does not see a vehicle that sits on the ground under a companion's
  attitude setpoints (thrust above its low-thrust threshold).
"""
from __future__ import annotations

import asyncio
import contextlib
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Awaitable, Callable, Optional

import numpy as np

from quadfo_mav.mavlink import px4
from quadfo_mav.mavlink.codec import Codec
from quadfo_mav.mavlink.tlog import read_tlog
from quadfo_mav.offboard.priority import realtime

from .autopilots import Px4Sih
from .e2e import console
from .impair import Impairment, ImpairmentRelay

VEHICLE = (1, 1)
TRUTH_PORT = 19410
NEAR_GROUND_M = 0.2
# A clean landing (tests/test_px4_sih.py, quadfo-mav campaign-px4). PX4's LAND holds its *estimated* position:
# EKF2's horizontal error wanders 0.2-0.5 m/s during the descent (the truth moved as much in AUTO.LOITER, tried
# as a brake before the LAND), and 0.03-0.45 m of truth movement over the last 0.2 m was measured; 0.6 m keeps a
# third of margin and still fails a vehicle that flies on at the ground, as PTTSMM did in issue 11 (2 m).
LANDING_SLIDE_M = 0.6
GROUND_SLIDE_M = 0.05
"""Truth movement once PX4 says ON_GROUND: none (0.00 m in every flight measured)."""
LANDING_CLIMB_M = 0.2
"""Truth climb above the height at the LAND command (a bounce or a climb-back; 0.00-0.04 m measured)."""
CONTACT_HEIGHT_M = 0.05
"""A truth sample at most this high above the truth at the start is on the ground (SIH freezes a grounded vehicle
at 0.06-0.09 m *below* its start height)."""
CONTACT_MAX_S = 0.5
"""A clean flight spends at most this long (vehicle time) on the ground in flight, on the truth: with EKF2's height
24 of 30 flights sat there up to 12 s (docs/offboard.md) while every other check passed; the barometer height
source (``estimate.height_source: baro``) took it to 0 s in all 30 flights measured."""
CONTACT_FROM_S = 5.0
"""Ground contacts are counted from this scenario time (after the takeoff: liftoff and the 3 s ramp)."""
WINDOW_S = (0.0, 50.0)
"""Scenario time of the tracking and estimation figures on the truth: the paper scenario up to the hand-over."""
_EARTH_M_PER_DEG = 6371000.0 * math.pi / 180.0


@dataclass
class Landing:
    """The vehicle from our LAND command (or failsafe land) to its first ON_GROUND."""

    commanded_s: Optional[float] = None
    """tlog time (s, UNIX) of the LAND command."""
    on_ground_s: Optional[float] = None
    """tlog time of the first EXTENDED_SYS_STATE ON_GROUND after it."""
    drift_estimate_m: float = math.nan
    """Largest horizontal distance from the position at the command, on LOCAL_POSITION_NED."""
    drift_truth_m: float = math.nan
    """The same on SIH's truth (HIL_STATE_QUATERNION), up to the end of the flight."""
    climb_truth_m: float = math.nan
    """Highest truth altitude after the command above the altitude at the command (> 0: it climbed)."""
    slide_truth_m: float = math.nan
    """Sliding near the ground: the largest horizontal truth distance, after the command, from where the vehicle
    first came within ``NEAR_GROUND_M`` of the ground (its altitude at PX4's start), to the end of the flight.
    0 when it never came that low."""
    after_on_ground_truth_m: float = math.nan
    """Horizontal truth movement after PX4 said ON_GROUND, to the end: sliding on the ground."""

    @property
    def duration_s(self) -> float:
        if self.commanded_s is None or self.on_ground_s is None:
            return math.nan
        return self.on_ground_s - self.commanded_s


@dataclass
class Px4Flight:
    controller: str
    rc: Optional[int]
    run_dir: Path
    stdout: str
    stderr: str
    wall_s: float
    px4_log: str
    landed: bool = False
    disarmed: bool = False
    left_offboard: bool = False
    """A PX4 HEARTBEAT after the client armed it showed a mode other than OFFBOARD before our LAND command."""
    landing: Landing = field(default_factory=Landing)
    rmse_cm: tuple = (math.nan,) * 3
    rmse_cm_10_50: tuple = (math.nan,) * 3
    truth: list = field(default_factory=list)
    """(time.time(), north m, east m, up m) of every HIL_STATE_QUATERNION, relative to the first one."""
    rmse_est_cm_0_50: tuple = (math.nan,) * 3
    """Tracking RMSE x / y / z (cm) on the estimate over ``WINDOW_S``."""
    rmse_truth_cm_0_50: tuple = (math.nan,) * 3
    """The same on the truth (shifted by the estimate's offset at the start)."""
    ekf2_error_cm_0_50: tuple = (math.nan,) * 3
    """RMS of the flown estimate − truth x / y / z (cm) over ``WINDOW_S``: EKF2's, with the barometer's height as z
    under ``height_source`` baro."""
    contact_in_flight_s: float = math.nan
    """Vehicle time the truth spent on the ground between ``CONTACT_FROM_S`` and the hand-over (0: none)."""
    relay_stats: dict = field(default_factory=dict)
    events: dict = field(default_factory=dict)

    @property
    def flight_log(self) -> str:
        p = self.run_dir / "flight.log"
        return p.read_text(errors="replace") if p.exists() else ""

    @property
    def summary(self) -> dict:
        p = self.run_dir / "summary.json"
        return json.loads(p.read_text()) if p.exists() else {}

    def landing_problems(self) -> list[str]:
        """Why this flight is not a clean, completed landing (empty: it is)."""
        L, log = self.landing, self.flight_log
        why = []
        if self.rc != 0:
            why.append(f"exit {self.rc}")
        if not (self.landed and self.disarmed):
            why.append(f"landed {self.landed}, disarmed {self.disarmed}")
        if self.left_offboard:
            why.append("left OFFBOARD before our LAND")
        if "excursion" in log:
            why.append("excursion failsafe")
        if not L.slide_truth_m <= LANDING_SLIDE_M:
            why.append(f"moved {L.slide_truth_m:.2f} m over the last {NEAR_GROUND_M:g} m (limit {LANDING_SLIDE_M:g})")
        if not L.after_on_ground_truth_m <= GROUND_SLIDE_M:
            why.append(f"slid {L.after_on_ground_truth_m:.2f} m on the ground (limit {GROUND_SLIDE_M:g})")
        if not L.climb_truth_m <= LANDING_CLIMB_M:
            why.append(f"climbed {L.climb_truth_m:.2f} m after the LAND command (limit {LANDING_CLIMB_M:g})")
        if not self.contact_in_flight_s <= CONTACT_MAX_S:  # also NaN: no truth to judge it on
            why.append(f"on the ground in flight for {self.contact_in_flight_s:.1f} s on the truth "
                       f"(limit {CONTACT_MAX_S:g} s)")
        return why

    def describe(self) -> str:
        """One line for an assertion message or a table."""
        L = self.landing
        return (f"{self.controller}: exit {self.rc}, landed {self.landed}, disarmed {self.disarmed}, RMSE "
                f"{'/'.join(f'{v:.1f}' for v in self.rmse_cm)} cm (10-50 s "
                f"{'/'.join(f'{v:.1f}' for v in self.rmse_cm_10_50)}), landing {L.duration_s:.1f} s, drift "
                f"estimate {L.drift_estimate_m:.2f} m truth {L.drift_truth_m:.2f} m, below 0.2 m {L.slide_truth_m:.2f} m, "
                f"on the ground {L.after_on_ground_truth_m:.2f} m, climb {L.climb_truth_m:.2f} m; "
                f"last log: {self.stdout.strip().splitlines()[-1] if self.stdout.strip() else self.stderr[-300:]}")


class _TruthListener(asyncio.DatagramProtocol):
    def __init__(self) -> None:
        self.codec = Codec(255, 0, accept_mavlink1=True)
        self.samples: list = []
        self._origin = None

    def datagram_received(self, data: bytes, addr) -> None:
        now = time.time()
        for m in self.codec.decode(data):
            if m.get_type() != "HIL_STATE_QUATERNION":
                continue
            lat, lon, alt = m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3
            if self._origin is None:
                self._origin = (lat, lon, alt)
            la0, lo0, al0 = self._origin
            self.samples.append((now, (lat - la0) * _EARTH_M_PER_DEG,
                                 (lon - lo0) * _EARTH_M_PER_DEG * math.cos(math.radians(la0)), alt - al0))


def cut_after(scenario_s: float, direction: str) -> Callable[[ImpairmentRelay, dict], Awaitable[None]]:
    """A ``during`` hook: cut ``direction`` for good once the flight has flown about ``scenario_s`` s of
    scenario time (wall time since the first setpoint of the armed flight, times the speed factor)."""
    async def during(relay: ImpairmentRelay, events: dict) -> None:
        while "flying" not in events:
            await asyncio.sleep(0.02)
        await asyncio.sleep(scenario_s / events["speed_factor"])
        relay.cut(direction)
        events["cut"] = time.monotonic()
        events["cut_wall"] = time.time()
    return during


async def fly_px4(workdir: Path | str, controller: str = "ptfsmc", *, speed_factor: float = 4.0,
                  scenario: str = "paper", duration_s: Optional[float] = None, args: tuple = (),
                  to_vehicle: Optional[Impairment] = None, to_controller: Optional[Impairment] = None,
                  during: Optional[Callable[[ImpairmentRelay, dict], Awaitable[None]]] = None, seed: int = 0,
                  timeout_s: float = 300.0, linger_s: float = 1.0, realtime_priority: int = 0,
                  px4_params: Optional[dict] = None, height_source: str = "autopilot") -> Px4Flight:
    """Start PX4 SIH in ``workdir/px4``, fly ``controller`` (attitude output) with ``quadfo-mav --connect``
    into ``workdir/run``, stop PX4 and measure; see the module docstring. ``linger_s``: wall time the truth
    is still recorded after the client exits (the vehicle settling). ``realtime_priority`` > 0: PX4, the client
    (``control.realtime_priority``) and this event loop (the relay, the truth) run under SCHED_FIFO, as on a
    flight computer, so that other load on the machine does not starve the control loop (CAP_SYS_NICE).
    ``px4_params``: PX4 parameters set at its start (``PX4_PARAM_<name>``, PX4's rcS), for a vehicle configuration
    other than SIH's default, measured separately (``campaign-px4 --px4-param``). ``height_source``: the client's
    ``estimate.height_source`` (``baro``: the barometer's height, :mod:`quadfo_mav.offboard.baro_height`)."""
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    run_dir = workdir / "run"
    loop = asyncio.get_running_loop()
    truth_tr, truth = await loop.create_datagram_endpoint(_TruthListener, local_addr=("127.0.0.1", TRUTH_PORT))
    relay = None
    events: dict = {"speed_factor": speed_factor}
    t0 = time.monotonic()
    px4_sitl = Px4Sih(workdir / "px4", speed_factor=speed_factor, realtime_priority=realtime_priority,
                      env={f"PX4_PARAM_{k}": str(v) for k, v in (px4_params or {}).items()})
    rt = contextlib.ExitStack()
    try:
        client: dict = {}
        if realtime_priority:
            rt.enter_context(realtime(realtime_priority))
            client["control"] = {"realtime_priority": realtime_priority}
        if height_source != "autopilot":
            client["estimate"] = {"height_source": height_source}
        if client:
            cfg = workdir / "client.yaml"
            cfg.write_text(json.dumps({"offboard": client}) + "\n")  # JSON is YAML
            args = ("--config", str(cfg), *args)
        await loop.run_in_executor(None, px4_sitl.start)
        url = px4_sitl.client_url
        if to_vehicle is not None or to_controller is not None or during is not None:
            relay = ImpairmentRelay(vehicle_bind=("127.0.0.1", 14540), vehicle_peer=("127.0.0.1", 14580),
                                    to_vehicle=to_vehicle or Impairment(), to_controller=to_controller or Impairment(),
                                    seed=seed)
            peek = Codec(255, 0, accept_mavlink1=True)

            def arrived(direction: str, data: bytes, now: float) -> None:
                if direction != "to_controller" or "flying" in events:
                    return
                for m in peek.decode(data):
                    if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1 and m.base_mode & 0x80:
                        events["flying"] = now
            relay.arrival_taps.append(arrived)
            await relay.start()
            url = f"udpout:127.0.0.1:{relay.controller_address[1]}"
        cmd = [*console("quadfo-mav"), "--connect", url, "--controller", controller, "--output", "attitude",
               "--scenario", scenario, "--out", str(run_dir), "--quiet", "--no-plots", *args]
        if duration_s is not None:
            cmd += ["--duration", f"{duration_s:g}"]
        env = dict(os.environ, PYTHONWARNINGS="ignore", MPLBACKEND="Agg")
        proc = await asyncio.create_subprocess_exec(*cmd, stdout=asyncio.subprocess.PIPE,
                                                    stderr=asyncio.subprocess.PIPE, stdin=asyncio.subprocess.DEVNULL,
                                                    env=env, cwd=str(workdir))
        hook = asyncio.ensure_future(during(relay, events)) if during is not None else None
        try:
            so, se = await asyncio.wait_for(proc.communicate(), timeout_s)
        except asyncio.TimeoutError:
            proc.kill()
            so, se = await proc.communicate()
            se += b"\n<client killed after timeout>"
        events["client_exit"] = time.monotonic()
        if hook is not None and not hook.done():
            hook.cancel()
        await asyncio.sleep(linger_s)
    finally:
        if relay is not None:
            relay.close()
        truth_tr.close()
        await loop.run_in_executor(None, px4_sitl.stop)
        rt.close()
    res = Px4Flight(controller=controller, rc=proc.returncode, run_dir=run_dir, stdout=so.decode(errors="replace"),
                    stderr=se.decode(errors="replace"), wall_s=time.monotonic() - t0, px4_log=px4_sitl.log_text(),
                    truth=truth.samples, relay_stats=relay.stats() if relay is not None else {}, events=events)
    if truth.samples and run_dir.is_dir():
        np.save(run_dir / "truth_wall_ned_m.npy", np.array(truth.samples))  # (time.time(), north, east, up)
    analyse(res)
    return res


def flight_from_dir(workdir: Path | str, controller: str) -> Px4Flight:
    """The :class:`Px4Flight` of a flight flown earlier into ``workdir`` (by :func:`fly_px4`), measured again from
    what it left there (tlog, ticks, truth, PX4's console): a campaign's figures after the analysis changed."""
    workdir = Path(workdir)
    run_dir = workdir / "run"
    summary = json.loads((run_dir / "summary.json").read_text()) if (run_dir / "summary.json").exists() else {}
    tp = run_dir / "truth_wall_ned_m.npy"
    log = workdir / "px4" / "px4.log"
    res = Px4Flight(controller=controller, rc=summary.get("exit_code"), run_dir=run_dir, stdout="", stderr="",
                    wall_s=float(summary.get("wall_s", math.nan)), px4_log=log.read_text(errors="replace") if log.exists() else "",
                    truth=[tuple(r) for r in np.load(tp)] if tp.exists() else [])
    analyse(res)
    return res


def analyse(res: Px4Flight) -> None:
    """Fill landed / disarmed / left_offboard / landing / RMSE from the run directory and the truth."""
    tlog = res.run_dir / "flight.tlog"
    if not tlog.exists():
        return
    land_t = None
    on_ground_t = None
    armed_seen = False
    last_hb_armed = None
    pos: list = []
    att: list = []
    for rec in read_tlog(tlog):
        m = rec.msg
        if m is None:
            continue
        t = rec.t_us * 1e-6
        name = m.get_type()
        src = (m.get_srcSystem(), m.get_srcComponent())
        if src != VEHICLE:
            if name == "COMMAND_LONG" and m.command == px4.MAV_CMD_NAV_LAND and land_t is None:
                land_t = t
            continue
        if name == "HEARTBEAT":
            armed = bool(m.base_mode & 0x80)
            last_hb_armed = armed
            if armed:
                armed_seen = True
                if land_t is None and (m.custom_mode >> 16) & 0xFF != 6:
                    res.left_offboard = True
        elif name == "EXTENDED_SYS_STATE":
            if land_t is not None and on_ground_t is None and m.landed_state == px4.MAV_LANDED_STATE_ON_GROUND:
                on_ground_t = t
        elif name == "LOCAL_POSITION_NED":
            pos.append((t, m.x, m.y, m.z))
        elif name == "ATTITUDE":
            att.append((t, m.time_boot_ms * 1e-3))
    res.landed = on_ground_t is not None
    # the client exits on the disarm's COMMAND_ACK, before PX4's next heartbeat: PX4's console says it
    log = res.px4_log
    res.disarmed = (armed_seen and last_hb_armed is False) or (
        "Armed by" in log and "Disarmed by" in log.split("Armed by", 1)[1])
    L = res.landing
    L.commanded_s, L.on_ground_s = land_t, on_ground_t
    if land_t is not None:
        end = on_ground_t if on_ground_t is not None else math.inf
        L.drift_estimate_m = _spread_m([q for q in pos if land_t <= q[0] <= end])
        tr = [q for q in res.truth if q[0] >= land_t]
        L.drift_truth_m = _spread_m(tr)
        if tr:
            L.climb_truth_m = max(q[3] for q in tr) - tr[0][3]
            low = [i for i, q in enumerate(tr) if q[3] <= NEAR_GROUND_M]
            L.slide_truth_m = _spread_m(tr[low[0]:]) if low else 0.0
        if on_ground_t is not None:
            L.after_on_ground_truth_m = _spread_m([q for q in res.truth if q[0] >= on_ground_t])
    mp = res.run_dir / "metrics.json"
    if mp.exists():
        ctrls = json.loads(mp.read_text()).get("controllers", {})
        if ctrls:
            m = next(iter(ctrls.values()))
            res.rmse_cm = tuple(100.0 * m[a]["rmse"] for a in ("x", "y", "z"))
    tp = res.run_dir / "ticks.npz"
    if tp.exists():
        res.rmse_cm_10_50 = window_rmse_cm(tp, 10.0, 50.0)
        if res.truth and len(att) > 1:
            tw = truth_window(tp, np.asarray(res.truth, float), np.asarray(att, float), *WINDOW_S)
            res.rmse_est_cm_0_50, res.rmse_truth_cm_0_50, res.ekf2_error_cm_0_50, res.contact_in_flight_s = tw


def _spread_m(samples: list) -> float:
    """Largest horizontal distance of (t, x, y, ...) samples from the first one; NaN without samples."""
    if not samples:
        return math.nan
    p = np.asarray(samples, dtype=float)
    return float(np.max(np.hypot(p[:, 1] - p[0, 1], p[:, 2] - p[0, 2])))


def truth_window(ticks_npz: Path, truth_wall: np.ndarray, att_wall_stamp: np.ndarray, t0_s: float,
                 t1_s: float) -> tuple:
    """(RMSE on the estimate, RMSE on the truth, RMS of estimate − truth; cm, x / y / z) over scenario time
    [t0_s, t1_s), and the vehicle time (s) the truth spent on the ground in flight (see the module docstring).

    ``truth_wall``: rows (time.time(), north, east, up) as :class:`_TruthListener` records them;
    ``att_wall_stamp``: rows (tlog time, ATTITUDE ``time_boot_ms`` in s) mapping arrival onto vehicle time."""
    from quadfo_mav.truth import start_offset, vehicle_time_from_arrival

    nan3 = (math.nan,) * 3
    d = np.load(ticks_npz)
    tv, ts = d["t_vehicle_s"], d["t_scenario_s"]
    est, ref = d["pos_nwu_m"], d["ref_pos_nwu_m"]
    t_truth = vehicle_time_from_arrival(truth_wall[:, 0], att_wall_stamp[:, 0], att_wall_stamp[:, 1])
    ok = np.isfinite(t_truth)
    started = np.flatnonzero(np.isfinite(ts))
    if ok.sum() < 2 or started.size == 0:
        return nan3, nan3, nan3, math.nan
    order = np.argsort(t_truth[ok], kind="stable")
    tt = t_truth[ok][order]
    nwu = truth_wall[ok][order][:, 1:4] * np.array([1.0, -1.0, 1.0])  # north, east, up -> NWU
    true = np.column_stack([np.interp(tv, tt, nwu[:, k], left=np.nan, right=np.nan) for k in range(3)])
    t0_vehicle = float(tv[started[0]] - ts[started[0]])
    off = start_offset(tv, est, true, t0_vehicle)
    if off is None:
        return nan3, nan3, nan3, math.nan
    true = true + off
    sel = np.isfinite(ts) & (ts >= t0_s) & (ts < t1_s) & np.isfinite(true).all(axis=1)
    if not sel.any():
        return nan3, nan3, nan3, math.nan

    def rms_cm(e):
        return tuple(float(v) for v in 100.0 * np.sqrt(np.mean(e * e, axis=0)))

    # on the ground: the truth (in the estimate's frame) near its height at the start, after the takeoff
    before = (tv >= t0_vehicle - 1.0) & (tv <= t0_vehicle) & np.isfinite(est[:, 2])
    z_start = float(est[before, 2].mean()) if before.any() else float(est[started[0], 2])
    fly = sel & (ts >= CONTACT_FROM_S)
    low = fly & (true[:, 2] - z_start <= CONTACT_HEIGHT_M)
    dt = np.diff(tv, append=tv[-1])
    return (rms_cm(est[sel] - ref[sel]), rms_cm(true[sel] - ref[sel]), rms_cm(est[sel] - true[sel]),
            float(dt[low].sum()))


def window_rmse_cm(ticks_npz: Path, t0_s: float, t1_s: float) -> tuple:
    """Position RMSE (cm, x/y/z) on the estimate over scenario time [t0_s, t1_s) of a run's ticks.npz."""
    d = np.load(ticks_npz)
    t = d["t_scenario_s"]
    sel = np.isfinite(t) & (t >= t0_s) & (t < t1_s)
    if not sel.any():
        return (math.nan,) * 3
    e = d["pos_nwu_m"][sel] - d["ref_pos_nwu_m"][sel]
    return tuple(float(v) for v in 100.0 * np.sqrt(np.mean(e * e, axis=0)))
