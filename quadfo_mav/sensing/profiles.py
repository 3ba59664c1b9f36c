"""Sensor profiles: ``config/sensors.yaml`` validated into frozen dataclasses (units in the names)."""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Mapping

from ..config import CONFIG_DIR, Choice, ConfigError, Num, Vec, load_yaml, validate, with_overrides

PROFILES = ("perfect", "mocap", "gps")
HEIGHT_REFERENCES = ("gnss", "baro")
"""EKF2_HGT_REF's choices that the ``gps`` profile has (EKF2 also has range finder and vision)."""

SENSORS_SCHEMA = {
    "profile": Choice(PROFILES),
    "mocap": {
        "pos_noise_m": Num(0.0, 1.0, unit="m"),
        "vel_noise_m_s": Num(0.0, 10.0, unit="m/s"),
        "att_noise_rad": Num(0.0, 1.0, unit="rad"),
        "rate_noise_rad_s": Num(0.0, 10.0, unit="rad/s"),
    },
    "gps": {
        "estimator_rate_hz": Num(1.0, 1000.0, unit="Hz"),
        "imu": {
            "accel_noise_m_s2_rt_hz": Vec(3, Num(0.0, 1.0, unit="m/s²/√Hz")),
            "accel_bias_sigma_m_s2": Num(0.0, 5.0, unit="m/s²"),
            "gyro_noise_rad_s_rt_hz": Vec(3, Num(0.0, 1.0, unit="rad/s/√Hz")),
            "gyro_bias_sigma_rad_s": Num(0.0, 1.0, unit="rad/s"),
            "published_rate_noise_rad_s": Vec(3, Num(0.0, 10.0, unit="rad/s")),
        },
        "attitude": {
            "tilt_time_constant_s": Num(0.0, 1000.0, lo_open=True, unit="s"),
            "heading_time_constant_s": Num(0.0, 1000.0, lo_open=True, unit="s"),
            "tilt_reference_noise_rad": Num(0.0, 1.0, unit="rad"),
            "heading_reference_noise_rad": Num(0.0, 3.0, unit="rad"),
            "residual_gyro_bias_rad_s": Vec(3, Num(0.0, 1.0, unit="rad/s")),
        },
        "gps": {
            "rate_hz": Num(0.1, 100.0, unit="Hz"),
            "pos_noise_m": Vec(3, Num(0.0, 100.0, unit="m")),
            "vel_noise_m_s": Vec(3, Num(0.0, 10.0, unit="m/s")),
        },
        "baro": {
            "rate_hz": Num(0.1, 1000.0, unit="Hz"),
            "noise_m": Num(0.0, 100.0, unit="m"),
            "drift_sigma_m": Num(0.0, 100.0, unit="m"),
            "drift_time_constant_s": Num(0.0, 1e6, lo_open=True, unit="s"),
        },
        "filter": {
            "accel_process_noise_m_s2_rt_hz": Num(0.0, 100.0, lo_open=True, unit="m/s²/√Hz"),
            "accel_bias_process_noise_m_s3_rt_hz": Num(0.0, 10.0, unit="m/s³/√Hz"),
            "accel_bias_init_m_s2": Num(0.0, 10.0, unit="m/s²"),
            "gps_pos_h_m": Num(0.0, 100.0, lo_open=True, unit="m"),
            "gps_pos_v_m": Num(0.0, 100.0, lo_open=True, unit="m"),
            "gps_vel_m_s": Num(0.0, 10.0, lo_open=True, unit="m/s"),
            "gps_vel_v_m_s": Num(0.0, 10.0, lo_open=True, unit="m/s"),
            "baro_m": Num(0.0, 100.0, lo_open=True, unit="m"),
            "height_reference": Choice(HEIGHT_REFERENCES),
            "height_bias_nsd_m_s_rt_hz": Num(0.0, 10.0, unit="m/s/√Hz"),
        },
    },
}


@dataclass(frozen=True)
class MocapProfile:
    pos_noise_m: float = 0.001
    vel_noise_m_s: float = 0.005
    att_noise_rad: float = 0.001
    rate_noise_rad_s: float = 0.002


