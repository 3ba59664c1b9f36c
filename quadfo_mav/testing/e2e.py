"""End-to-end flights through the impairment relay: ``quadfo-sitl`` and ``quadfo-mav --connect`` as real
processes, the relay (:mod:`.impair`) in this process between them.

::

    res = await fly_through_relay(tmpdir, to_vehicle=Impairment(...), to_controller=Impairment(...),
                                  duration_s=10, output="torque", seed=1)
    res.rc, res.metrics, res.position_rmse_m, res.relay_stats, res.sitl_stderr, res.run_dir

Layout: the SITL listens (``--link udpin:127.0.0.1:S``) and answers whoever speaks to it, the relay's
vehicle socket; the controller sends to the relay's controller socket (``--connect udpout:127.0.0.1:R``).
The SITL free-runs at real time (the relay's delays are wall-clock delays); ``--scenario`` gives it the
same disturbances the controller's scenario names.

The relay's arrival taps decode what each side *sent* (before impairment or cut) and time-stamp it, so that
the tests can measure, in wall time, when the controller stopped streaming or commanded a landing and when
the vehicle announced its failsafe, and follow the vehicle's position through a cut
(:attr:`FlightResult.timeline`, :attr:`FlightResult.heartbeats`, :attr:`FlightResult.setpoint_times`).
"""
from __future__ import annotations

import asyncio
import json
import math
import os
import shutil
import signal
import socket
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

from quadfo_mav.mavlink.codec import Codec, mavlink2

from .impair import Impairment, ImpairmentRelay


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def console(prog: str) -> list[str]:
    exe = shutil.which(prog)
    if exe:
        return [exe]
    return [sys.executable, "-m", {"quadfo-mav": "quadfo_mav.cli", "quadfo-sitl": "sitl"}[prog]]


@dataclass
class FlightResult:
    rc: Optional[int]
    run_dir: Path
    controller_stderr: str
    controller_stdout: str
    sitl_stderr: str
    sitl_rc: Optional[int]
    relay_stats: dict
    relay_summary: str
    wall_s: float
    events: dict = field(default_factory=dict)
    heartbeats: list = field(default_factory=list)  # (wall mono, base_mode, custom_mode, system_status) from the SITL
    setpoint_times: list = field(default_factory=list)  # wall mono of every setpoint the controller sent
    timeline: list = field(default_factory=list)  # (mono, direction, type, data): commands, statustexts, positions
    mono_to_wall: float = 0.0  # add to a monotonic time to get time.time() (tlog stamps)

    def of(self, kind: str) -> list:
        return [(t, d) for t, _dir, k, d in self.timeline if k == kind]

    @property
    def metrics(self) -> dict:
        p = self.run_dir / "metrics.json"
        return json.loads(p.read_text()) if p.exists() else {}

    @property
    def summary(self) -> dict:
        p = self.run_dir / "summary.json"
        return json.loads(p.read_text()) if p.exists() else {}

    def controller_metrics(self) -> dict:
        ctrls = self.metrics.get("controllers", {})
        return next(iter(ctrls.values())) if ctrls else {}

    @property
    def position_rmse_m(self) -> float:
        """sqrt(RMSE_x² + RMSE_y² + RMSE_z²): the RMS of the 3-D position error over the run."""
        m = self.controller_metrics()
        if not m:
            return math.nan
        return math.sqrt(sum(m[a]["rmse"] ** 2 for a in ("x", "y", "z")))


_SETPOINT_IDS = {mavlink2.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET, mavlink2.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET,
                 mavlink2.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED}


