"""PX4 conventions shared by the SITL and the offboard client: one source of truth.

- ``custom_mode``: PX4 packs ``union {struct {uint16 reserved; uint8 main_mode; uint8 sub_mode}; uint32}``,
  i.e. ``custom_mode = main << 16 | sub << 24``. :func:`custom_mode`, :func:`decode_custom_mode`,
  :func:`mode_name` ("OFFBOARD", "AUTO.LOITER", ...) and :func:`mode_from_name`.
- ``base_mode`` as PX4 fills it (:func:`base_mode`), the armed bit (:func:`is_armed`).
- PARAM values: PX4 sends INT32 parameters byte-wise (the int's 4 bytes copied into the float field,
  ``param_type`` = ``MAV_PARAM_TYPE_INT32``): :func:`param_to_wire` / :func:`param_from_wire`.
- Offboard setpoint type masks (``ATTITUDE_TARGET_TYPEMASK``, ``POSITION_TARGET_TYPEMASK``) and
  the MAV_* enum values both ends use, re-exported from pymavlink's common dialect.
"""

from __future__ import annotations

import math
import struct
from typing import Optional

from pymavlink.dialects.v20 import common as _m

# ---------------------------------------------------------------- identity
SYSTEM_ID = 1
AUTOPILOT_COMPONENT_ID = _m.MAV_COMP_ID_AUTOPILOT1  # 1
ONBOARD_COMPONENT_ID = _m.MAV_COMP_ID_ONBOARD_COMPUTER  # 191
GCS_SYSTEM_ID = 255

MAV_TYPE_QUADROTOR = _m.MAV_TYPE_QUADROTOR
MAV_TYPE_ONBOARD_CONTROLLER = _m.MAV_TYPE_ONBOARD_CONTROLLER
MAV_TYPE_GCS = _m.MAV_TYPE_GCS
MAV_AUTOPILOT_PX4 = _m.MAV_AUTOPILOT_PX4  # 12
MAV_AUTOPILOT_INVALID = _m.MAV_AUTOPILOT_INVALID

MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = _m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED  # 1
MAV_MODE_FLAG_TEST_ENABLED = _m.MAV_MODE_FLAG_TEST_ENABLED  # 2
MAV_MODE_FLAG_AUTO_ENABLED = _m.MAV_MODE_FLAG_AUTO_ENABLED  # 4
MAV_MODE_FLAG_GUIDED_ENABLED = _m.MAV_MODE_FLAG_GUIDED_ENABLED  # 8
MAV_MODE_FLAG_STABILIZE_ENABLED = _m.MAV_MODE_FLAG_STABILIZE_ENABLED  # 16
MAV_MODE_FLAG_HIL_ENABLED = _m.MAV_MODE_FLAG_HIL_ENABLED  # 32
MAV_MODE_FLAG_MANUAL_INPUT_ENABLED = _m.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED  # 64
MAV_MODE_FLAG_SAFETY_ARMED = _m.MAV_MODE_FLAG_SAFETY_ARMED  # 128

MAV_STATE_UNINIT = _m.MAV_STATE_UNINIT
MAV_STATE_BOOT = _m.MAV_STATE_BOOT
MAV_STATE_STANDBY = _m.MAV_STATE_STANDBY
MAV_STATE_ACTIVE = _m.MAV_STATE_ACTIVE
MAV_STATE_CRITICAL = _m.MAV_STATE_CRITICAL
MAV_STATE_EMERGENCY = _m.MAV_STATE_EMERGENCY

MAV_LANDED_STATE_UNDEFINED = _m.MAV_LANDED_STATE_UNDEFINED
MAV_LANDED_STATE_ON_GROUND = _m.MAV_LANDED_STATE_ON_GROUND
MAV_LANDED_STATE_IN_AIR = _m.MAV_LANDED_STATE_IN_AIR
MAV_LANDED_STATE_TAKEOFF = _m.MAV_LANDED_STATE_TAKEOFF
MAV_LANDED_STATE_LANDING = _m.MAV_LANDED_STATE_LANDING

