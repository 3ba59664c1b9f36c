"""The offboard client: flies a vehicle over MAVLink with one of the controllers (issue 4).

One concept per module:

- :mod:`.state_machine`  the flight sequence (pure: events in, actions out)
- :mod:`.autopilot`      PX4 / ArduPilot mode numbers
- :mod:`.telemetry`      state assembly from ATTITUDE/LOCAL_POSITION_NED/... stamped with vehicle time
- :mod:`.setpoints`      SET_ATTITUDE_TARGET / SET_ACTUATOR_CONTROL_TARGET encoding, never NaN
- :mod:`.thrust_model`   normalised thrust (hover-thrust model, optional online estimate)
- :mod:`.settings`       ``config/offboard.yaml``, validated
- :mod:`.pilot`          the deterministic core: messages in, messages out (shared by the client and replay)
- :mod:`.client`         the asyncio shell (receive, heartbeat, watchdog tasks; signals; files)
- :mod:`.replay`         re-feed a recorded flight, compare setpoints bit for bit

Its speed (lockstep real-time factor, telemetry-to-setpoint latency) is measured in :mod:`quadfo_mav.bench.offboard`.
"""
