# The offboard client: quadfo_mav/offboard, `quadfo-mav fly` / `quadfo-mav --connect URL` (issue 4).
# Units in the key names; provenance in the comments. A --config file's `offboard:` section overrides any
# key; the whole file is validated (quadfo_mav/offboard/settings.py) before anything connects.

identity:
  source_system: 1          # the companion shares the vehicle's system id (PX4 companion convention)
  source_component: 191     # MAV_COMP_ID_ONBOARD_COMPUTER
  target_system: 1          # MAVLINK.md: the vehicle is system 1 ...
  target_component: 1       # ... component 1 (MAV_COMP_ID_AUTOPILOT1)
  heartbeat_hz: 1.0         # companion HEARTBEAT (MAV_TYPE_ONBOARD_CONTROLLER); PX4 >= 1.13 waits for one

control:
  rate_hz: 250.0            # --rate default (issue 4): controller step and setpoint rate; a vehicle that streams
                            # its state slower (ArduPilot: 200 Hz at most) is flown at the rate it streams
  rate_min_hz: 50.0         # ... but not below this (the attitude-output gains were tuned at 200-250 Hz; ours)
  output_connect: attitude  # --output default with --connect: SET_ATTITUDE_TARGET, what autopilots accept
  output_embedded: torque   # --output default against the bundled SITL: the paper's full cascade
  tilt_max_deg: 35.0        # last limit on the attitude setpoint sent (SPEC §3 default 35 deg)
  realtime_priority: 0      # SCHED_FIFO priority 1-99 of the client's loop, 0: the normal scheduler. On a loaded
                            # companion 10 cut the latency p99 from 5.7 to 0.70 ms (docs/performance.md); needs
                            # CAP_SYS_NICE, and the run is refused when it cannot be set (offboard/priority.py)

telemetry:
  attitude_source: ATTITUDE            # ATTITUDE | ATTITUDE_QUATERNION | ODOMETRY
  position_source: LOCAL_POSITION_NED  # LOCAL_POSITION_NED | ODOMETRY
  tick_on: attitude         # attitude: a controller step per new attitude sample (with the latest position);
                            # attitude_and_position: per stamp once both samples of it are in (lockstep)
  position_rate_hz: 0.0     # rate asked for the position message; 0: the control rate
  extended_sys_state_hz: 5.0   # landed state; PX4's onboard default (MAVLINK.md)
  status_hz: 2.0            # SYS_STATUS and GPS_RAW_INT, read while waiting for the vehicle to be ready (EKF and
                            # pre-arm health, GPS fix); ArduPilot sends neither unless asked (ardupilot-sitl README)
  streams_off:              # streams the controller does not read, turned off (interval -1) to spare the link
    - ATTITUDE_QUATERNION   # and the decoder: each costs ~10 us of pure-Python parsing (MAVLINK.md); the
    - HIGHRES_IMU           # sources above and HEARTBEAT/EXTENDED_SYS_STATE are never turned off
    - GLOBAL_POSITION_INT
    - ODOMETRY
    - ATTITUDE_TARGET
    - POSITION_TARGET_LOCAL_NED
    - VFR_HUD
    - TIMESYNC
  stale_timeout_s: 0.5      # no new attitude/position sample for this long (wall clock) -> failsafe (issue 4)
  position_max_age_s: 0.5   # position older than the attitude by this much (vehicle time) -> failsafe
  max_time_jump_s: 1.0      # a stamp further ahead than this of the previous one is dropped as corrupt (a
                            # steady stream resuming beyond it after a real gap re-anchors after 8 samples)
  max_missed_ticks: 50      # control periods in a row with no state sample (lost or out of order) that the
                            # fixed-step controller steps on the held last state; more -> failsafe