# ---------------------------------------------------------------- commands and results
MAV_CMD_COMPONENT_ARM_DISARM = _m.MAV_CMD_COMPONENT_ARM_DISARM  # 400
MAV_CMD_DO_SET_MODE = _m.MAV_CMD_DO_SET_MODE  # 176
MAV_CMD_NAV_TAKEOFF = _m.MAV_CMD_NAV_TAKEOFF  # 22
MAV_CMD_NAV_LAND = _m.MAV_CMD_NAV_LAND  # 21
MAV_CMD_NAV_LOITER_UNLIM = _m.MAV_CMD_NAV_LOITER_UNLIM  # 17
MAV_CMD_NAV_RETURN_TO_LAUNCH = _m.MAV_CMD_NAV_RETURN_TO_LAUNCH  # 20
MAV_CMD_SET_MESSAGE_INTERVAL = _m.MAV_CMD_SET_MESSAGE_INTERVAL  # 511
MAV_CMD_REQUEST_MESSAGE = _m.MAV_CMD_REQUEST_MESSAGE  # 512
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES = _m.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES  # 520
MAV_CMD_DO_FLIGHTTERMINATION = _m.MAV_CMD_DO_FLIGHTTERMINATION  # 185
MAV_CMD_GET_HOME_POSITION = _m.MAV_CMD_GET_HOME_POSITION  # 410
ARM_FORCE_MAGIC = 21196  # param2 of MAV_CMD_COMPONENT_ARM_DISARM: skip checks

MAV_RESULT_ACCEPTED = _m.MAV_RESULT_ACCEPTED
MAV_RESULT_TEMPORARILY_REJECTED = _m.MAV_RESULT_TEMPORARILY_REJECTED
MAV_RESULT_DENIED = _m.MAV_RESULT_DENIED
MAV_RESULT_UNSUPPORTED = _m.MAV_RESULT_UNSUPPORTED
MAV_RESULT_FAILED = _m.MAV_RESULT_FAILED
MAV_RESULT_IN_PROGRESS = _m.MAV_RESULT_IN_PROGRESS

MAV_SEVERITY_EMERGENCY = _m.MAV_SEVERITY_EMERGENCY
MAV_SEVERITY_CRITICAL = _m.MAV_SEVERITY_CRITICAL
MAV_SEVERITY_ERROR = _m.MAV_SEVERITY_ERROR
MAV_SEVERITY_WARNING = _m.MAV_SEVERITY_WARNING
MAV_SEVERITY_NOTICE = _m.MAV_SEVERITY_NOTICE
MAV_SEVERITY_INFO = _m.MAV_SEVERITY_INFO

MAV_FRAME_LOCAL_NED = _m.MAV_FRAME_LOCAL_NED
MAV_FRAME_BODY_NED = _m.MAV_FRAME_BODY_NED
MAV_FRAME_LOCAL_OFFSET_NED = _m.MAV_FRAME_LOCAL_OFFSET_NED
MAV_FRAME_BODY_OFFSET_NED = _m.MAV_FRAME_BODY_OFFSET_NED

MAV_PARAM_TYPE_UINT8 = _m.MAV_PARAM_TYPE_UINT8
MAV_PARAM_TYPE_INT8 = _m.MAV_PARAM_TYPE_INT8
MAV_PARAM_TYPE_UINT16 = _m.MAV_PARAM_TYPE_UINT16
MAV_PARAM_TYPE_INT16 = _m.MAV_PARAM_TYPE_INT16
MAV_PARAM_TYPE_UINT32 = _m.MAV_PARAM_TYPE_UINT32
MAV_PARAM_TYPE_INT32 = _m.MAV_PARAM_TYPE_INT32  # 6
MAV_PARAM_TYPE_REAL32 = _m.MAV_PARAM_TYPE_REAL32  # 9

# ---------------------------------------------------------------- offboard type masks
# SET_ATTITUDE_TARGET.type_mask (ATTITUDE_TARGET_TYPEMASK)
ATT_IGNORE_ROLL_RATE = 1
ATT_IGNORE_PITCH_RATE = 2
ATT_IGNORE_YAW_RATE = 4
ATT_THRUST_BODY_SET = 32
ATT_IGNORE_THRUST = 64
ATT_IGNORE_ATTITUDE = 128
ATT_IGNORE_BODY_RATES = ATT_IGNORE_ROLL_RATE | ATT_IGNORE_PITCH_RATE | ATT_IGNORE_YAW_RATE
ATT_MASK_ATTITUDE_THRUST = 7  # attitude + thrust, rates ignored
ATT_MASK_RATES_THRUST = 128  # body rates + thrust, attitude ignored

