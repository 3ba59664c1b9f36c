"""quadfo-sitl: a PX4-like simulated quadrotor speaking MAVLink 2 (see docs/sitl.md).

Modules: :mod:`.vehicle` (plant, noise, disturbances), :mod:`.autopilot` (modes, arming, failsafes),
:mod:`.flight_control` (the vehicle-side cascade), :mod:`.params` (parameter table), :mod:`.telemetry`
(message builders, rate scheduler), :mod:`.dispatch` (MAVLink handling), :mod:`.server` (asyncio shell,
lockstep/free-running clock, tlog, ``measure_lockstep_cost``), :mod:`.__main__` (CLI).
"""

DEFAULT_LINKS = ("udpout:127.0.0.1:14540", "udpout:127.0.0.1:14550")
"""Like PX4's SITL: the offboard-API link and the ground-station link, each from a port of its own."""
