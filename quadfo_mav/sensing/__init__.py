"""Sensing regimes: what the controller sees instead of the true state (``perfect``, ``mocap``, ``gps``).

Pure NumPy modules with a leading batch axis (N flights), shared by the bundled SITL (N = 1), the in-process
simulation and the batch engine:

- :mod:`.profiles`: ``config/sensors.yaml`` validated (:func:`load_sensors`);
- :mod:`.sensors`: IMU, GPS, barometer and motion-capture models;
- :mod:`.estimator`: the ``gps`` profile's Kalman filter (EKF2-like, per axis) and attitude-error filter;
- :mod:`.pipeline`: one step of a regime, true state in, :class:`Estimate` out (:func:`gps_init`,
  :func:`gps_step`, :func:`mocap_step`).
"""
from .pipeline import NOISE_COLUMNS, Estimate, GpsState, gps_init, gps_step, mocap_step
from .profiles import PROFILES, GpsProfile, MocapProfile, SensorConfig, load_sensors, sensors_from_dict

__all__ = ["NOISE_COLUMNS", "Estimate", "GpsState", "gps_init", "gps_step", "mocap_step", "PROFILES", "GpsProfile",
           "MocapProfile", "SensorConfig", "load_sensors", "sensors_from_dict"]