# SET_POSITION_TARGET_LOCAL_NED.type_mask (POSITION_TARGET_TYPEMASK)
POS_IGNORE_X, POS_IGNORE_Y, POS_IGNORE_Z = 1, 2, 4
POS_IGNORE_VX, POS_IGNORE_VY, POS_IGNORE_VZ = 8, 16, 32
POS_IGNORE_AX, POS_IGNORE_AY, POS_IGNORE_AZ = 64, 128, 256
POS_FORCE_SET = 512
POS_IGNORE_YAW = 1024
POS_IGNORE_YAW_RATE = 2048
POS_IGNORE_POSITION = POS_IGNORE_X | POS_IGNORE_Y | POS_IGNORE_Z
POS_IGNORE_VELOCITY = POS_IGNORE_VX | POS_IGNORE_VY | POS_IGNORE_VZ
POS_IGNORE_ACCEL = POS_IGNORE_AX | POS_IGNORE_AY | POS_IGNORE_AZ

# SET_ACTUATOR_CONTROL_TARGET group 0 channel layout (PX4 actuator_controls_0)
ACTUATOR_GROUP_FLIGHT_CONTROL = 0
ACT_ROLL, ACT_PITCH, ACT_YAW, ACT_THRUST = 0, 1, 2, 3

# ---------------------------------------------------------------- PX4 modes
MAIN_MANUAL = 1
MAIN_ALTCTL = 2
MAIN_POSCTL = 3
MAIN_AUTO = 4
MAIN_ACRO = 5
MAIN_OFFBOARD = 6
MAIN_STABILIZED = 7
MAIN_RATTITUDE = 8

SUB_NONE = 0
SUB_AUTO_READY = 1
SUB_AUTO_TAKEOFF = 2
SUB_AUTO_LOITER = 3
SUB_AUTO_MISSION = 4
SUB_AUTO_RTL = 5
SUB_AUTO_LAND = 6
SUB_AUTO_FOLLOW_TARGET = 8
SUB_AUTO_PRECLAND = 9
SUB_POSCTL_POSCTL = 0
SUB_POSCTL_ORBIT = 1

_MAIN_NAMES = {
    MAIN_MANUAL: "MANUAL",
    MAIN_ALTCTL: "ALTCTL",
    MAIN_POSCTL: "POSCTL",
    MAIN_AUTO: "AUTO",
    MAIN_ACRO: "ACRO",
    MAIN_OFFBOARD: "OFFBOARD",
    MAIN_STABILIZED: "STABILIZED",
    MAIN_RATTITUDE: "RATTITUDE",
}
_AUTO_SUB_NAMES = {
    SUB_AUTO_READY: "READY",
    SUB_AUTO_TAKEOFF: "TAKEOFF",
    SUB_AUTO_LOITER: "LOITER",
    SUB_AUTO_MISSION: "MISSION",
    SUB_AUTO_RTL: "RTL",
    SUB_AUTO_LAND: "LAND",
    SUB_AUTO_FOLLOW_TARGET: "FOLLOW_TARGET",
    SUB_AUTO_PRECLAND: "PRECLAND",
}
_POSCTL_SUB_NAMES = {SUB_POSCTL_ORBIT: "ORBIT"}

OFFBOARD_CUSTOM_MODE = 0x00060000


def custom_mode(main: int, sub: int = 0) -> int:
    """PX4 custom_mode word for a main/sub mode."""
    if not (0 <= main <= 255 and 0 <= sub <= 255):
        raise ValueError(f"PX4 main/sub mode out of range: {main}/{sub}")
    return (main << 16) | (sub << 24)


def decode_custom_mode(cm: int) -> tuple[int, int]:
    """(main, sub) from a PX4 custom_mode word."""
    cm = int(cm) & 0xFFFFFFFF
    return (cm >> 16) & 0xFF, (cm >> 24) & 0xFF


def mode_name(main: int, sub: int = 0) -> str:
    """'OFFBOARD', 'POSCTL', 'AUTO.LOITER', ... ('UNKNOWN(m,s)' if not a PX4 mode)."""
    base = _MAIN_NAMES.get(main)
    if base is None:
        return f"UNKNOWN({main},{sub})"
    if main == MAIN_AUTO:
        s = _AUTO_SUB_NAMES.get(sub)
        return f"AUTO.{s}" if s else f"AUTO.UNKNOWN({sub})"
    if main == MAIN_POSCTL and sub in _POSCTL_SUB_NAMES:
        return f"POSCTL.{_POSCTL_SUB_NAMES[sub]}"
    return base


def mode_name_from_custom(cm: int) -> str:
    return mode_name(*decode_custom_mode(cm))


