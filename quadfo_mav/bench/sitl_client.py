"""A minimal blocking lockstep client: the other side of the protocol of docs/sitl.md, for benchmarks
(:func:`sitl.server.measure_lockstep_cost` runs it in a process of its own or in a thread).

Imports only the MAVLink shell, so that a spawned process starts fast. ``run(port, periods, period_us,
mode, telemetry)`` talks to a SITL listening on ``udpin:127.0.0.1:port``: engages lockstep with
SET_MESSAGE_INTERVAL(ATTITUDE, period_us), force-arms, switches to OFFBOARD and answers ``periods``
frames with SET_ACTUATOR_CONTROL_TARGET (``mode='actuator'``) or SET_ATTITUDE_TARGET (``'attitude'``) at
hover; ``telemetry='lockstep'`` first turns every other stream off.
"""

from __future__ import annotations

from quadfo_mav.mavlink import px4
from quadfo_mav.mavlink.codec import Codec
from quadfo_mav.mavlink.codec import mavlink2 as m

from sitl.params import STREAM_RATE_PARAMS

LOCKSTEP_MSGS = ("ATTITUDE", "LOCAL_POSITION_NED")
STREAMS = list(STREAM_RATE_PARAMS) + ["GPS_RAW_INT", "SYSTEM_TIME"]


def run_in_process(port, periods, period_us, mode, telemetry) -> None:
    try:
        run(port, periods, period_us, mode, telemetry)
    except Exception:  # pragma: no cover
        import traceback

        traceback.print_exc()


def run(port: int, periods: int, period_us: int, mode: str, telemetry: str) -> None:
    """A blocking, minimal lockstep client (the other side of the protocol, for the benchmark)."""
    import socket

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(2.0)
    addr = ("127.0.0.1", port)
    c = Codec(255, 190)
    mav = c.mav

    def send(msg):
        sock.sendto(c.encode(msg), addr)

    def cmd(command, *p):
        p = list(p) + [0.0] * (7 - len(p))
        send(mav.command_long_encode(1, 1, command, 0, *p))

    send(mav.heartbeat_encode(px4.MAV_TYPE_ONBOARD_CONTROLLER, px4.MAV_AUTOPILOT_INVALID, 0, 0, 0))
    if telemetry == "lockstep":
        for name in STREAMS:
            if name not in LOCKSTEP_MSGS:
                cmd(px4.MAV_CMD_SET_MESSAGE_INTERVAL, getattr(m, "MAVLINK_MSG_ID_" + name), -1)
    cmd(px4.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_ATTITUDE, period_us)
    hover = 0.5
    acts = [0.0, 0.0, 0.0, hover, 0.0, 0.0, 0.0, 0.0]
    n = 0
    armed = False
    while n < periods:
        try:
            data, _ = sock.recvfrom(65536)
        except socket.timeout:
            return
        for msg in c.decode(data):
            if msg.get_msgId() != m.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
                continue
            t_ms = msg.time_boot_ms
            if n == 2 and not armed:
                cmd(px4.MAV_CMD_COMPONENT_ARM_DISARM, 1, px4.ARM_FORCE_MAGIC)
                armed = True
            if mode == "actuator":
                send(mav.set_actuator_control_target_encode(t_ms * 1000, 0, 1, 1, acts))
            else:
                send(mav.set_attitude_target_encode(t_ms, 1, 1, px4.ATT_MASK_ATTITUDE_THRUST, [1, 0, 0, 0], 0, 0, 0,
                                                    hover))
            if n == 4:
                cmd(px4.MAV_CMD_DO_SET_MODE, 1, px4.MAIN_OFFBOARD, 0)
            n += 1
    sock.close()
