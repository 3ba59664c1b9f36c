"""The SITL over real UDP on loopback: discovery, commands, params, telemetry rates, offboard, bad input."""

import asyncio
import math
import random
import struct
import time

import pytest

from quadfo_mav.mavlink import px4
from quadfo_mav.mavlink.codec import Codec, mavlink2 as m
from sitl.peer import Peer, until
from sitl.server import Sitl, SitlOptions

NAN = float("nan")


async def _start(speed=1.0, **params):
    s = Sitl(SitlOptions(links=("udpin:127.0.0.1:0",), speed=speed, params=params))
    await s.start()
    task = asyncio.create_task(s.run())
    port = s.links[0].link.local_address[1]
    p = await Peer.open(f"udpout:127.0.0.1:{port}")
    p.heartbeat()
    await p.wait_for("HEARTBEAT", timeout=3)
    return s, task, p


async def _stop(s, task, p):
    s.request_stop()
    await asyncio.wait_for(task, 5)
    await s.aclose()
    p.close()


def run(coro, timeout=60):
    return asyncio.run(asyncio.wait_for(coro, timeout))


class Streamer:
    """Streams a setpoint at ``hz`` from a task (what an offboard client does)."""

    def __init__(self, p, make, hz=50.0):
        self.p, self.make, self.hz = p, make, hz
        self.task = asyncio.create_task(self._run())

    async def _run(self):
        while True:
            self.p.send(self.make())
            await asyncio.sleep(1.0 / self.hz)

    def stop(self):
        self.task.cancel()


def att_target(p, thrust, mask=px4.ATT_MASK_ATTITUDE_THRUST):
    return lambda: p.mav.set_attitude_target_encode(0, 1, 1, mask, [1, 0, 0, 0], 0, 0, 0, thrust)


