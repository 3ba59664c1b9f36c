"""Telemetry: message builders (on simulated time, NED/FRD) and the per-link rate scheduler.

Every time field is simulated time: ``time_boot_ms`` = t/1000, ``time_usec`` = t (µs since boot),
TIMESYNC's ``ts1`` = t in ns. ``SYSTEM_TIME.time_unix_usec`` is a fixed epoch plus t (the run's start
wall time when free-running, 2026-01-01T00:00:00Z in lockstep so that runs repeat).

Rates (Hz) per link start at the ``QF_R_*`` parameters (PX4's onboard-link defaults) and change with
SET_MESSAGE_INTERVAL on that link only, like PX4's per-instance streams. Messages are due on a 1 kHz grid
(the physics step); an interval that is not a whole number of milliseconds is honoured on average
(due times accumulate in µs), and rates above 1 kHz are capped at one per step.
"""

from __future__ import annotations

import math
from typing import Callable, Optional

from quadfo_mav import frames
from quadfo_mav.mavlink import px4
from quadfo_mav.mavlink.actuator_scaling import normalized_from_thrust
from quadfo_mav.mavlink.codec import Outgoing, mavlink2 as m

from .params import STREAM_RATE_PARAMS
from .vehicle import DT_S

EARTH_R = 6378137.0
LOCKSTEP_EPOCH_US = 1767225600 * 1_000_000  # 2026-01-01T00:00:00Z
MAG_NED_GAUSS = (0.21, 0.01, 0.42)  # Zurich-ish field, as PX4's SITL

SENSORS = (
    m.MAV_SYS_STATUS_SENSOR_3D_GYRO | m.MAV_SYS_STATUS_SENSOR_3D_ACCEL | m.MAV_SYS_STATUS_SENSOR_3D_MAG
    | m.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | m.MAV_SYS_STATUS_SENSOR_GPS
    | m.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | m.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | m.MAV_SYS_STATUS_SENSOR_YAW_POSITION | m.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | m.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | m.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | m.MAV_SYS_STATUS_AHRS | m.MAV_SYS_STATUS_SENSOR_BATTERY
)
PREARM = m.MAV_SYS_STATUS_PREARM_CHECK

EST_FLAGS = (m.ESTIMATOR_ATTITUDE | m.ESTIMATOR_VELOCITY_HORIZ | m.ESTIMATOR_VELOCITY_VERT
             | m.ESTIMATOR_POS_HORIZ_REL | m.ESTIMATOR_POS_HORIZ_ABS | m.ESTIMATOR_POS_VERT_ABS
             | m.ESTIMATOR_POS_VERT_AGL | m.ESTIMATOR_PRED_POS_HORIZ_REL | m.ESTIMATOR_PRED_POS_HORIZ_ABS)

CAPABILITIES = (
    m.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | m.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED | m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE | m.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | m.MAV_PROTOCOL_CAPABILITY_MISSION_INT
)
FLIGHT_SW_VERSION = (1 << 24) | (14 << 16) | (0 << 8) | 255  # "PX4 1.14.0 release"-like
_NAN_COV = [float("nan")] + [0.0] * 20


def _i32(v: float) -> int:
    return max(-2147483648, min(2147483647, int(round(v))))


def _i16(v: float) -> int:
    return max(-32768, min(32767, int(round(v))))


def _body(q, v):
    """World vector v in body axes (q maps body → world)."""
    w, x, y, z = q
    return (
        (1 - 2 * (y * y + z * z)) * v[0] + 2 * (x * y + w * z) * v[1] + 2 * (x * z - w * y) * v[2],
        2 * (x * y - w * z) * v[0] + (1 - 2 * (x * x + z * z)) * v[1] + 2 * (y * z + w * x) * v[2],
        2 * (x * z + w * y) * v[0] + 2 * (y * z - w * x) * v[1] + (1 - 2 * (x * x + y * y)) * v[2],
    )


