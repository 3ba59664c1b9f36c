"""``config/offboard.yaml``: the offboard client's settings, validated, as one frozen object.

:func:`load_offboard` reads the bundled file, merges a ``--config`` file's ``offboard`` section over it and
validates the result (unknown keys, types, ranges, inconsistent combinations) with
:func:`quadfo_mav.config.validate`, so a bad value stops with a :class:`~quadfo_mav.config.ConfigError` naming the
key before anything connects.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from ..config import CONFIG_DIR, Choice, ConfigError, Flag, Num, load_yaml, validate, with_overrides
from ..mavlink.codec import mavlink2
from .baro_height import HEIGHT_SOURCES
from .state_machine import SequenceConfig
from .telemetry import ATTITUDE_SOURCES, POSITION_SOURCES, TICK_RULES
from .thrust_model import ThrustModelConfig

OUTPUTS = ("attitude", "torque")
FAILSAFE_ACTIONS = ("land", "hold", "rtl", "none")
LANDING_HANDOVERS = ("autopilot", "controller")

_ID = Num(1, 255, integer=True)
_S = Num(0.0, 3600.0, lo_open=True, unit="s")
_HZ = Num(0.0, 10000.0, lo_open=True, unit="Hz")
_FRAC = Num(0.0, 1.0)


class _NameList:
    """A list of MAVLink message names of the common dialect (may be empty)."""

    def describe(self) -> str:
        return "a list of MAVLink message names (e.g. [HIGHRES_IMU, VFR_HUD])"

    def check(self, value: Any):
        if not isinstance(value, (list, tuple)):
            return None
        out = []
        for v in value:
            if not isinstance(v, str) or not hasattr(mavlink2, f"MAVLINK_MSG_ID_{v}"):
                return None
            out.append(v)
        return tuple(out)


class _IntList:
    def __init__(self, item: Num):
        self.item = item

    def describe(self) -> str:
        return f"a non-empty list, each {self.item.describe()}"

    def check(self, value: Any):
        if not isinstance(value, (list, tuple)) or not value:
            return None
        out = tuple(self.item.check(v) for v in value)
        return None if any(v is None for v in out) else out


SCHEMA = {
    "identity": {
        "source_system": _ID,
        "source_component": _ID,
        "target_system": _ID,
        "target_component": _ID,
        "heartbeat_hz": Num(0.2, 10.0, unit="Hz"),
    },
    "control": {
        "rate_hz": Num(1.0, 2000.0, unit="Hz"),
        "rate_min_hz": Num(0.0, 2000.0, unit="Hz"),
        "output_connect": Choice(OUTPUTS),
        "output_embedded": Choice(OUTPUTS),
        "tilt_max_deg": Num(1.0, 80.0, unit="deg"),
        "realtime_priority": Num(0, 99, integer=True, unit="SCHED_FIFO priority, 0: off"),
    },
    "telemetry": {
        "attitude_source": Choice(ATTITUDE_SOURCES),
        "position_source": Choice(POSITION_SOURCES),
        "tick_on": Choice(TICK_RULES),
        "position_rate_hz": Num(0.0, 10000.0, unit="Hz"),
        "extended_sys_state_hz": Num(0.0, 100.0, unit="Hz"),
        "status_hz": Num(0.0, 100.0, unit="Hz"),
        "streams_off": _NameList(),
        "stale_timeout_s": Num(0.01, 60.0, unit="s"),
        "position_max_age_s": Num(0.001, 60.0, unit="s"),
        "max_time_jump_s": Num(0.01, 3600.0, unit="s"),
        "max_missed_ticks": Num(0, 100000, integer=True),
    },
    "sequence": {
        "allowed_vehicle_types": _IntList(Num(0, 255, integer=True)),
        "allow_takeover": Flag(),
        "prestream_s": Num(0.0, 60.0, unit="s"),
        "prestream_min_rate_hz": Num(0.0, 1000.0, unit="Hz"),
        "control_rate_tolerance": Num(0.0, 1.0, lo_open=True),
        "ready_progress_s": Num(0.1, 3600.0, unit="s"),
        "ready_gps_fix_min": Num(0, 6, integer=True, unit="GPS_FIX_TYPE, 0: not required"),
    },
    "landing": {
        "handover": Choice(LANDING_HANDOVERS),
        "handover_below_m": Num(0.0, 100.0, unit="m"),
        "settle_speed_m_s": Num(0.0, 10.0, lo_open=True, unit="m/s"),
        "settle_agree_m_s": Num(0.0, 10.0, lo_open=True, unit="m/s"),
        "settle_tilt_deg": Num(0.0, 90.0, lo_open=True, unit="deg"),
        "settle_timeout_s": Num(0.0, 600.0, unit="s, 0: hand over at once"),
        "settle_gnss_max_age_s": Num(0.0, 60.0, lo_open=True, unit="s"),
        "settle_max_error_m": Num(0.0, 100.0, lo_open=True, unit="m"),
    },
    "timeouts": {
        "heartbeat_s": _S, "precheck_s": _S, "ready_s": _S, "rates_s": _S, "prestream_s": _S, "offboard_s": _S, "arm_s": _S,
        "fly_margin_s": _S, "land_s": _S, "disarm_s": _S, "failsafe_command_s": _S,
        "ack_s": Num(0.01, 60.0, unit="s"),
        "command_retries": Num(0, 20, integer=True),
    },
    "failsafe": {
        "action": Choice(FAILSAFE_ACTIONS),
        "max_position_error_m": Num(0.0, 10000.0, unit="m (0: off)"),
        "max_tilt_saturation_s": Num(0.0, 3600.0, unit="s (0: off)"),
        "geofence_radius_m": Num(0.0, 100000.0, unit="m (0: off)"),
    },
    "takeoff": {
        "hold_until_liftoff": Flag(),
        "liftoff_height_m": Num(0.0, 100.0, unit="m"),
        "ramp_s": Num(0.0, 600.0, unit="s (0: off)"),
    },
    "estimate": {
        "height_source": Choice(HEIGHT_SOURCES),
        "baro_rate_hz": Num(1.0, 1000.0, unit="Hz"),
        "baro_time_constant_s": Num(0.0, 100.0, lo_open=True, unit="s"),
        "baro_ground_average_s": Num(0.0, 100.0, lo_open=True, unit="s"),
        "baro_max_age_s": Num(0.01, 60.0, unit="s"),
        "baro_max_disagreement_m": Num(0.0, 1000.0, lo_open=True, unit="m"),
    },
    "thrust_model": {
        "hover_thrust": Num(0.0, 1.0, lo_open=True, hi_open=True),
        "thrust_min": _FRAC,
        "thrust_max": _FRAC,
        "adapt": Flag(),
        "adapt_time_constant_s": Num(0.01, 1000.0, unit="s"),
        "hover_min": Num(0.0, 1.0, lo_open=True, hi_open=True),
        "hover_max": Num(0.0, 1.0, lo_open=True, hi_open=True),
    },
    "embedded_sitl": {
        "auto_disarm_after_landing": Flag(),
        "free_run_speed": Num(0.1, 1000.0, unit="x real time"),
        "lockstep_timeout_s": Num(0.1, 600.0, unit="s"),
    },
    "signing": {"require_signed": Flag()},
}


@dataclass(frozen=True)
class OffboardConfig:
    """The validated ``offboard`` settings (the raw mapping is kept for the run directory)."""

    raw: Mapping[str, Any]

    def __getitem__(self, section: str) -> Mapping[str, Any]:
        return self.raw[section]

    @property
    def rate_hz(self) -> float:
        return self.raw["control"]["rate_hz"]

    def thrust_model(self, hover_thrust: float | None = None) -> ThrustModelConfig:
        t = self.raw["thrust_model"]
        return ThrustModelConfig(
            hover_thrust=t["hover_thrust"] if hover_thrust is None else hover_thrust,
            thrust_min=t["thrust_min"], thrust_max=t["thrust_max"], adapt=t["adapt"],
            adapt_time_constant_s=t["adapt_time_constant_s"], hover_min=t["hover_min"], hover_max=t["hover_max"])

    def sequence(self, *, duration_s: float, rate_hz: float, dry_run: bool = False,
                 allow_takeover: bool | None = None, land_at_s: float | None = None, select_rate: bool = False,
                 hover_param: str | None = None) -> SequenceConfig:
        r, s, t, f = self.raw["telemetry"], self.raw["sequence"], self.raw["timeouts"], self.raw["failsafe"]
        period_us = 1e6 / rate_hz
        pos_hz = r["position_rate_hz"] or rate_hz
        position_msg = mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED if r["position_source"] == "LOCAL_POSITION_NED" \
            else mavlink2.MAVLINK_MSG_ID_ODOMETRY
        attitude_msg = {"ATTITUDE": mavlink2.MAVLINK_MSG_ID_ATTITUDE,
                        "ATTITUDE_QUATERNION": mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
                        "ODOMETRY": mavlink2.MAVLINK_MSG_ID_ODOMETRY}[r["attitude_source"]]
        # Order matters for a lockstep simulator: setting the ATTITUDE rate engages it, so it comes last, once
        # every other stream is as we want it (streams we do not read off, then the landed state, the position).
        reqs = []
        used = {r["attitude_source"], r["position_source"], "HEARTBEAT", "COMMAND_ACK", "STATUSTEXT",
                "EXTENDED_SYS_STATE"}
        for name in r["streams_off"]:
            if name not in used:
                reqs.append((getattr(mavlink2, f"MAVLINK_MSG_ID_{name}"), -1.0))
        if r["extended_sys_state_hz"] > 0:
            reqs.append((mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 1e6 / r["extended_sys_state_hz"]))
        if r["status_hz"] > 0:  # readiness: EKF and pre-arm health, GPS fix (ArduPilot streams nothing unasked)
            reqs.append((mavlink2.MAVLINK_MSG_ID_SYS_STATUS, 1e6 / r["status_hz"]))
            reqs.append((mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT, 1e6 / r["status_hz"]))
        e = self.raw["estimate"]
        if e["height_source"] == "baro":  # ALTITUDE altitude_monotonic: the barometer's height (baro_height.py)
            reqs.append((mavlink2.MAVLINK_MSG_ID_ALTITUDE, 1e6 / e["baro_rate_hz"]))
        if position_msg != attitude_msg:
            reqs.append((position_msg, 1e6 / pos_hz))
        reqs.append((attitude_msg, period_us))
        return SequenceConfig(
            heartbeat_timeout_s=t["heartbeat_s"], precheck_timeout_s=t["precheck_s"], rates_timeout_s=t["rates_s"],
            prestream_s=s["prestream_s"], prestream_min_rate_hz=s["prestream_min_rate_hz"],
            control_rate_hz=rate_hz, control_rate_tolerance=s["control_rate_tolerance"],
            select_rate=select_rate, rate_min_hz=self.raw["control"]["rate_min_hz"],
            ready_timeout_s=t["ready_s"], ready_progress_s=s["ready_progress_s"],
            ready_gps_fix_min=s["ready_gps_fix_min"], hover_param=hover_param,
            hover_range=(self.raw["thrust_model"]["hover_min"], self.raw["thrust_model"]["hover_max"]),
            prestream_timeout_s=t["prestream_s"], offboard_timeout_s=t["offboard_s"], arm_timeout_s=t["arm_s"],
            fly_margin_s=t["fly_margin_s"], land_timeout_s=t["land_s"], disarm_timeout_s=t["disarm_s"],
            failsafe_command_timeout_s=t["failsafe_command_s"], ack_timeout_s=t["ack_s"],
            command_retries=t["command_retries"], allowed_types=tuple(s["allowed_vehicle_types"]),
            allow_takeover=s["allow_takeover"] if allow_takeover is None else allow_takeover,
            failsafe_action=f["action"], rate_requests=tuple(reqs), duration_s=duration_s, dry_run=dry_run,
            land_at_s=land_at_s, settle_timeout_s=self.raw["landing"]["settle_timeout_s"])


def offboard_from_dict(data: Mapping[str, Any], source: str) -> OffboardConfig:
    v = validate(data, SCHEMA, source)
    t = v["thrust_model"]
    if t["thrust_min"] >= t["thrust_max"]:
        raise ConfigError(f"{source}: key 'thrust_model.thrust_min' = {t['thrust_min']:g} is not allowed: must be "
                          f"below thrust_model.thrust_max = {t['thrust_max']:g}")
    if not t["hover_min"] <= t["hover_thrust"] <= t["hover_max"]:
        raise ConfigError(f"{source}: key 'thrust_model.hover_thrust' = {t['hover_thrust']:g} is not allowed: must "
                          f"be within [hover_min, hover_max] = [{t['hover_min']:g}, {t['hover_max']:g}]")
    if not t["thrust_min"] < t["hover_thrust"] < t["thrust_max"]:
        raise ConfigError(f"{source}: key 'thrust_model.hover_thrust' = {t['hover_thrust']:g} is not allowed: must "
                          f"be between thrust_min and thrust_max")
    r = v["telemetry"]
    if r["stale_timeout_s"] >= v["timeouts"]["land_s"]:
        raise ConfigError(f"{source}: key 'telemetry.stale_timeout_s' = {r['stale_timeout_s']:g} is not allowed: "
                          f"must be below timeouts.land_s")
    if r["attitude_source"] == "ODOMETRY" and r["tick_on"] == "attitude_and_position" \
            and r["position_source"] != "ODOMETRY":
        raise ConfigError(f"{source}: key 'telemetry.tick_on' = 'attitude_and_position' is not allowed with "
                          f"ODOMETRY attitude and {r['position_source']} position (their stamps never match)")
    e = v["estimate"]
    if e["height_source"] == "baro" and "ALTITUDE" in r["streams_off"]:
        raise ConfigError(f"{source}: key 'telemetry.streams_off' lists ALTITUDE, which estimate.height_source = "
                          f"'baro' reads")
    return OffboardConfig(v)


def load_offboard(path: Path | str | None = None, overrides: Mapping[str, Any] | None = None) -> OffboardConfig:
    """``config/offboard.yaml`` (or ``path``) with a ``--config`` file's ``offboard`` section merged in."""
    p = Path(path) if path is not None else CONFIG_DIR / "offboard.yaml"
    return offboard_from_dict(*with_overrides(load_yaml(p), p, overrides))
