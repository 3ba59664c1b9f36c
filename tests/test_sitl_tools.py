"""The SITL with the tools people use: MAVProxy and MAVSDK-Python. Skipped when they are not installed."""

import asyncio
import os
import re
import shutil

import pytest

from quadfo_mav.testing.e2e import free_udp_port
from sitl.peer import until
from sitl.server import Sitl, SitlOptions


def test_mavproxy_heartbeat_params_mode_arm(tmp_path):
    pytest.importorskip("MAVProxy")
    exe = shutil.which("mavproxy.py")
    if exe is None:
        pytest.skip("mavproxy.py not on PATH")

    async def main():
        port = free_udp_port()
        s = Sitl(SitlOptions(links=(f"udpout:127.0.0.1:{port}",)))
        await s.start()
        task = asyncio.create_task(s.run())
        proc = await asyncio.create_subprocess_exec(
            exe, f"--master=udpin:127.0.0.1:{port}", f"--state-basedir={tmp_path}",
            f"--logfile={tmp_path / 'mp.tlog'}", "--cmd=set param_ftp 0", cwd=str(tmp_path),
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
            stdin=asyncio.subprocess.PIPE, stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT)
        out: list[str] = []

        async def reader():
            while True:
                line = await proc.stdout.readline()
                if not line:
                    return
                out.append(line.decode(errors="replace").rstrip())

        rt = asyncio.create_task(reader())

        def said(text):
            return any(text in l for l in out)

        def cmd(line):
            proc.stdin.write((line + "\n").encode())

        try:
            try:
                await until(lambda: said("Detected vehicle 1:1"), 30)
            except asyncio.TimeoutError:
                raise AssertionError("MAVProxy output: " + " | ".join(out[-20:]))
            cmd("param fetch")
            await until(lambda: said(f"Received {len(s.params)} parameters"), 30)
            cmd("param show COM_OBL_RC_ACT")
            await until(lambda: any(re.search(r"COM_OBL_RC_ACT\s+4\b", l) for l in out), 10)  # byte-wise INT32
            cmd("arm throttle")
            await until(lambda: s.autopilot.armed, 10)
            # MAVProxy 1.8.75's "mode NAME" is broken for PX4 (it hands pymavlink's set_mode_px4 the
            # px4_map tuple: "required argument is not a float"), so modes go as COMMAND_LONG DO_SET_MODE
            cmd("long DO_SET_MODE 1 3 0")
            await until(lambda: s.autopilot.mode_name == "POSCTL", 10)
            await until(lambda: said("Mode POSCTL"), 10)  # MAVProxy decodes our heartbeat's PX4 custom mode
            cmd("long DO_SET_MODE 1 4 3")
            await until(lambda: s.autopilot.mode_name == "AUTO.LOITER", 10)
            cmd("disarm")
            await until(lambda: not s.autopilot.armed, 10)
            await until(lambda: said("DISARMED"), 10)
        except asyncio.TimeoutError:
            raise AssertionError("MAVProxy output: " + " | ".join(out[-25:]))
        finally:
            proc.stdin.close()
            try:
                await asyncio.wait_for(proc.wait(), 10)
            except asyncio.TimeoutError:
                proc.kill()
            rt.cancel()
            s.request_stop()
            await task
            await s.aclose()
        assert s.counters["ack_0"] >= 4  # arm, two mode changes, disarm: all acked

    asyncio.run(asyncio.wait_for(main(), 120))


def test_mavsdk_discovery_params_telemetry_offboard_attitude_example():
    mavsdk = pytest.importorskip("mavsdk")
    try:
        from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
        from mavsdk.asyncio.plugins.action import ActionAsync
        from mavsdk.asyncio.plugins.offboard import Attitude, OffboardAsync
        from mavsdk.asyncio.plugins.param import ParamAsync
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    except ImportError:
        pytest.skip(f"mavsdk {getattr(mavsdk, '__version__', '?')} is not the 4.x native binding")

    async def main():
        port = free_udp_port()
        s = Sitl(SitlOptions(links=(f"udpout:127.0.0.1:{port}",)))
        await s.start()
        task = asyncio.create_task(s.run())
        try:
            cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
            async with Mavsdk(cfg) as mav:
                await mav.add_any_connection(f"udpin://127.0.0.1:{port}")
                system = await mav.first_autopilot(timeout_s=10.0)
                assert system is not None and await system.get_system_id() == 1
                tel, act, off, par = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system), ParamAsync(system)
                assert await par.get_param_int("COM_OBL_RC_ACT") == 4  # INT32 byte-wise, as from PX4
                assert await par.get_param_float("COM_OF_LOSS_T") == pytest.approx(1.0)
                allp = await par.get_all_params()
                assert len(allp.int_params) + len(allp.float_params) == len(s.params)
                await asyncio.sleep(1.5)
                health = await tel.health()
                assert health.is_armable and health.is_home_position_ok and health.is_global_position_ok
                home = await tel.home()
                assert home.latitude_deg == pytest.approx(47.397742, abs=1e-6)
                # the offboard attitude example: arm, set a setpoint, start, fly, stop
                await act.arm()
                await off.set_attitude(Attitude(0.0, 0.0, 0.0, 0.0))
                await off.start()
                assert s.autopilot.mode_name == "OFFBOARD"
                await off.set_attitude(Attitude(0.0, 0.0, 0.0, 0.6))
                await asyncio.sleep(2.0)
                pos = await tel.position()
                assert pos.relative_altitude_m > 0.5
                await off.set_attitude(Attitude(0.0, 0.0, 0.0, 0.5))
                await off.stop()
                await until(lambda: s.autopilot.mode_name == "AUTO.LOITER", 5)  # MAVSDK asks for Hold
                await act.land()
                await until(lambda: not s.autopilot.armed, 20)
        finally:
            s.request_stop()
            await task
            await s.aclose()
        assert s.counters["wrong_target"] == 0 and s.counters["handler_error"] == 0

    asyncio.run(asyncio.wait_for(main(), 120))