class Builders:
    """Builds messages from the simulation ``ctx`` (the server): ``ctx.vehicle``, ``ctx.autopilot``,
    ``ctx.params``, ``ctx.epoch_us``, ``ctx.drop_count()``. ``build(name)`` → pymavlink message."""

    def __init__(self, ctx) -> None:
        self.ctx = ctx
        self.by_name: dict[str, Callable[[], object]] = {
            "HEARTBEAT": self.heartbeat,
            "ATTITUDE": self.attitude,
            "ATTITUDE_QUATERNION": self.attitude_quaternion,
            "HIGHRES_IMU": self.highres_imu,
            "GLOBAL_POSITION_INT": self.global_position_int,
            "LOCAL_POSITION_NED": self.local_position_ned,
            "ODOMETRY": self.odometry,
            "ATTITUDE_TARGET": self.attitude_target,
            "POSITION_TARGET_LOCAL_NED": self.position_target_local_ned,
            "TIMESYNC": self.timesync,
            "VFR_HUD": self.vfr_hud,
            "SYS_STATUS": self.sys_status,
            "EXTENDED_SYS_STATE": self.extended_sys_state,
            "BATTERY_STATUS": self.battery_status,
            "ESTIMATOR_STATUS": self.estimator_status,
            "HOME_POSITION": self.home_position,
            "GPS_RAW_INT": self.gps_raw_int,
            "ALTITUDE": self.altitude,
            "SYSTEM_TIME": self.system_time,
            "AUTOPILOT_VERSION": self.autopilot_version,
        }
        self.by_id = {getattr(m, "MAVLINK_MSG_ID_" + n): n for n in self.by_name}

    # ----------------------------------------------------------------- helpers
    def _t_us(self) -> int:
        return self.ctx.vehicle.t_us

    def _home(self):
        g = self.ctx.params
        return g["QF_HOME_LAT"] * 1e-7, g["QF_HOME_LON"] * 1e-7, g["QF_HOME_ALT"]

    def _latlon(self, n: float, e: float):
        lat0, lon0, _ = self._home()
        lat = lat0 + math.degrees(n / EARTH_R)
        lon = lon0 + math.degrees(e / (EARTH_R * math.cos(math.radians(lat0))))
        return lat, lon

    # ----------------------------------------------------------------- messages
    def heartbeat(self):
        ap = self.ctx.autopilot
        return m.MAVLink_heartbeat_message(px4.MAV_TYPE_QUADROTOR, px4.MAV_AUTOPILOT_PX4, ap.base_mode,
                                           ap.custom_mode, ap.system_status, 3)

    # ATTITUDE and LOCAL_POSITION_NED make every lockstep frame: sent as their constructor arguments
    # (codec.Outgoing), which the codec packs without building the pymavlink object (the same bytes)
    def attitude(self):
        p = self.ctx.vehicle.published()
        e, r = p.euler_ned, p.rates_frd
        return Outgoing(m.MAVLink_attitude_message, (p.t_us // 1000, e[0], e[1], e[2], r[0], r[1], r[2]))

    def attitude_quaternion(self):
        p = self.ctx.vehicle.published()
        q, r = p.q_ned, p.rates_frd
        return m.MAVLink_attitude_quaternion_message(p.t_us // 1000, q[0], q[1], q[2], q[3], r[0], r[1], r[2],
                                                     [0.0, 0.0, 0.0, 0.0])

    def local_position_ned(self):
        p = self.ctx.vehicle.published()
        x, v = p.pos_ned, p.vel_ned
        return Outgoing(m.MAVLink_local_position_ned_message, (p.t_us // 1000, x[0], x[1], x[2], v[0], v[1], v[2]))

    def odometry(self):
        p = self.ctx.vehicle.published()
        x, q, r = p.pos_ned, p.q_ned, p.rates_frd
        vb = _body(q, p.vel_ned)
        return m.MAVLink_odometry_message(p.t_us, m.MAV_FRAME_LOCAL_NED, m.MAV_FRAME_BODY_FRD, x[0], x[1], x[2],
                                          list(q), vb[0], vb[1], vb[2], r[0], r[1], r[2], _NAN_COV, _NAN_COV, 0,
                                          m.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100)

    def global_position_int(self):
        p = self.ctx.vehicle.published()
        x, v = p.pos_ned, p.vel_ned
        lat, lon = self._latlon(x[0], x[1])
        alt0 = self._home()[2]
        hdg = int(round(math.degrees(p.euler_ned[2]) * 100)) % 36000
        return m.MAVLink_global_position_int_message(p.t_us // 1000, _i32(lat * 1e7), _i32(lon * 1e7),
                                                     _i32((alt0 - x[2]) * 1000), _i32(-x[2] * 1000),
                                                     _i16(v[0] * 100), _i16(v[1] * 100), _i16(v[2] * 100), hdg)

    def highres_imu(self):
        v = self.ctx.vehicle
        p = v.published()
        a, w = p.accel_frd, p.rates_frd
        mag = _body(p.q_ned, MAG_NED_GAUSS)
        alt = self._home()[2] + v.baro_height_m()  # PX4: pressure_alt = vehicle_air_data.baro_alt_meter
        press = 1013.25 * (1.0 - 2.25577e-5 * alt) ** 5.25588
        return m.MAVLink_highres_imu_message(p.t_us, a[0], a[1], a[2], w[0], w[1], w[2], mag[0], mag[1], mag[2],
                                             press, 0.0, alt, 25.0, 0x1FFF, 0)

    def attitude_target(self):
        ap = self.ctx.autopilot
        euler, rates, thrust_n = ap.attitude_target()
        q = frames.quat_nwu_to_ned(frames.euler_to_quat(euler))
        rf = frames.flu_to_frd(rates)
        u = normalized_from_thrust(ap.vehicle, thrust_n, self.ctx.params["MPC_THR_HOVER"])
        return m.MAVLink_attitude_target_message(self._t_us() // 1000, 0, list(q), rf[0], rf[1], rf[2], u)

    def position_target_local_ned(self):
        ap = self.ctx.autopilot
        tgt = ap.pos_target
        mask = 0
        pos = [0.0, 0.0, 0.0]
        vel = [0.0, 0.0, 0.0]
        acc = [0.0, 0.0, 0.0]
        yaw = 0.0
        if tgt is None:
            mask = 0xFFF
        else:
            ps, vs, ac, y = tgt
            for vec, out, bit in ((ps, pos, 1), (vs, vel, 8), (ac, acc, 64)):
                if vec is None:
                    mask |= bit * 7
                    continue
                ned = (vec[0], -vec[1], -vec[2])
                for i in range(3):
                    if ned[i] is None or not math.isfinite(ned[i]):
                        mask |= bit << i
                    else:
                        out[i] = ned[i]
            if y is None:
                mask |= px4.POS_IGNORE_YAW
            else:
                yaw = frames.wrap_pi(-y)
            mask |= px4.POS_IGNORE_YAW_RATE
        return m.MAVLink_position_target_local_ned_message(self._t_us() // 1000, m.MAV_FRAME_LOCAL_NED, mask,
                                                           pos[0], pos[1], pos[2], vel[0], vel[1], vel[2],
                                                           acc[0], acc[1], acc[2], yaw, 0.0)

    def timesync(self):
        return m.MAVLink_timesync_message(0, self._t_us() * 1000)

    def vfr_hud(self):
        p = self.ctx.vehicle.published()
        v = p.vel_ned
        gs = math.hypot(v[0], v[1])
        hdg = int(round(math.degrees(p.euler_ned[2]))) % 360
        veh = self.ctx.vehicle
        thr = int(round(100.0 * veh.thrust_n() / veh.params.thrust_max_n))
        return m.MAVLink_vfr_hud_message(gs, gs, hdg, max(0, min(100, thr)), self._home()[2] - p.pos_ned[2], -v[2])

    def sys_status(self):
        ctx = self.ctx
        ap = ctx.autopilot
        health = SENSORS | (PREARM if not ap._prearm_failure() else 0)
        volt, cur, rem = ctx.battery()
        drops = ctx.drop_count()
        rx = max(1, ctx.rx_count() + drops)
        return m.MAVLink_sys_status_message(SENSORS | PREARM, SENSORS | PREARM, health, ctx.load_permille(),
                                            int(volt * 1000), int(cur * 100), int(round(rem * 100)),
                                            min(10000, int(10000 * drops / rx)), min(65535, drops), 0, 0, 0, 0)

    def extended_sys_state(self):
        return m.MAVLink_extended_sys_state_message(m.MAV_VTOL_STATE_UNDEFINED, self.ctx.autopilot.landed_state)

    def battery_status(self):
        ctx = self.ctx
        volt, cur, rem = ctx.battery()
        cells = int(ctx.params["BAT1_N_CELLS"])
        cellv = int(volt * 1000 / cells)
        volts = [cellv] * min(cells, 10) + [65535] * (10 - min(cells, 10))
        return m.MAVLink_battery_status_message(0, m.MAV_BATTERY_FUNCTION_ALL, m.MAV_BATTERY_TYPE_LIPO, 2500, volts,
                                                int(cur * 100), int(ctx.battery_used_mah()), -1, int(round(rem * 100)),
                                                0, m.MAV_BATTERY_CHARGE_STATE_OK, [0, 0, 0, 0], 0, 0)

    def estimator_status(self):
        return m.MAVLink_estimator_status_message(self._t_us(), EST_FLAGS, 0.1, 0.1, 0.1, 0.1, 0.0, 0.0, 0.5, 0.5)

    def home_position(self):
        lat, lon, alt = self._home()
        return m.MAVLink_home_position_message(_i32(lat * 1e7), _i32(lon * 1e7), _i32(alt * 1000), 0.0, 0.0, 0.0,
                                               [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, self._t_us())

    def gps_raw_int(self):
        p = self.ctx.vehicle.published()
        x, v = p.pos_ned, p.vel_ned
        lat, lon = self._latlon(x[0], x[1])
        alt = self._home()[2] - x[2]
        vel = math.hypot(v[0], v[1])
        cog = int(round(math.degrees(math.atan2(v[1], v[0])) * 100)) % 36000 if vel > 0.1 else 65535
        return m.MAVLink_gps_raw_int_message(p.t_us, m.GPS_FIX_TYPE_3D_FIX, _i32(lat * 1e7), _i32(lon * 1e7),
                                             _i32(alt * 1000), 70, 100, int(vel * 100), cog, 16)

    def altitude(self):
        """As PX4's ALTITUDE stream (``mavlink/streams/ALTITUDE.hpp``): ``altitude_monotonic`` the barometer's
        altitude (``vehicle_air_data.baro_alt_meter``: its last sample, AMSL from the home altitude); AMSL, local and
        relative from the estimate's z (home at z = 0); no terrain estimate or range finder, so terrain and bottom
        clearance NaN; stamped at sending."""
        v = self.ctx.vehicle
        p = v.published()
        alt0 = self._home()[2]
        up = -p.pos_ned[2]
        nan = float("nan")
        return m.MAVLink_altitude_message(p.t_us, alt0 + v.baro_height_m(), alt0 + up, up, up, nan, nan)

    def hil_state_quaternion(self):
        """The true state (not the estimate), as PX4 SIH sends it to 127.0.0.1:19410 for ground truth; but
        ``time_usec`` is the vehicle time (PX4 sends 0), so the client needs no clock alignment."""
        v = self.ctx.vehicle
        x = v.x
        q = frames.quat_nwu_to_ned(frames.euler_to_quat((x[0], x[2], x[4])))
        w = frames.flu_to_frd(frames.euler_rates_to_body_rates((x[0], x[2], x[4]), (x[1], x[3], x[5])))
        n, e, d = x[6], -x[8], -x[10]
        lat, lon = self._latlon(n, e)
        alt = self._home()[2] - d
        x0 = v._x_prev  # the true specific force: the last physics step's velocity change, gravity added back
        f_nwu = ((x[7] - x0[7]) / DT_S, (x[9] - x0[9]) / DT_S, (x[11] - x0[11]) / DT_S + v.params.gravity_m_s2)
        acc = frames.flu_to_frd(frames.rotate_world_to_body(frames.euler_to_quat((x[0], x[2], x[4])), f_nwu))
        mg = 1000.0 / 9.80665
        return m.MAVLink_hil_state_quaternion_message(
            v.t_us, list(q), w[0], w[1], w[2], _i32(lat * 1e7), _i32(lon * 1e7), _i32(alt * 1000),
            _i16(x[7] * 100), _i16(-x[9] * 100), _i16(-x[11] * 100), 0, 0,
            _i16(acc[0] * mg), _i16(acc[1] * mg), _i16(acc[2] * mg))

    def system_time(self):
        return m.MAVLink_system_time_message(self.ctx.epoch_us + self._t_us(), self._t_us() // 1000)

    def autopilot_version(self):
        uid = 0x5146_0000_0000_0001
        return m.MAVLink_autopilot_version_message(CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8,
                                                   [0] * 8, 0x26AC, 0x0011, uid)


# ====================================================================== scheduler
STREAM_ORDER = list(STREAM_RATE_PARAMS) + ["GPS_RAW_INT", "SYSTEM_TIME", "ALTITUDE"]
STREAMABLE = frozenset(STREAM_ORDER)
MIN_INTERVAL_US = 1000


class Scheduler:
    """Due times of the periodic messages of one link, on simulated time (µs)."""

    def __init__(self, default_hz: dict[str, float]) -> None:
        self.interval: dict[str, Optional[int]] = {}
        self.next_due: dict[str, int] = {}
        self.overridden: set[str] = set()
        self.excluded: set[str] = set()  # sent by someone else (the lockstep frame)
        self._defaults = dict(default_hz)
        for name in STREAM_ORDER:
            self.interval[name] = self._from_hz(default_hz.get(name, 0.0))
            self.next_due[name] = 0
        self.next_any = 0  # earliest due time of any stream: nothing is due before it
        self._active = self._streams_on()

    @staticmethod
    def _from_hz(hz: float) -> Optional[int]:
        if not hz or hz <= 0:
            return None
        return max(MIN_INTERVAL_US, int(round(1e6 / hz)))

    def set_default(self, name: str, hz: float, t_us: int) -> None:
        self._defaults[name] = hz
        if name not in self.overridden:
            self._set(name, self._from_hz(hz), t_us)

    def set_interval(self, name: str, interval_us: float, t_us: int) -> Optional[int]:
        """SET_MESSAGE_INTERVAL semantics: −1 off, 0 default, >0 µs. Returns the interval now in use."""
        if interval_us == 0:
            self.overridden.discard(name)
            iv = self._from_hz(self._defaults.get(name, 0.0))
        elif interval_us < 0:
            self.overridden.add(name)
            iv = None
        else:
            self.overridden.add(name)
            iv = max(MIN_INTERVAL_US, int(round(interval_us)))
        self._set(name, iv, t_us)
        return iv

    def _set(self, name: str, iv: Optional[int], t_us: int) -> None:
        self.interval[name] = iv
        self.next_due[name] = t_us  # send at once, then every interval
        self.next_any = min(self.next_any, t_us)
        self._active = self._streams_on()

    def _streams_on(self) -> tuple[str, ...]:
        """The streams with an interval, in STREAM_ORDER (the only ones :meth:`due` needs to look at)."""
        return tuple(name for name in STREAM_ORDER if self.interval[name] is not None)

    def get_interval(self, name: str) -> Optional[int]:
        return self.interval.get(name)

    def due(self, t_us: int) -> list[str]:
        if t_us < self.next_any:
            return ()  # type: ignore[return-value]
        out = []
        nxt = 1 << 62
        ex = self.excluded
        interval, next_due = self.interval, self.next_due
        for name in self._active:
            iv = interval[name]
            d = next_due[name]
            if d <= t_us:
                if name not in ex:
                    out.append(name)
                d += iv
                if d <= t_us:  # fell behind (e.g. interval set in the past): restart the grid
                    d = t_us + iv
                next_due[name] = d
            if d < nxt:
                nxt = d
        self.next_any = nxt
        return out
