"""MAVLink → vehicle: what the SITL does with each received message (no sockets, no clock).

Every COMMAND_LONG / COMMAND_INT addressed to us (target system 1 or 0, component 1 or 0) is answered with
one COMMAND_ACK: ACCEPTED, TEMPORARILY_REJECTED (a state that may change: arming checks, mode switch
without a setpoint stream, ...), DENIED (a parameter out of range or not finite) or UNSUPPORTED (a command
we do not implement). Messages for other systems/components are dropped and counted ``wrong_target``.

Setpoints (SET_ATTITUDE_TARGET, SET_POSITION_TARGET_LOCAL_NED, SET_ACTUATOR_CONTROL_TARGET) must name
our system and component (or component 0); rejected ones are counted ``setpoint_<reason>``
(``nonfinite``, ``bad_quaternion``, ``invalid``, ``out_of_range``) and never applied; accepted ones may
acknowledge a lockstep frame (:mod:`sitl.server`).
"""

from __future__ import annotations

import math

from quadfo_mav.mavlink import px4
from quadfo_mav.mavlink.codec import mavlink2 as m

from .params import ParamError
from .telemetry import STREAMABLE

_ACK = m.MAVLink_command_ack_message

# message ids
HEARTBEAT = m.MAVLINK_MSG_ID_HEARTBEAT
COMMAND_LONG = m.MAVLINK_MSG_ID_COMMAND_LONG
COMMAND_INT = m.MAVLINK_MSG_ID_COMMAND_INT
SET_MODE = m.MAVLINK_MSG_ID_SET_MODE
SET_ATTITUDE_TARGET = m.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET
SET_POSITION_TARGET_LOCAL_NED = m.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED
SET_ACTUATOR_CONTROL_TARGET = m.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET
PARAM_REQUEST_LIST = m.MAVLINK_MSG_ID_PARAM_REQUEST_LIST
PARAM_REQUEST_READ = m.MAVLINK_MSG_ID_PARAM_REQUEST_READ
PARAM_SET = m.MAVLINK_MSG_ID_PARAM_SET
TIMESYNC = m.MAVLINK_MSG_ID_TIMESYNC
PING = m.MAVLINK_MSG_ID_PING
MISSION_REQUEST_LIST = m.MAVLINK_MSG_ID_MISSION_REQUEST_LIST
MISSION_COUNT = m.MAVLINK_MSG_ID_MISSION_COUNT
MISSION_CLEAR_ALL = m.MAVLINK_MSG_ID_MISSION_CLEAR_ALL


