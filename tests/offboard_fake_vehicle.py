"""A deliberately small PX4-like vehicle for client-level tests of the offboard shell (not the bundled SITL).

It speaks just enough MAVLink (HEARTBEAT, ATTITUDE, LOCAL_POSITION_NED, EXTENDED_SYS_STATE, COMMAND_ACK) over
a real UDP socket, in lockstep: the state at t is published, then the vehicle waits for a setpoint stamped t
before it steps. Its "physics" is a kinematic toy (attitude follows the setpoint, thrust accelerates along
the body axis), enough to close a loop and make every setpoint depend on the previous ones. Test knobs:
``mute()`` (stop sending anything), ``force_mode(custom_mode)`` (a pilot takeover).
"""
from __future__ import annotations

import asyncio
import math

from quadfo_mav import frames
from quadfo_mav.mavlink import px4
from quadfo_mav.mavlink.codec import Codec, mavlink2 as m
from quadfo_mav.mavlink.link import open_link

HOLD = px4.custom_mode(px4.MAIN_AUTO, px4.SUB_AUTO_LOITER)
OFFBOARD = px4.custom_mode(px4.MAIN_OFFBOARD)
LAND = px4.custom_mode(px4.MAIN_AUTO, px4.SUB_AUTO_LAND)


class FakeVehicle:
    def __init__(self, hover_thrust: float = 0.5, mass_kg: float = 2.0, g: float = 9.8):
        self.t_ms = 0
        self.period_ms = 10
        self.mode = HOLD
        self.armed = False
        self.pos = [0.0, 0.0, 0.0]  # NED
        self.vel = [0.0, 0.0, 0.0]
        self.euler = (0.0, 0.0, 0.0)
        self.thrust = 0.0
        self.hover = hover_thrust
        self.g = g
        self.muted = False
        self.link = None
        self.setpoints = 0
        self.stream_ms = 0
        self._hb_task = None
        self.commands = []

    async def start(self):
        self.link = await open_link("udpin:127.0.0.1:0", codec=Codec(1, 1))
        self.link.set_handler(self._rx)
        self._hb_task = asyncio.create_task(self._heartbeats())
        return f"udpout:127.0.0.1:{self.link.local_address[1]}"

    def close(self):
        if self._hb_task:
            self._hb_task.cancel()
        if self.link:
            self.link.close()

    def mute(self):
        self.muted = True

    def force_mode(self, mode):
        self.mode = mode
        self._send(self._heartbeat())

    def _send(self, msg):
        if not self.muted and self.link is not None:
            self.link.send(msg)

    def _heartbeat(self):
        main, sub = px4.decode_custom_mode(self.mode)
        return m.MAVLink_heartbeat_message(px4.MAV_TYPE_QUADROTOR, px4.MAV_AUTOPILOT_PX4,
                                           px4.base_mode(main, sub, self.armed), self.mode,
                                           px4.MAV_STATE_ACTIVE if self.armed else px4.MAV_STATE_STANDBY, 3)

    async def _heartbeats(self):
        """HEARTBEAT every 0.2 s of wall time; in AUTO.LAND the vehicle steps on its own (no lockstep partner)."""
        n = 0
        while True:
            if n % 100 == 0:
                self._send(self._heartbeat())
            if self.mode == LAND and not self.muted:
                self.step()
            n += 1
            await asyncio.sleep(0.002)

    def publish(self):
        r, p, y = self.euler
        self._send(m.MAVLink_local_position_ned_message(self.t_ms, *self.pos, *self.vel))
        self._send(m.MAVLink_attitude_message(self.t_ms, r, p, y, 0.0, 0.0, 0.0))
        if self.t_ms % 200 == 0:
            landed = px4.MAV_LANDED_STATE_ON_GROUND if self.pos[2] >= 0 and self.vel[2] >= 0 else px4.MAV_LANDED_STATE_IN_AIR
            self._send(m.MAVLink_extended_sys_state_message(0, landed))

    def step(self):
        dt = self.period_ms / 1000.0
        if self.mode == LAND:
            self.euler = (0.0, 0.0, self.euler[2])
            self.vel = [0.0, 0.0, 0.5 if self.pos[2] < 0 else 0.0]
        elif self.armed:
            r, p, y = self.euler
            a = self.g * self.thrust / self.hover
            acc = (-a * (math.cos(r) * math.sin(p) * math.cos(y) + math.sin(r) * math.sin(y)),
                   -a * (math.cos(r) * math.sin(p) * math.sin(y) - math.sin(r) * math.cos(y)),
                   self.g - a * math.cos(r) * math.cos(p))
            self.vel = [v + ai * dt for v, ai in zip(self.vel, acc)]
        for i in range(3):
            self.pos[i] += self.vel[i] * dt
        if self.pos[2] > 0:
            self.pos[2], self.vel = 0.0, [0.0, 0.0, 0.0]
            if self.mode == LAND and self.armed:
                self.armed = False
        self.t_ms += self.period_ms
        self.publish()

    def _ack(self, cmd, result):
        self._send(m.MAVLink_command_ack_message(cmd, result, 0, 0, 1, 191))

    def _rx(self, rx):
        msg = rx.msg
        if self.muted:
            return
        t = msg.get_type()
        if t == "HEARTBEAT" and self.t_ms == 0 and not self.setpoints:
            self.publish()
        elif t == "COMMAND_LONG":
            c = msg.command
            self.commands.append(c)
            if c == px4.MAV_CMD_SET_MESSAGE_INTERVAL:
                if int(msg.param1) == m.MAVLINK_MSG_ID_ATTITUDE and msg.param2 > 0:
                    self.period_ms = max(1, int(round(msg.param2 / 1000)))
                if int(msg.param1) in (m.MAVLINK_MSG_ID_SYS_STATUS, m.MAVLINK_MSG_ID_GPS_RAW_INT) and msg.param2 > 0:
                    self._ack(c, px4.MAV_RESULT_UNSUPPORTED)  # streams it never sends: says so
                else:
                    self._ack(c, px4.MAV_RESULT_ACCEPTED)
            elif c == px4.MAV_CMD_DO_SET_MODE:
                mode = px4.custom_mode(int(msg.param2), int(msg.param3))
                if mode == OFFBOARD and self.stream_ms < 1000:
                    self._ack(c, px4.MAV_RESULT_TEMPORARILY_REJECTED)
                else:
                    self.mode = mode
                    self._ack(c, px4.MAV_RESULT_ACCEPTED)
            elif c == px4.MAV_CMD_COMPONENT_ARM_DISARM:
                self.armed = msg.param1 == 1
                self._ack(c, px4.MAV_RESULT_ACCEPTED)
            elif c == px4.MAV_CMD_NAV_LAND:
                self.mode = LAND
                self._ack(c, px4.MAV_RESULT_ACCEPTED)
            else:
                self._ack(c, px4.MAV_RESULT_UNSUPPORTED)
        elif t == "SET_ATTITUDE_TARGET":
            if msg.time_boot_ms != self.t_ms:
                return
            self.setpoints += 1
            self.stream_ms += self.period_ms
            if self.mode == OFFBOARD:
                e = frames.quat_to_euler(tuple(msg.q))
                self.euler, self.thrust = e, msg.thrust
            self.step()