def test_discovery_heartbeat_content_and_autopilot_version():
    async def main():
        s, task, p = await _start()
        hb = p.last["HEARTBEAT"]
        assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
        assert hb.type == px4.MAV_TYPE_QUADROTOR and hb.autopilot == px4.MAV_AUTOPILOT_PX4
        assert hb.base_mode & px4.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not px4.is_armed(hb.base_mode)
        assert px4.mode_name_from_custom(hb.custom_mode) == "AUTO.LOITER"
        assert hb.system_status == px4.MAV_STATE_STANDBY and hb.mavlink_version == 3
        avf = asyncio.ensure_future(p.wait_for("AUTOPILOT_VERSION"))
        ack = await p.command(px4.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        assert ack.result == px4.MAV_RESULT_ACCEPTED
        av = await avf
        assert av.capabilities & m.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        assert av.capabilities & m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        hf = asyncio.ensure_future(p.wait_for("HOME_POSITION"))
        await p.command(px4.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_HOME_POSITION)
        home = await hf
        assert home.latitude == pytest.approx(473977420, abs=10)
        assert s.connected_peers() == [(0, (255, 190))]
        await _stop(s, task, p)

    run(main())


def test_every_command_is_acked():
    async def main():
        s, task, p = await _start()
        cases = [
            ((31999,), px4.MAV_RESULT_UNSUPPORTED),  # unknown command
            ((px4.MAV_CMD_COMPONENT_ARM_DISARM, 7), px4.MAV_RESULT_DENIED),
            ((px4.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_ATTITUDE, -5), px4.MAV_RESULT_DENIED),
            ((px4.MAV_CMD_SET_MESSAGE_INTERVAL, 1.5, 1000), px4.MAV_RESULT_DENIED),
            ((px4.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_HIL_STATE, 1000), px4.MAV_RESULT_UNSUPPORTED),
            ((px4.MAV_CMD_REQUEST_MESSAGE, NAN), px4.MAV_RESULT_DENIED),
            ((px4.MAV_CMD_DO_SET_MODE, 1, px4.MAIN_OFFBOARD, 0), px4.MAV_RESULT_TEMPORARILY_REJECTED),
            ((px4.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, NAN), px4.MAV_RESULT_TEMPORARILY_REJECTED),
        ]
        for args, want in cases:
            ack = await p.command(*args)
            assert ack.result == want, (args, ack)
            assert ack.target_system == 255 and ack.target_component == 190
        # a command for another component is not ours: silence, counted
        p.send(p.mav.command_long_encode(1, 100, 31999, 0, 0, 0, 0, 0, 0, 0, 0))
        await until(lambda: s.counters["wrong_target"] == 1)
        # COMMAND_INT is handled too
        fut = asyncio.ensure_future(p.wait_for("COMMAND_ACK", lambda a: a.command == px4.MAV_CMD_NAV_LAND))
        p.send(p.mav.command_int_encode(1, 1, 0, px4.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0, 0))
        assert (await fut).result == px4.MAV_RESULT_ACCEPTED
        await _stop(s, task, p)

    run(main())


def test_arm_refusal_statustext_over_mavlink():
    async def main():
        s, task, p = await _start(QF_SIM_ARM_FAIL=1)
        st = asyncio.ensure_future(p.wait_for("STATUSTEXT", lambda t: "Preflight" in t.text))
        ack = await p.command(px4.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack.result == px4.MAV_RESULT_TEMPORARILY_REJECTED
        assert (await st).severity == px4.MAV_SEVERITY_CRITICAL
        ack = await p.command(px4.MAV_CMD_COMPONENT_ARM_DISARM, 1, px4.ARM_FORCE_MAGIC)
        assert ack.result == px4.MAV_RESULT_ACCEPTED
        hb = await p.wait_for("HEARTBEAT", lambda h: px4.is_armed(h.base_mode))
        assert hb.system_status == px4.MAV_STATE_ACTIVE
        await _stop(s, task, p)

    run(main())


def test_param_protocol():
    async def main():
        s, task, p = await _start()
        params = await p.fetch_params()
        n = len(s.params)
        assert len(params) == n
        assert sorted(v[2] for v in params.values()) == list(range(n))
        assert all(v[3] == n for v in params.values())
        # INT32 byte-wise, REAL32 as is
        v, typ, _, _ = params["COM_OBL_RC_ACT"]
        assert typ == px4.MAV_PARAM_TYPE_INT32 and struct.unpack("<i", struct.pack("<f", v))[0] == 4
        assert params["COM_OF_LOSS_T"][:2] == (pytest.approx(1.0), px4.MAV_PARAM_TYPE_REAL32)
        # read by name and by index
        p.send(p.mav.param_request_read_encode(1, 1, b"MPC_THR_HOVER", -1))
        pv = await p.wait_for("PARAM_VALUE", lambda x: x.param_id == "MPC_THR_HOVER")
        p.send(p.mav.param_request_read_encode(1, 1, b"", pv.param_index))
        pv2 = await p.wait_for("PARAM_VALUE", lambda x: x.param_index == pv.param_index)
        assert pv2.param_id == "MPC_THR_HOVER"
        # set (byte-wise INT32) takes effect at once
        w = px4.param_to_wire(5, px4.MAV_PARAM_TYPE_INT32)
        p.send(p.mav.param_set_encode(1, 1, b"COM_OBL_RC_ACT", w, px4.MAV_PARAM_TYPE_INT32))
        pv = await p.wait_for("PARAM_VALUE", lambda x: x.param_id == "COM_OBL_RC_ACT")
        assert px4.param_from_wire(pv.param_value, pv.param_type) == 5 and s.params["COM_OBL_RC_ACT"] == 5
        # a cast-style INT32 (pymavlink param_set_send) is understood too
        p.send(p.mav.param_set_encode(1, 1, b"COM_OBL_RC_ACT", 3.0, px4.MAV_PARAM_TYPE_INT32))
        await until(lambda: s.params["COM_OBL_RC_ACT"] == 3)
        # out of range: refused, unchanged value echoed, STATUSTEXT says why
        st = asyncio.ensure_future(p.wait_for("STATUSTEXT", lambda t: "out of range" in t.text))
        p.send(p.mav.param_set_encode(1, 1, b"COM_OF_LOSS_T", 1000.0, px4.MAV_PARAM_TYPE_REAL32))
        pv = await p.wait_for("PARAM_VALUE", lambda x: x.param_id == "COM_OF_LOSS_T")
        assert pv.param_value == pytest.approx(1.0)
        await st
        p.send(p.mav.param_set_encode(1, 1, b"COM_OF_LOSS_T", NAN, px4.MAV_PARAM_TYPE_REAL32))
        p.send(p.mav.param_set_encode(1, 1, b"MAV_SYS_ID", px4.param_to_wire(7, 6), px4.MAV_PARAM_TYPE_INT32))
        await until(lambda: s.counters["param_rejected"] == 3)
        assert s.params["MAV_SYS_ID"] == 1
        await _stop(s, task, p)

    run(main())


def test_telemetry_rates_within_10_percent():
    async def main():
        s, task, p = await _start()
        ack = await p.command(px4.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_ATTITUDE, 4000)
        assert ack.result == px4.MAV_RESULT_ACCEPTED
        ack = await p.command(px4.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_VFR_HUD, -1)
        t0 = time.monotonic()
        await asyncio.sleep(2.2)
        t1 = time.monotonic()
        expect = {"ATTITUDE": 250, "ATTITUDE_QUATERNION": 50, "HIGHRES_IMU": 50, "GLOBAL_POSITION_INT": 50,
                  "LOCAL_POSITION_NED": 30, "ODOMETRY": 30, "ATTITUDE_TARGET": 10, "POSITION_TARGET_LOCAL_NED": 10,
                  "TIMESYNC": 10, "SYS_STATUS": 5, "EXTENDED_SYS_STATE": 5, "HEARTBEAT": 1}
        for name, hz in expect.items():
            rs = [r for r in p.received(name, t0 + 0.2) if r.mono_s <= t1]
            if hz > 1:  # intervals between the first and last arrival: no window-edge quantisation
                wall = (len(rs) - 1) / (rs[-1].mono_s - rs[0].mono_s)
            else:
                wall = len(rs) / (t1 - t0 - 0.2)
            assert abs(wall - hz) <= max(0.1 * hz, 1.0), (name, wall, hz)
        # on simulated time the spacing is exact
        ts = [r.msg.time_boot_ms for r in p.received("ATTITUDE", t0 + 0.3)]
        assert set(b - a for a, b in zip(ts, ts[1:])) == {4}
        assert not p.received("VFR_HUD", t0 + 0.1)
        await _stop(s, task, p)

    run(main())


def test_offboard_rejected_without_stream_accepted_with_one_and_climbs():
    async def main():
        s, task, p = await _start()
        assert (await p.command(px4.MAV_CMD_COMPONENT_ARM_DISARM, 1)).result == 0
        ack = await p.set_mode(px4.MAIN_OFFBOARD)
        assert ack.result == px4.MAV_RESULT_TEMPORARILY_REJECTED
        # thrust-ignoring stream: still rejected
        st = Streamer(p, att_target(p, 0.6, px4.ATT_MASK_ATTITUDE_THRUST | px4.ATT_IGNORE_THRUST))
        await asyncio.sleep(0.2)
        assert (await p.set_mode(px4.MAIN_OFFBOARD)).result == px4.MAV_RESULT_TEMPORARILY_REJECTED
        st.stop()
        st = Streamer(p, att_target(p, 0.6))
        await asyncio.sleep(0.2)
        assert (await p.set_mode(px4.MAIN_OFFBOARD)).result == px4.MAV_RESULT_ACCEPTED
        z0 = (await p.wait_for("LOCAL_POSITION_NED")).z
        await asyncio.sleep(1.0)
        lp = await p.wait_for("LOCAL_POSITION_NED")
        assert lp.z < z0 - 0.3 and lp.vz < 0  # thrust above hover: z_ned decreases
        hb = await p.wait_for("HEARTBEAT")
        assert px4.mode_name_from_custom(hb.custom_mode) == "OFFBOARD" and hb.system_status == px4.MAV_STATE_ACTIVE
        es = await p.wait_for("EXTENDED_SYS_STATE")
        assert es.landed_state == px4.MAV_LANDED_STATE_IN_AIR
        st.stop()
        await _stop(s, task, p)

    run(main())


def test_failsafe_free_running_within_timeout_plus_one_period():
    async def main():
        s, task, p = await _start()
        await p.command(px4.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        st = Streamer(p, att_target(p, 0.55), hz=250)
        await asyncio.sleep(0.1)
        assert (await p.set_mode(px4.MAIN_OFFBOARD)).result == 0
        await asyncio.sleep(0.8)
        text = asyncio.ensure_future(p.wait_for("STATUSTEXT", lambda t: "Failsafe" in t.text, timeout=3))
        st.stop()
        hb = await p.wait_for("HEARTBEAT", lambda h: px4.mode_name_from_custom(h.custom_mode) == "AUTO.LAND", 3)
        await text
        ap = s.autopilot
        dt = (ap.failsafe_t_us - ap.last_live_us) * 1e-6
        assert 1.0 <= dt <= 1.0 + 0.004, dt
        assert hb.system_status == px4.MAV_STATE_CRITICAL
        await _stop(s, task, p)

    run(main())


def test_malformed_barrage_leaves_it_flying():
    async def main():
        s, task, p = await _start(speed=2.0)
        await p.command(px4.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        await p.command(px4.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, NAN)
        await p.wait_for("HEARTBEAT", lambda h: px4.mode_name_from_custom(h.custom_mode) == "AUTO.LOITER", 10)
        rng = random.Random(1)
        good = p.mav.set_attitude_target_encode(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.9)
        frame = bytearray(p.link.codec.encode(good))
        evil = Codec(255, 190)
        sent = 0
        for i in range(3000):
            k = i % 8
            if k == 0:
                data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
            elif k == 1:
                data = bytes(frame[: rng.randrange(1, len(frame))])
            elif k == 2:
                f = bytearray(frame)
                f[rng.randrange(len(f))] ^= 1 << rng.randrange(8)
                data = bytes(f)
            elif k == 3:  # NaN setpoint, well-formed
                data = evil.encode(evil.mav.set_attitude_target_encode(0, 1, 1, 7, [NAN, 0, 0, 0], 0, 0, 0, NAN))
            elif k == 4:  # wrong target
                data = evil.encode(evil.mav.set_attitude_target_encode(0, 42, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.9))
            elif k == 5:  # MAVLink 1
                data = evil.mav.heartbeat_encode(6, 8, 0, 0, 0).pack(evil.mav, force_mavlink1=True)
            elif k == 6:  # unknown message id
                f = bytearray(evil.encode(evil.mav.heartbeat_encode(6, 8, 0, 0, 0)))
                f[7:10] = b"\xee\xee\x0e"
                data = bytes(f)
            else:  # inf actuator controls
                data = evil.encode(evil.mav.set_actuator_control_target_encode(0, 0, 1, 1, [math.inf, 0, 0, 2, 0, 0, 0, 0]))
            p.link.send_frame(data)
            sent += 1
            if i % 100 == 0:
                await asyncio.sleep(0.005)
        await asyncio.sleep(0.5)
        c = s.links[0].link.counters
        assert c["garbage"] > 0 and c["truncated"] > 0 and c["bad_crc"] > 0
        assert c["mavlink1"] > 0 and c["unknown_id"] > 0
        assert s.counters["setpoint_nonfinite"] > 0 and s.counters["wrong_target"] > 0
        assert s.autopilot.mode != px4.MAIN_OFFBOARD and s.autopilot.armed
        x = s.vehicle.x
        assert all(math.isfinite(v) for v in x)
        assert abs(x[10] - 2.5) < 0.3  # still holding its altitude
        st = asyncio.ensure_future(p.wait_for("STATUSTEXT", lambda t: "rx drops" in t.text, timeout=15))
        await st  # the drop counters are reported over MAVLink
        assert "bad_crc" in s.summary()
        await _stop(s, task, p)

    run(main(), timeout=90)