class Dispatcher:
    """Routes one received message. ``sitl`` is the :class:`sitl.server.Sitl` (or a test double)."""

    def __init__(self, sitl) -> None:
        self.s = sitl
        self.sysid = sitl.sysid
        self.compid = sitl.compid
        self.table = {
            HEARTBEAT: self._heartbeat,
            COMMAND_LONG: self._command_long,
            COMMAND_INT: self._command_int,
            SET_MODE: self._set_mode,
            SET_ATTITUDE_TARGET: self._set_attitude_target,
            SET_POSITION_TARGET_LOCAL_NED: self._set_position_target,
            SET_ACTUATOR_CONTROL_TARGET: self._set_actuator_target,
            PARAM_REQUEST_LIST: self._param_request_list,
            PARAM_REQUEST_READ: self._param_request_read,
            PARAM_SET: self._param_set,
            TIMESYNC: self._timesync,
            PING: self._ping,
            MISSION_REQUEST_LIST: self._mission_request_list,
            MISSION_COUNT: self._mission_count,
            MISSION_CLEAR_ALL: self._mission_clear_all,
        }

    # ------------------------------------------------------------------ entry
    def handle(self, ls, rx) -> None:
        msg = rx.msg
        h = msg._header  # what get_srcSystem/get_srcComponent/get_msgId read, once (every setpoint comes here)
        src = (h.srcSystem, h.srcComponent)
        c = self.s.counters
        if src[0] == 0:
            c["from_sysid0"] += 1  # MAVSDK ignores these too
            return
        if src[0] == self.sysid and src[1] == self.compid:
            c["own_echo"] += 1  # our own frames looped back
            return
        fn = self.table.get(h.msgId)
        if fn is None:
            c["rx_ignored"] += 1
            return
        try:
            fn(ls, src, msg, rx)
        except Exception:  # a message must never take the vehicle down
            c["handler_error"] += 1
            import logging

            logging.getLogger(__name__).exception("SITL: handling %s failed", msg.get_type())

    def _for_us(self, ts: int, tc: int) -> bool:
        if ts not in (0, self.sysid) or tc not in (0, self.compid):
            self.s.counters["wrong_target"] += 1
            return False
        return True

    def _for_us_strict(self, ts: int, tc: int) -> bool:
        if ts != self.sysid or tc not in (0, self.compid):
            self.s.counters["wrong_target"] += 1
            return False
        return True

    # ------------------------------------------------------------------ heartbeat, time, ping
    def _heartbeat(self, ls, src, msg, rx) -> None:
        self.s.peer_heartbeat(ls, src, msg, rx)

    def _timesync(self, ls, src, msg, rx) -> None:
        if msg.tc1 == 0:
            ls.send(m.MAVLink_timesync_message(self.s.vehicle.t_us * 1000, msg.ts1))

    def _ping(self, ls, src, msg, rx) -> None:
        if msg.target_system == 0:
            ls.send(m.MAVLink_ping_message(msg.time_usec, msg.seq, src[0], src[1]))

    # ------------------------------------------------------------------ commands
    def _ack(self, ls, src, cmd: int, result: int) -> None:
        self.s.counters[f"ack_{result}"] += 1
        ls.send(_ACK(cmd, result, 0, 0, src[0], src[1]))

    def _command_long(self, ls, src, msg, rx) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        self._command(ls, src, msg.command, p)

    def _command_int(self, ls, src, msg, rx) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        p = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        self._command(ls, src, msg.command, p)

    def _command(self, ls, src, cmd: int, p: tuple) -> None:
        s = self.s
        if cmd == px4.MAV_CMD_SET_MESSAGE_INTERVAL:
            self._ack(ls, src, cmd, s.set_message_interval(ls, src, p[0], p[1]))
        elif cmd == px4.MAV_CMD_REQUEST_MESSAGE:
            self._request_message(ls, src, cmd, p[0], p[1])
        elif cmd == px4.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            if not math.isfinite(p[0]):
                self._ack(ls, src, cmd, px4.MAV_RESULT_DENIED)
                return
            self._ack(ls, src, cmd, px4.MAV_RESULT_ACCEPTED)
            if p[0] >= 1:
                ls.send(s.builders.autopilot_version())
        elif cmd == px4.MAV_CMD_GET_HOME_POSITION:
            self._ack(ls, src, cmd, px4.MAV_RESULT_ACCEPTED)
            ls.send(s.builders.home_position())
        else:
            result = s.autopilot.command(cmd, p)
            self._ack(ls, src, cmd, result)
        s.flush_events()

    def _request_message(self, ls, src, cmd, msgid_f: float, p2: float) -> None:
        if not math.isfinite(msgid_f) or msgid_f != int(msgid_f) or not 0 <= msgid_f <= 0xFFFFFF:
            self._ack(ls, src, cmd, px4.MAV_RESULT_DENIED)
            return
        msgid = int(msgid_f)
        b = self.s.builders
        name = b.by_id.get(msgid)
        if name is None:
            self._ack(ls, src, cmd, px4.MAV_RESULT_UNSUPPORTED)
            return
        self._ack(ls, src, cmd, px4.MAV_RESULT_ACCEPTED)
        ls.send(b.by_name[name]())

    def _set_mode(self, ls, src, msg, rx) -> None:
        if msg.target_system != self.sysid:
            self.s.counters["wrong_target"] += 1
            return
        if not msg.base_mode & px4.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self._ack(ls, src, px4.MAV_CMD_DO_SET_MODE, px4.MAV_RESULT_DENIED)
            return
        main, sub = px4.decode_custom_mode(msg.custom_mode)
        self._ack(ls, src, px4.MAV_CMD_DO_SET_MODE, self.s.autopilot.set_mode(main, sub))
        self.s.flush_events()

    # ------------------------------------------------------------------ setpoints
    def _verdict(self, ls, src, verdict: str, t_us: int) -> None:
        c = self.s.counters
        if verdict == "ok":
            c["setpoint_ok"] += 1
        elif verdict == "not_live":
            c["setpoint_not_live"] += 1
        else:
            c[f"setpoint_{verdict}"] += 1
        s = self.s
        if s.autopilot.events:  # rarely: most setpoints say nothing
            s.flush_events()
        s.setpoint_received(ls, src, t_us)

    def _set_attitude_target(self, ls, src, msg, rx) -> None:
        if not self._for_us_strict(msg.target_system, msg.target_component):
            return
        v = self.s.autopilot.attitude_setpoint(
            self.s.vehicle.t_us, msg.type_mask, tuple(msg.q),
            (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate), msg.thrust, tuple(getattr(msg, "thrust_body", (0.0, 0.0, 0.0))))
        self._verdict(ls, src, v, msg.time_boot_ms * 1000)

    def _set_position_target(self, ls, src, msg, rx) -> None:
        if not self._for_us_strict(msg.target_system, msg.target_component):
            return
        v = self.s.autopilot.position_setpoint(
            self.s.vehicle.t_us, msg.coordinate_frame, msg.type_mask, (msg.x, msg.y, msg.z),
            (msg.vx, msg.vy, msg.vz), (msg.afx, msg.afy, msg.afz), msg.yaw, msg.yaw_rate)
        self._verdict(ls, src, v, msg.time_boot_ms * 1000)

    def _set_actuator_target(self, ls, src, msg, rx) -> None:
        if not self._for_us_strict(msg.target_system, msg.target_component):
            return
        v = self.s.autopilot.actuator_setpoint(self.s.vehicle.t_us, msg.group_mlx, tuple(msg.controls))
        self._verdict(ls, src, v, msg.time_usec)

    # ------------------------------------------------------------------ parameters
    def _param_value(self, i: int) -> object:
        t = self.s.params
        name, wire, ptype = t.wire(i)
        return m.MAVLink_param_value_message(name.encode('ascii'), wire, ptype, len(t), i)

    def _param_request_list(self, ls, src, msg, rx) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        for i in range(len(self.s.params)):
            ls.send(self._param_value(i))

    def _param_request_read(self, ls, src, msg, rx) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        t = self.s.params
        if msg.param_index >= 0:
            if msg.param_index >= len(t):
                self.s.counters["param_unknown"] += 1
                return
            ls.send(self._param_value(msg.param_index))
            return
        i = t.index.get(px4.param_id_str(msg.param_id))
        if i is None:
            self.s.counters["param_unknown"] += 1
            return
        ls.send(self._param_value(i))

    def _param_set(self, ls, src, msg, rx) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        t = self.s.params
        name = px4.param_id_str(msg.param_id)
        i = t.index.get(name)
        if i is None:
            self.s.counters["param_unknown"] += 1
            self.s.say(px4.MAV_SEVERITY_WARNING, f"unknown parameter {name}")
            return
        try:
            t.set_from_wire(name, msg.param_value, msg.param_type)
        except ParamError as e:
            self.s.counters["param_rejected"] += 1
            self.s.say(px4.MAV_SEVERITY_WARNING, str(e))
            ls.send(self._param_value(i))
            return
        self.s.broadcast(self._param_value(i))

    # ------------------------------------------------------------------ missions (none)
    def _mission_request_list(self, ls, src, msg, rx) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        ls.send(m.MAVLink_mission_count_message(src[0], src[1], 0, msg.mission_type))

    def _mission_count(self, ls, src, msg, rx) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        ls.send(m.MAVLink_mission_ack_message(src[0], src[1], m.MAV_MISSION_UNSUPPORTED, msg.mission_type))

    def _mission_clear_all(self, ls, src, msg, rx) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        ls.send(m.MAVLink_mission_ack_message(src[0], src[1], m.MAV_MISSION_ACCEPTED, msg.mission_type))


def streamable(name: str) -> bool:
    return name in STREAMABLE