@dataclass(frozen=True)
class ImuModel:
    accel_noise_m_s2_rt_hz: tuple[float, float, float]
    """White noise density per body axis (FLU x, y, z)."""
    accel_bias_sigma_m_s2: float
    gyro_noise_rad_s_rt_hz: tuple[float, float, float]
    """White noise density per body axis (roll, pitch, yaw rates)."""
    gyro_bias_sigma_rad_s: float
    published_rate_noise_rad_s: tuple[float, float, float]
    """White noise per published sample on the body rates (the autopilot publishes its low-passed gyro)."""


@dataclass(frozen=True)
class AttitudeModel:
    tilt_time_constant_s: float
    heading_time_constant_s: float
    tilt_reference_noise_rad: float
    heading_reference_noise_rad: float
    residual_gyro_bias_rad_s: tuple[float, float, float]
    """1 sigma per axis (roll, pitch, yaw) of the bias the attitude filter integrates."""


@dataclass(frozen=True)
class GpsModel:
    rate_hz: float
    pos_noise_m: tuple[float, float, float]
    """White noise per world axis (NWU x, y, z)."""
    vel_noise_m_s: tuple[float, float, float]


@dataclass(frozen=True)
class BaroModel:
    rate_hz: float
    noise_m: float
    drift_sigma_m: float
    drift_time_constant_s: float


@dataclass(frozen=True)
class FilterTuning:
    accel_process_noise_m_s2_rt_hz: float
    accel_bias_process_noise_m_s3_rt_hz: float
    accel_bias_init_m_s2: float
    gps_pos_h_m: float
    gps_pos_v_m: float
    gps_vel_m_s: float
    gps_vel_v_m_s: float
    baro_m: float
    height_reference: str
    """``gnss`` (EKF2_HGT_REF's default since PX4 1.14) or ``baro``: the height sensor fused as it is; the other
    is fused through a bias of its own."""
    height_bias_nsd_m_s_rt_hz: float
    """The other sensor's bias random walk (EKF2's baro_bias_nsd and gps_hgt_bias_nsd, both 0.13)."""


@dataclass(frozen=True)
class GpsProfile:
    estimator_rate_hz: float
    imu: ImuModel
    attitude: AttitudeModel
    gps: GpsModel
    baro: BaroModel
    filter: FilterTuning

    @property
    def dt_s(self) -> float:
        return 1.0 / self.estimator_rate_hz


@dataclass(frozen=True)
class SensorConfig:
    """The chosen profile and the parameters of every profile (``as_config()`` for config.yaml)."""

    profile: str
    mocap: MocapProfile
    gps: GpsProfile
    source: str = field(default="", compare=False)

    def as_config(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("source")
        return d

    def with_profile(self, profile: str | None) -> "SensorConfig":
        if profile is None:
            return self
        if profile not in PROFILES:
            raise ConfigError(f"sensor profile {profile!r}: expected one of {', '.join(PROFILES)}")
        return SensorConfig(profile, self.mocap, self.gps, self.source)


def sensors_from_dict(data: Mapping[str, Any], source: str) -> SensorConfig:
    v = validate(data, SENSORS_SCHEMA, source)
    g = v["gps"]
    gps = GpsProfile(g["estimator_rate_hz"], ImuModel(**g["imu"]), AttitudeModel(**g["attitude"]), GpsModel(**g["gps"]),
                     BaroModel(**g["baro"]), FilterTuning(**g["filter"]))
    if gps.gps.rate_hz > gps.estimator_rate_hz or gps.baro.rate_hz > gps.estimator_rate_hz:
        raise ConfigError(f"{source}: key 'gps.gps.rate_hz' / 'gps.baro.rate_hz' = {gps.gps.rate_hz:g} / "
                          f"{gps.baro.rate_hz:g} is not allowed: must not exceed gps.estimator_rate_hz = "
                          f"{gps.estimator_rate_hz:g}")
    return SensorConfig(v["profile"], MocapProfile(**v["mocap"]), gps, source)


def load_sensors(overrides: Mapping[str, Any] | None = None, profile: str | None = None) -> SensorConfig:
    """``config/sensors.yaml`` with a ``--config`` file's ``sensors`` section on top, validated; ``profile``
    (a command line's ``--sensors``) wins over the file's."""
    path = CONFIG_DIR / "sensors.yaml"
    return sensors_from_dict(*with_overrides(load_yaml(path), path, overrides)).with_profile(profile)