def mode_from_name(name: str) -> tuple[int, int]:
    """Inverse of :func:`mode_name` ('HOLD' is accepted for AUTO.LOITER, 'LAND', 'TAKEOFF' too)."""
    n = name.strip().upper()
    aliases = {"HOLD": "AUTO.LOITER", "LOITER": "AUTO.LOITER", "LAND": "AUTO.LAND",
               "TAKEOFF": "AUTO.TAKEOFF", "RTL": "AUTO.RTL", "MISSION": "AUTO.MISSION",
               "POSITION": "POSCTL", "ALTITUDE": "ALTCTL"}
    n = aliases.get(n, n)
    for m, s in _MAIN_NAMES.items():
        if n == s:
            return m, 0
    if n.startswith("AUTO."):
        for sub, s in _AUTO_SUB_NAMES.items():
            if n == "AUTO." + s:
                return MAIN_AUTO, sub
    if n == "POSCTL.ORBIT":
        return MAIN_POSCTL, SUB_POSCTL_ORBIT
    raise ValueError(f"unknown PX4 mode name '{name}'")


def base_mode(main: int, sub: int, armed: bool) -> int:
    """HEARTBEAT.base_mode as PX4 fills it for a multicopter (commander's get_mavlink_mode_state)."""
    bm = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if armed:
        bm |= MAV_MODE_FLAG_SAFETY_ARMED
    if main in (MAIN_MANUAL, MAIN_ACRO, MAIN_RATTITUDE):
        bm |= MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    elif main in (MAIN_STABILIZED, MAIN_ALTCTL, MAIN_POSCTL):
        bm |= MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED
    elif main == MAIN_AUTO:
        bm |= MAV_MODE_FLAG_AUTO_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED | MAV_MODE_FLAG_GUIDED_ENABLED
    elif main == MAIN_OFFBOARD:
        bm |= MAV_MODE_FLAG_AUTO_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED | MAV_MODE_FLAG_GUIDED_ENABLED
    return bm


def is_armed(base_mode_value: int) -> bool:
    return bool(int(base_mode_value) & MAV_MODE_FLAG_SAFETY_ARMED)


# ---------------------------------------------------------------- PARAM encoding
_INT_TYPES = {
    MAV_PARAM_TYPE_UINT8: "<B",
    MAV_PARAM_TYPE_INT8: "<b",
    MAV_PARAM_TYPE_UINT16: "<H",
    MAV_PARAM_TYPE_INT16: "<h",
    MAV_PARAM_TYPE_UINT32: "<I",
    MAV_PARAM_TYPE_INT32: "<i",
}


def param_to_wire(value: float | int, param_type: int) -> float:
    """Value for PARAM_VALUE / PARAM_SET.param_value, PX4 style (integers copied byte-wise).

    A REAL32 value goes as is (rounded to float32); an integer type has its little-endian bytes
    placed in the 4 bytes of the float (zero padded), which may be a NaN or denormal as a float —
    that is how PX4 and its ground stations do it.
    """
    if param_type == MAV_PARAM_TYPE_REAL32:
        return struct.unpack("<f", struct.pack("<f", float(value)))[0]
    fmt = _INT_TYPES.get(param_type)
    if fmt is None:
        raise ValueError(f"unsupported MAVLink param_type {param_type}")
    raw = struct.pack(fmt, int(value)).ljust(4, b"\0")
    return struct.unpack("<f", raw)[0]


def param_from_wire(wire: float, param_type: int) -> float | int:
    """Inverse of :func:`param_to_wire`."""
    if param_type == MAV_PARAM_TYPE_REAL32:
        return float(wire)
    fmt = _INT_TYPES.get(param_type)
    if fmt is None:
        raise ValueError(f"unsupported MAVLink param_type {param_type}")
    raw = struct.pack("<f", wire)
    return struct.unpack(fmt, raw[: struct.calcsize(fmt)])[0]


def param_id_str(param_id) -> str:
    """PARAM_* ``param_id`` (bytes or str, NUL padded to 16) as a str."""
    if isinstance(param_id, (bytes, bytearray)):
        param_id = param_id.decode("ascii", errors="replace")
    return param_id.split("\0", 1)[0]


def finite(*values: float) -> bool:
    """True if every value is a finite number."""
    try:
        return all(math.isfinite(v) for v in values)
    except TypeError:
        return False


def message_interval_hz(interval_us: float) -> Optional[float]:
    """SET_MESSAGE_INTERVAL param2 → rate in Hz; None for 'off' (-1); 0 means 'default'."""
    if interval_us < 0:
        return None
    if interval_us == 0:
        return 0.0
    return 1e6 / interval_us