async def fly_through_relay(
    workdir: Path,
    *,
    to_vehicle: Impairment = Impairment(),
    to_controller: Impairment = Impairment(),
    seed: int = 0,
    duration_s: Optional[float] = None,
    output: str = "torque",
    scenario: str = "paper",
    controller_args: tuple = (),
    sitl_args: tuple = (),
    config_text: Optional[str] = None,
    timeout_s: float = 300.0,
    during: Optional[Callable[[ImpairmentRelay, dict], "asyncio.Future"]] = None,
    name: str = "run",
) -> FlightResult:
    """Fly ``scenario`` once through a relay with the given impairments; see the module docstring.

    ``during(relay, events)`` (a coroutine function) runs concurrently with the flight, e.g. to cut the link
    once the vehicle is flying: ``events['flying']`` is set (wall mono) when the first setpoint crossed
    after the vehicle reported OFFBOARD and armed.
    """
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    run_dir = workdir / name
    sitl_port = free_udp_port()
    relay = ImpairmentRelay(vehicle_peer=("127.0.0.1", sitl_port), to_vehicle=to_vehicle, to_controller=to_controller,
                            seed=seed)
    events: dict = {}
    heartbeats: list = []
    setpoints: list = []
    timeline: list = []
    peek = {"to_vehicle": Codec(255, 0, accept_mavlink1=True), "to_controller": Codec(255, 0, accept_mavlink1=True)}

    def arrived(direction: str, data: bytes, now: float) -> None:
        """Everything either side sent, as it reached the relay (before any impairment or cut)."""
        for m in peek[direction].decode(data):
            name = m.get_type()
            if direction == "to_vehicle":
                if m.get_msgId() in _SETPOINT_IDS:
                    setpoints.append(now)
                    if "armed_offboard" in events and "flying" not in events:
                        events["flying"] = now
                elif name == "COMMAND_LONG":
                    timeline.append((now, direction, name, (m.command, m.param1, m.param2, m.param3)))
            else:
                if name == "HEARTBEAT" and m.get_srcComponent() == 1:
                    heartbeats.append((now, m.base_mode, m.custom_mode, m.system_status))
                    if m.base_mode & 0x80 and m.custom_mode == 0x00060000:
                        events.setdefault("armed_offboard", now)
                elif name == "STATUSTEXT":
                    text = m.text if isinstance(m.text, str) else m.text.decode(errors="replace")
                    timeline.append((now, direction, name, text.rstrip("\0")))
                elif name == "LOCAL_POSITION_NED":
                    timeline.append((now, direction, name, (m.time_boot_ms, m.x, m.y, m.z, m.vx, m.vy, m.vz)))
                elif name == "EXTENDED_SYS_STATE":
                    timeline.append((now, direction, name, m.landed_state))

    relay.arrival_taps.append(arrived)
    env = dict(os.environ, PYTHONWARNINGS="ignore", MPLBACKEND="Agg")
    t0 = time.monotonic()
    await relay.start()
    sitl = await asyncio.create_subprocess_exec(
        *console("quadfo-sitl"), "--link", f"udpin:127.0.0.1:{sitl_port}", "--scenario", scenario, "-q", *sitl_args,
        stdout=asyncio.subprocess.DEVNULL, stderr=asyncio.subprocess.PIPE, stdin=asyncio.subprocess.DEVNULL, env=env)
    ctrl = None
    during_task = None
    try:
        await asyncio.sleep(0.5)  # let the SITL bind
        rport = relay.controller_address[1]
        args = ["--connect", f"udpout:127.0.0.1:{rport}", "--scenario", scenario, "--output", output,
                "--out", str(run_dir), "--quiet", *controller_args]
        if duration_s is not None:
            args += ["--duration", f"{duration_s:g}"]
        if config_text is not None:
            cfg = workdir / f"{name}-config.yaml"
            cfg.write_text(config_text)
            args += ["--config", str(cfg)]
        ctrl = await asyncio.create_subprocess_exec(
            *console("quadfo-mav"), *args, stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE,
            stdin=asyncio.subprocess.DEVNULL, env=env, cwd=str(workdir))
        if during is not None:
            during_task = asyncio.ensure_future(during(relay, events))
        try:
            so, se = await asyncio.wait_for(ctrl.communicate(), timeout_s)
        except asyncio.TimeoutError:
            ctrl.kill()
            so, se = await ctrl.communicate()
            se += b"\n<controller killed after timeout>"
        events["controller_exit"] = time.monotonic()
        if during_task is not None and not during_task.done():
            try:
                await asyncio.wait_for(asyncio.shield(during_task), 30.0)
            except asyncio.TimeoutError:
                during_task.cancel()
    finally:
        if sitl.returncode is None:
            sitl.send_signal(signal.SIGTERM)
        try:
            _, sitl_err = await asyncio.wait_for(sitl.communicate(), 10.0)
        except asyncio.TimeoutError:
            sitl.kill()
            _, sitl_err = await sitl.communicate()
        if ctrl is not None and ctrl.returncode is None:
            ctrl.kill()
            await ctrl.wait()
        relay.close()
    return FlightResult(
        rc=ctrl.returncode if ctrl else None, run_dir=run_dir, controller_stderr=se.decode(errors="replace"),
        controller_stdout=so.decode(errors="replace"), sitl_stderr=sitl_err.decode(errors="replace"),
        sitl_rc=sitl.returncode, relay_stats=relay.stats(), relay_summary=relay.summary(),
        wall_s=time.monotonic() - t0, events=events, heartbeats=heartbeats, setpoint_times=setpoints,
        timeline=timeline, mono_to_wall=time.time() - time.monotonic())