sequence:
  allowed_vehicle_types: [2]  # MAV_TYPE_QUADROTOR; the model and the torque allocation are a quad's
  allow_takeover: false     # accept a vehicle already armed in another mode (--takeover)
  prestream_s: 1.0          # vehicle-time length of the setpoint stream before OFFBOARD (PX4 >= 1.14: 1 s)
  prestream_min_rate_hz: 2.0   # PX4 leaves/refuses OFFBOARD below 2 Hz of setpoints (MAVLINK.md)
  control_rate_tolerance: 0.1  # state samples (hence controller steps) must come within 10 % of --rate: the
                            # controllers are fixed-step (their operators assume dt = 1/rate); ours, not PX4's
  ready_progress_s: 5.0     # while waiting for the vehicle to be ready, say what is missing this often
  ready_gps_fix_min: 3      # GPS_RAW_INT fix type needed once the vehicle reports one (3: 3D); 0 for a vehicle
                            # that flies without GPS (motion capture)

landing:                    # how a scenario that ends on the ground is landed (docs/offboard.md, Landing)
  handover: autopilot       # autopilot: at the start of the final descent, command the vehicle's own LAND
                            # (MAV_CMD_NAV_LAND) and wait for its landed state (EXTENDED_SYS_STATE ON_GROUND),
                            # then disarm: its land detector and descent do not depend on a height estimate
                            # that may be 0.5 m off (PX4 SIH's EKF2 after a flight, MAVLINK.md). controller:
                            # fly the reference into the ground; our land detector ends the scenario there.
  handover_below_m: 0.1     # the final descent = the scenario's last waypoints at most this high above where
                            # the vehicle armed; the handover is at the first of them (ours: the paper's
                            # ground waypoint is z = 0, its flight level 0.6 m)
  # Hand over only once the vehicle has settled over the last waypoint (quadfo_mav/offboard/handover.py): the
  # autopilot's LAND damps on its own velocity estimate, which on PX4 SIH is 0.2-0.4 m/s RMS off the truth
  # (GPS_RAW_INT's own velocity: 0.07 m/s), and handed over on a wrong one it lands sliding sideways.
  settle_speed_m_s: 0.25    # GNSS ground speed at most this (the estimate's speed without GNSS)
  settle_agree_m_s: 0.15    # the estimate's horizontal velocity within this of the GNSS velocity
  settle_tilt_deg: 8.0      # tilt at most this
  settle_timeout_s: 10.0    # vehicle time after the start of the final descent: then hand over anyway (0: at once)
  settle_gnss_max_age_s: 0.5  # a GPS_RAW_INT older than this (vehicle time) is not used
  settle_max_error_m: 0.5   # a vehicle this far (horizontally) from the last waypoint is handed over at once: one
                            # that drifts is better off in the autopilot's position hold than waiting in ours

timeouts:                   # wall clock; each step fails with a clear message when it runs out
  heartbeat_s: 10.0
  precheck_s: 5.0
  ready_s: 120.0            # wait for position, GPS fix, EKF and pre-arm health: a cold-started ArduCopter SITL
                            # uses GPS after ~40 s of simulated time (ardupilot-sitl README), a real GPS receiver's
                            # cold start takes 30-60 s (typical TTFF); issue 14 asks for at least 90 s
  rates_s: 5.0               # per SET_MESSAGE_INTERVAL request (an unanswered one is a warning)
  prestream_s: 10.0
  offboard_s: 5.0
  arm_s: 5.0
  fly_margin_s: 60.0        # the scenario may take this much longer than its duration (slow vehicle clock)
  land_s: 60.0
  disarm_s: 5.0
  failsafe_command_s: 2.0
  ack_s: 0.5                # MAVSDK: commands time out after 0.5 s ...
  command_retries: 3        # ... with 3 retries (MAVLINK.md)

failsafe:
  action: land              # land | hold | rtl | none, on lost/stale telemetry, a bad setpoint (issue 4) or
                            # an excursion (the three checks below, robustness F9; 0 turns a check off)
  max_position_error_m: 2.0 # vehicle farther than this from the current reference (PX4-style position-error
                            # check; ours): the paper flight's largest is 1.04 m, the first step at 0 s
  max_tilt_saturation_s: 3.0  # attitude setpoint limited at control.tilt_max_deg this long without a break
                            # (scenario time; ours): a normal paper flight never reaches the limit
  geofence_radius_m: 0.0    # horizontal distance from where the vehicle armed (PX4 GF_MAX_HOR_DIST, whose
                            # default 0 is off as here; the paper scenario stays within 1 m)

