"""The SITL's parameter table: PX4 names where PX4 has the parameter, ``QF_``/``SIM_`` otherwise.

Types follow PX4: ``REAL32`` values travel as floats, ``INT32`` values byte-wise (their 4 bytes copied into
the float field, :func:`quadfo_mav.mavlink.px4.param_to_wire`). Every parameter has a range; a PARAM_SET
outside it, non-finite, of the wrong type or on a read-only parameter is refused: the reply is a
PARAM_VALUE carrying the unchanged value plus a STATUSTEXT saying why (what PX4 does). A set value takes
effect at once: the owner registers ``on_change`` callbacks (vehicle constants rebuild the plant,
telemetry rates re-plan the streams, ...).

Indices are the order of :data:`DEFINITIONS` and never change at run time, so PARAM_VALUE's
``param_index``/``param_count`` are stable across a session (what QGroundControl's cache needs).

Vehicle constants (``QF_MASS`` ...) are the SITL's *true* vehicle; changing one changes the physics only
(the client keeps its own model), which is how model mismatch is tested.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Iterable, Optional

from quadfo_mav.mavlink import px4
from quadfo_mav.model import VehicleParams

REAL32 = px4.MAV_PARAM_TYPE_REAL32
INT32 = px4.MAV_PARAM_TYPE_INT32

# COM_OBL_RC_ACT values (PX4)
OBL_POSITION, OBL_ALTITUDE, OBL_MANUAL, OBL_RETURN, OBL_LAND, OBL_HOLD, OBL_TERMINATE, OBL_DISARM = range(8)
OBL_NAMES = ("Position", "Altitude", "Manual", "Return", "Land", "Hold", "Terminate", "Disarm")


@dataclass(frozen=True)
class ParamDef:
    name: str
    ptype: int
    default: float
    lo: float
    hi: float
    unit: str = ""
    desc: str = ""
    readonly: bool = False


# Telemetry streams and their default rates (Hz): PX4's onboard-link defaults (MAVLINK.md).
STREAM_RATE_PARAMS: dict[str, tuple[str, float]] = {
    # message name: (param name, default Hz)
    "HEARTBEAT": ("QF_R_HEARTBEAT", 1.0),
    "ATTITUDE": ("QF_R_ATT", 100.0),
    "ATTITUDE_QUATERNION": ("QF_R_ATT_Q", 50.0),
    "HIGHRES_IMU": ("QF_R_IMU", 50.0),
    "GLOBAL_POSITION_INT": ("QF_R_GPOS", 50.0),
    "LOCAL_POSITION_NED": ("QF_R_LPOS", 30.0),
    "ODOMETRY": ("QF_R_ODOM", 30.0),
    "ATTITUDE_TARGET": ("QF_R_ATT_TGT", 10.0),
    "POSITION_TARGET_LOCAL_NED": ("QF_R_POS_TGT", 10.0),
    "TIMESYNC": ("QF_R_TIMESYNC", 10.0),
    "VFR_HUD": ("QF_R_VFR", 10.0),
    "SYS_STATUS": ("QF_R_SYS", 5.0),
    "EXTENDED_SYS_STATE": ("QF_R_EXT_SYS", 5.0),
    "BATTERY_STATUS": ("QF_R_BATT", 0.5),
    "ESTIMATOR_STATUS": ("QF_R_EST", 1.0),
    "HOME_POSITION": ("QF_R_HOME", 0.5),
}


def definitions(v: VehicleParams) -> list[ParamDef]:
    """Every parameter, defaults taken from the vehicle config where they describe the vehicle."""
    hover = v.weight_n / v.thrust_max_n
    d = [
        # identity (read-only: PX4 needs a reboot for these)
        ParamDef("MAV_SYS_ID", INT32, 1, 1, 250, "", "MAVLink system id", readonly=True),
        ParamDef("MAV_COMP_ID", INT32, 1, 1, 250, "", "MAVLink component id", readonly=True),
        ParamDef("MAV_TYPE", INT32, px4.MAV_TYPE_QUADROTOR, 0, 50, "", "MAV_TYPE", readonly=True),
        ParamDef("SYS_AUTOSTART", INT32, 10016, 0, 9999999, "", "airframe (PX4 SITL quad)", readonly=True),
        ParamDef("COM_RC_IN_MODE", INT32, 4, 0, 4, "", "4: no RC (only MAVLink)", readonly=True),
        # commander / failsafes
        ParamDef("COM_OF_LOSS_T", REAL32, 1.0, 0.0, 60.0, "s", "offboard setpoint loss timeout"),
        ParamDef("COM_OBL_RC_ACT", INT32, OBL_LAND, 0, 7, "",
                 "offboard loss action: 0 Position,1 Altitude,2 Manual,3 Return,4 Land,5 Hold,6 Terminate,7 Disarm"),
        ParamDef("COM_DISARM_LAND", REAL32, 2.0, -1.0, 20.0, "s", "auto-disarm this long after landing (<=0: off)"),
        ParamDef("COM_DISARM_PRFLT", REAL32, 10.0, -1.0, 30.0, "s", "auto-disarm if no takeoff this long after arming (<=0: off)"),
        ParamDef("QF_OFB_MIN_T", REAL32, 0.0, 0.0, 10.0, "s",
                 "setpoint stream must have lasted this long before OFFBOARD is accepted (PX4>=1.14-like: 1.0)"),
        ParamDef("QF_ACT_STALE_T", REAL32, 0.02, 0.0, 1.0, "s",
                 "OFFBOARD actuator (torque) setpoint older than this: level-attitude hold at its thrust until "
                 "the COM_OF_LOSS_T failsafe (0: fly the last torques until then)"),
        ParamDef("QF_SIM_ARM_FAIL", INT32, 0, 0, 1, "", "1: a simulated pre-arm check fails (tests the refusal path)"),
        # multicopter position control limits
        ParamDef("MPC_THR_HOVER", REAL32, round(hover, 6), 0.1, 0.8, "",
                 "hover thrust: SET_ATTITUDE_TARGET thrust u gives T = u m g / MPC_THR_HOVER"),
        ParamDef("MPC_THR_MIN", REAL32, 0.08, 0.0, 0.5, "", "minimum collective thrust in flight (position modes)"),
        ParamDef("MPC_THR_MAX", REAL32, 1.0, 0.1, 1.0, "", "maximum collective thrust (position modes)"),
        ParamDef("MPC_TILTMAX_AIR", REAL32, 45.0, 10.0, 89.0, "deg", "maximum tilt in position modes"),
        ParamDef("MPC_XY_VEL_MAX", REAL32, 12.0, 0.1, 30.0, "m/s", "maximum horizontal speed"),
        ParamDef("MPC_Z_VEL_MAX_UP", REAL32, 3.0, 0.1, 10.0, "m/s", "maximum climb rate"),
        ParamDef("MPC_Z_VEL_MAX_DN", REAL32, 1.5, 0.1, 10.0, "m/s", "maximum descent rate"),
        ParamDef("MPC_LAND_SPEED", REAL32, 0.7, 0.1, 3.0, "m/s", "descent rate in AUTO.LAND"),
        ParamDef("MPC_TKO_SPEED", REAL32, 1.5, 0.1, 5.0, "m/s", "climb rate in AUTO.TAKEOFF"),
        ParamDef("MIS_TAKEOFF_ALT", REAL32, 2.5, 0.5, 100.0, "m", "default takeoff altitude (above home)"),
        ParamDef("RTL_RETURN_ALT", REAL32, 10.0, 0.5, 150.0, "m", "return altitude above home"),
        ParamDef("MC_ROLLRATE_MAX", REAL32, 220.0, 10.0, 1800.0, "deg/s", "body-rate setpoint limit, roll"),
        ParamDef("MC_PITCHRATE_MAX", REAL32, 220.0, 10.0, 1800.0, "deg/s", "body-rate setpoint limit, pitch"),
        ParamDef("MC_YAWRATE_MAX", REAL32, 200.0, 10.0, 1800.0, "deg/s", "body-rate setpoint limit, yaw"),
        # the true vehicle (defaults: config/vehicle.yaml)
        ParamDef("QF_MASS", REAL32, v.mass_kg, 0.05, 1000.0, "kg", "true mass"),
        ParamDef("QF_IXX", REAL32, v.inertia_kg_m2[0], 1e-5, 1000.0, "kg m2", "true Ixx"),
        ParamDef("QF_IYY", REAL32, v.inertia_kg_m2[1], 1e-5, 1000.0, "kg m2", "true Iyy"),
        ParamDef("QF_IZZ", REAL32, v.inertia_kg_m2[2], 1e-5, 1000.0, "kg m2", "true Izz"),
        ParamDef("QF_ARM_LEN", REAL32, v.arm_length_m, 0.01, 10.0, "m", "true arm length"),
        ParamDef("QF_TWR", REAL32, v.thrust_to_weight, 1.05, 20.0, "", "true thrust-to-weight ratio"),
        ParamDef("QF_MOT_TAU", REAL32, v.motor_time_constant_s, 0.001, 1.0, "s", "true motor time constant"),
        ParamDef("QF_DRAG_XY", REAL32, v.drag_translational_n_s_m[0], 0.0, 100.0, "N s/m", "true translational drag x, y"),
        ParamDef("QF_DRAG_Z", REAL32, v.drag_translational_n_s_m[2], 0.0, 100.0, "N s/m", "true translational drag z"),
        # simulation
        ParamDef("SIM_DIST_SCALE", REAL32, 1.0, 0.0, 10.0, "", "scale of the scenario's disturbances (0: none)"),
        ParamDef("SIM_POS_NOISE", REAL32, 0.0, 0.0, 10.0, "m", "published position noise (1 sigma)"),
        ParamDef("SIM_VEL_NOISE", REAL32, 0.0, 0.0, 10.0, "m/s", "published velocity noise (1 sigma)"),
        ParamDef("SIM_ATT_NOISE", REAL32, 0.0, 0.0, 1.0, "rad", "published attitude noise (1 sigma)"),
        ParamDef("SIM_GYRO_NOISE", REAL32, 0.0, 0.0, 10.0, "rad/s", "published body-rate noise (1 sigma)"),
        ParamDef("SIM_BAT_DRAIN", REAL32, 60.0, 1.0, 100000.0, "s", "battery drain time when armed (PX4 SITL)"),
        ParamDef("SIM_BAT_MIN_PCT", REAL32, 50.0, 0.0, 100.0, "%", "battery never drains below this (PX4 SITL)"),
        ParamDef("BAT1_N_CELLS", INT32, 4, 1, 14, "", "battery cells"),
        ParamDef("BAT1_CAPACITY", REAL32, 5000.0, 0.0, 100000.0, "mAh", "battery capacity"),
        ParamDef("BAT_CRIT_THR", REAL32, 0.07, 0.0, 0.5, "", "arming refused below this remaining fraction"),
        # home (fixed, the PX4 SITL default location)
        ParamDef("QF_HOME_LAT", INT32, 473977420, -900000000, 900000000, "degE7", "home latitude"),
        ParamDef("QF_HOME_LON", INT32, 85455940, -1800000000, 1800000000, "degE7", "home longitude"),
        ParamDef("QF_HOME_ALT", REAL32, 488.0, -500.0, 9000.0, "m", "home altitude AMSL"),
    ]
    for msg, (pname, hz) in STREAM_RATE_PARAMS.items():
        d.append(ParamDef(pname, REAL32, hz, 0.0, 1000.0, "Hz", f"default {msg} rate on every link (0: off)"))
    return d


def _f32(x: float) -> float:
    return px4.param_to_wire(x, REAL32)


class ParamError(ValueError):
    """A parameter value that is refused (the message is the STATUSTEXT)."""


class ParamTable:
    """Values of :func:`definitions`, with PX4 wire encoding and change callbacks."""

    def __init__(self, vehicle: VehicleParams, overrides: Optional[dict[str, float]] = None) -> None:
        self.defs = definitions(vehicle)
        self.index = {p.name: i for i, p in enumerate(self.defs)}
        self.values: list[float] = [_f32(p.default) if p.ptype == REAL32 else int(p.default) for p in self.defs]
        self._callbacks: list[Callable[[str, float], None]] = []
        for name, value in (overrides or {}).items():
            self.set(name, value, allow_readonly=True)

    def __len__(self) -> int:
        return len(self.defs)

    def __contains__(self, name: str) -> bool:
        return name in self.index

    def __getitem__(self, name: str) -> float:
        return self.values[self.index[name]]

    def get(self, name: str, default=None):
        i = self.index.get(name)
        return default if i is None else self.values[i]

    def on_change(self, fn: Callable[[str, float], None]) -> None:
        self._callbacks.append(fn)

    def names(self) -> Iterable[str]:
        return (p.name for p in self.defs)

    def set(self, name: str, value: float, *, allow_readonly: bool = False) -> float:
        """Set a value (checked); returns the stored value; ParamError with a one-line reason."""
        i = self.index.get(name)
        if i is None:
            raise ParamError(f"unknown parameter {name}")
        pd = self.defs[i]
        if pd.readonly and not allow_readonly:
            raise ParamError(f"param {name} is read-only")
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ParamError(f"param {name}: {value!r} is not a number") from None
        if not math.isfinite(v):
            raise ParamError(f"param {name}: {value!r} is not finite")
        if pd.ptype == INT32:
            if v != int(v):
                raise ParamError(f"param {name}: {value!r} is not an integer")
            v = int(v)
            lo, hi = pd.lo, pd.hi
        else:
            v = _f32(v)  # float32 like PX4 stores it
            lo, hi = _f32(pd.lo), _f32(pd.hi)
        if v < lo or v > hi:
            raise ParamError(f"param {name}: {value:g} out of range [{pd.lo:g}, {pd.hi:g}] {pd.unit}".rstrip())
        old = self.values[i]
        self.values[i] = v
        if v != old:
            for cb in self._callbacks:
                cb(name, v)
        return v

    # ---------------------------------------------------------------- MAVLink side
    def wire(self, i: int) -> tuple[str, float, int]:
        """(param_id, param_value as sent, param_type) of index i, PX4 encoding."""
        pd = self.defs[i]
        return pd.name, px4.param_to_wire(self.values[i], pd.ptype), pd.ptype

    def set_from_wire(self, name: str, wire_value: float, wire_type: int) -> float:
        """A PARAM_SET: decode per the parameter's own type and set (ParamError if refused).

        INT32 values are decoded byte-wise (PX4). A sender that cast the integer to float instead
        (pymavlink's ``param_set_send`` does) is recognised when the byte-wise reading is out of range
        but the float is a whole number inside it, and accepted.
        """
        i = self.index.get(name)
        if i is None:
            raise ParamError(f"unknown parameter {name}")
        pd = self.defs[i]
        if pd.ptype == INT32:
            if wire_type not in (INT32, REAL32, px4.MAV_PARAM_TYPE_UINT32, px4.MAV_PARAM_TYPE_INT16,
                                 px4.MAV_PARAM_TYPE_UINT16, px4.MAV_PARAM_TYPE_INT8, px4.MAV_PARAM_TYPE_UINT8):
                raise ParamError(f"param {name}: unsupported type {wire_type}")
            v = px4.param_from_wire(wire_value, INT32) if wire_type != REAL32 else None
            if v is None or not (pd.lo <= v <= pd.hi):
                if math.isfinite(wire_value) and float(wire_value).is_integer() and pd.lo <= wire_value <= pd.hi:
                    v = int(wire_value)
                elif v is None:
                    v = wire_value
            return self.set(name, v)
        if wire_type != REAL32:
            raise ParamError(f"param {name} is REAL32, got type {wire_type}")
        return self.set(name, wire_value)

    def vehicle(self, base: VehicleParams) -> VehicleParams:
        """The true vehicle: ``base`` with the QF_* constants applied."""
        g = self
        return base.replace(
            mass_kg=g["QF_MASS"],
            inertia_kg_m2=(g["QF_IXX"], g["QF_IYY"], g["QF_IZZ"]),
            arm_length_m=g["QF_ARM_LEN"],
            thrust_to_weight=g["QF_TWR"],
            motor_time_constant_s=g["QF_MOT_TAU"],
            drag_translational_n_s_m=(g["QF_DRAG_XY"], g["QF_DRAG_XY"], g["QF_DRAG_Z"]),
        )


VEHICLE_PARAMS = frozenset({"QF_MASS", "QF_IXX", "QF_IYY", "QF_IZZ", "QF_ARM_LEN", "QF_TWR", "QF_MOT_TAU",
                            "QF_DRAG_XY", "QF_DRAG_Z"})


def parse_param_assignments(items: Iterable[str]) -> dict[str, float]:
    """``NAME=VALUE`` strings (the ``--param`` option) → dict; ValueError with one line if malformed."""
    out: dict[str, float] = {}
    for it in items:
        name, sep, val = it.partition("=")
        if not sep or not name.strip():
            raise ValueError(f"bad --param {it!r}: expected NAME=VALUE")
        try:
            out[name.strip().upper()] = float(val)
        except ValueError:
            raise ValueError(f"bad --param {it!r}: {val!r} is not a number") from None
    return out