takeoff:                    # quadfo_mav/offboard/takeoff.py (issue 14)
  hold_until_liftoff: true  # reset the controller (integrators, fractional memories) before every step until the
                            # vehicle lifts off, as PX4's PositionControl::resetIntegral() while landed/spooling up:
                            # ArduPilot holds the motors 2 s after arming, and the first step's integrals wound
                            # up against the ground (1.6 m climb on a 0.6 m step)
  liftoff_height_m: 0.15    # above where the vehicle armed (and not ON_GROUND by EXTENDED_SYS_STATE): lifted off.
                            # ArduCopter SITL's EKF reads 5-13 cm for ~1.2 s while the vehicle is still held
                            # level on the ground (measured, issue 14); 0.05 started the ramp too early
  ramp_s: 3.0               # from liftoff the reference ramps (quintic) to the first target over this long, as
                            # PX4's takeoff ramp (MPC_TKO_RAMP_T, 3 s); before liftoff it holds the horizontal
                            # position where the vehicle armed. 0: the scenario's first step as it is

estimate:                   # the height the controller flies (quadfo_mav/offboard/baro_height.py, docs/offboard.md)
  height_source: autopilot  # autopilot: LOCAL_POSITION_NED z as the vehicle estimates it. baro: the barometer's
                            # height since the scenario started (ALTITUDE altitude_monotonic), complementary-
                            # filtered with the autopilot's vertical velocity. On PX4 SIH EKF2's height was 21-42 cm
                            # RMS off the truth at 0.6 m, the barometer 6-8 cm (measured, 30 flights); the
                            # autopilot's LAND and landed state are used either way
  baro_rate_hz: 25.0        # rate asked for ALTITUDE with height_source baro (PX4's onboard default is 10 Hz)
  baro_time_constant_s: 0.2 # filter crossover: EKF2's vertical velocity carries the drift of its height, so a
                            # short one (0.1-0.2 s: 8 cm RMS on the truth, 1 s: 18 cm, 3 s: 43 cm; replayed on 6
                            # recorded SIH flights) trusts the barometer most
  baro_ground_average_s: 1.0  # the barometer's reference: its average over about this long before the start
  baro_max_age_s: 0.5       # vehicle time without an ALTITUDE sample: fly the autopilot's z again (and say so)
  baro_max_disagreement_m: 2.0  # barometer height this far from the autopilot's: fly the autopilot's z again.
                            # EKF2's own error reached 1.0-1.4 m on SIH, so a tighter bound would trip on EKF2

thrust_model:               # normalised SET_ATTITUDE_TARGET thrust (quadfo_mav/offboard/thrust_model.py)
  hover_thrust: 0.5         # PX4 MPC_THR_HOVER on its simulated quad (about 0.5, MAVLINK.md); equals
                            # weight / thrust_max of config/vehicle.yaml (thrust_to_weight 2), the bundled
                            # SITL's mapping (quadfo_mav/mavlink/actuator_scaling.py). With --connect the
                            # vehicle's own value is read and flown instead (PX4 MPC_THR_HOVER, ArduPilot
                            # MOT_THST_HOVER) unless a --config file sets this key
  thrust_min: 0.0
  thrust_max: 1.0
  adapt: false              # online hover-thrust estimate from the measured vertical acceleration
  adapt_time_constant_s: 2.0
  hover_min: 0.1
  hover_max: 0.9

embedded_sitl:              # the bundled SITL that `quadfo-mav` without --connect starts (docs/sitl.md)
  auto_disarm_after_landing: false  # COM_DISARM_LAND off: the paper's scenario touches down at 50 s and goes on
                            # to 80 s; PX4's default (2 s after landing) would end the flight at ~52 s
  free_run_speed: 50.0      # x real time, once the client hands the lockstep clock back (landing on its own)
  lockstep_timeout_s: 5.0   # wall s without a setpoint before the SITL gives up lockstep (its default)

signing:
  require_signed: false     # with --signing-key: drop unsigned vehicle traffic (true) or accept it (false)
