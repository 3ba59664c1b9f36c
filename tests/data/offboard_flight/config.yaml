# Every value this flight used (quadfo-mav fly); `quadfo-mav replay` rebuilds the controller from it.
flight:
  output: torque
  rate_hz: 250.0
  duration_s: 1.5
  hover_thrust: 0.4999999999999999
  dry_run: false
  allow_takeover: false
  lockstep: true
  controller: ptfsmc
  fractional_method: null
  connect: embedded SITL
  scenario_source: paper
  config_file: null
vehicle:
  mass_kg: 2.0
  gravity_m_s2: 9.8
  inertia_kg_m2:
  - 0.016
  - 0.016
  - 0.032
  rotor_inertia_kg_m2: 2.8385e-05
  drag_translational_n_s_m:
  - 0.01
  - 0.01
  - 0.01
  drag_rotational_n_m_s2:
  - 0.012
  - 0.012
  - 0.012
  thrust_coeff_n_s2: 2.9842e-05
  drag_torque_coeff_n_m_s2: 3.232e-07
  arm_length_m: 0.25
  thrust_to_weight: 2.0
  rotor_speed_min_rad_s: 0.0
  motor_time_constant_s: 0.02
scenario:
  name: paper
  description: Table 3 step references and eq. 50 disturbances (Elyaalaoui et al.
    2023, Section 5)
  duration_s: 1.5
  start:
    pos_nwu_m:
    - 0.0
    - 0.0
    - 0.0
    yaw_rad: 0.0
  reference:
    transition: step
    transition_s: 0.0
    yaw_rad: 0.001
    waypoints:
    - t_s: 0.0
      pos_nwu_m:
      - 0.6
      - 0.6
      - 0.6
      yaw_rad: 0.001
    - t_s: 10.0
      pos_nwu_m:
      - 0.3
      - 0.6
      - 0.6
      yaw_rad: 0.001
    - t_s: 20.0
      pos_nwu_m:
      - 0.3
      - 0.3
      - 0.6
      yaw_rad: 0.001
    - t_s: 30.0
      pos_nwu_m:
      - 0.6
      - 0.3
      - 0.6
      yaw_rad: 0.001
    - t_s: 40.0
      pos_nwu_m:
      - 0.6
      - 0.6
      - 0.6
      yaw_rad: 0.001
    - t_s: 50.0
      pos_nwu_m:
      - 0.6
      - 0.6
      - 0.0
      yaw_rad: 0.001
  disturbance_scale: 1.0
  disturbance:
    x:
    - from_s: 10.0
      to_s: 80.0
      offset: 0.3
    y:
    - from_s: 0.0
      to_s: 20.0
      offset: 0.2
    - from_s: 20.0
      to_s: 50.0
      offset: -0.2
    - from_s: 50.0
      to_s: 80.0
      offset: 0.2
    z:
    - from_s: 10.0
      to_s: 40.0
      offset: 0.2
    - from_s: 40.0
      to_s: 80.0
      offset: -0.3
    phi:
    - from_s: 0.0
      to_s: 40.0
      sin:
      - - 0.5
        - 0.5
    theta:
    - from_s: 10.0
      to_s: 40.0
      cos:
      - - 0.5
        - 1.0
    - from_s: 40.0
      to_s: 80.0
      offset: 0.4
      cos:
      - - 0.5
        - 0.2
      - - 1.0
        - 0.3
    psi:
    - from_s: 0.0
      to_s: 10.0
      sin:
      - - 0.5
        - 0.7
    - from_s: 40.0
      to_s: 80.0
      offset: 1.0
      sin:
      - - 0.5
        - 0.1
  sensor_noise:
    pos_m: 0.0
    vel_m_s: 0.0
    euler_rad: 0.0
    euler_rate_rad_s: 0.0
controllers:
  ptfsmc:
    preset: tuned
    h_margin: 1.2
    fractional_method: sumexp
    fractional_options:
      sumexp:
        tol: 1.0e-10
        horizon_s: 86400.0
      oustaloup:
        n: 2
        band_rad_s:
        - 0.02
        - 100.0
      gl:
        memory_s: 10.0
    attitude_filter:
      natural_frequency_rad_s: 50.0
      damping: 1.0
      rate_max_rad_s: 3.0
      acc_max_rad_s2: 100.0
    limits:
      tilt_max_deg: 35.0
      uc_min_m_s2: 2.0
    position:
      Tc: 2.0
      Td: 4.0
      gamma: 5.0
      alpha: 0.4
      q: 0.5
      qs: 0.5
      h: auto
      h_jump_window_s: 1.0
    attitude:
      Tc: 0.8851
      Td: 0.5715
      gamma: 10.5524
      alpha: 0.4
      q: 0.5
      qs: 0.5
      h: auto
      h_jump_window_s: 1.0
    switching_gain_used:
    - 0.0
    - 0.10806824670852706
    - 0.0
    - 0.33355731154794066
    - 0.0
    - 0.4084045832668944
offboard:
  identity:
    source_system: 1
    source_component: 191
    target_system: 1
    target_component: 1
    heartbeat_hz: 1.0
  control:
    rate_hz: 250.0
    output_connect: attitude
    output_embedded: torque
    tilt_max_deg: 35.0
  telemetry:
    attitude_source: ATTITUDE
    position_source: LOCAL_POSITION_NED
    tick_on: attitude_and_position
    position_rate_hz: 0.0
    extended_sys_state_hz: 5.0
    streams_off:
    - ATTITUDE_QUATERNION
    - HIGHRES_IMU
    - GLOBAL_POSITION_INT
    - ODOMETRY
    - ATTITUDE_TARGET
    - POSITION_TARGET_LOCAL_NED
    - VFR_HUD
    - TIMESYNC
    stale_timeout_s: 0.5
    position_max_age_s: 0.5
    max_time_jump_s: 1.0
  sequence:
    allowed_vehicle_types:
    - 2
    allow_takeover: false
    prestream_s: 1.0
    prestream_min_rate_hz: 2.0
  timeouts:
    heartbeat_s: 10.0
    precheck_s: 5.0
    rates_s: 5.0
    prestream_s: 10.0
    offboard_s: 5.0
    arm_s: 5.0
    fly_margin_s: 60.0
    land_s: 60.0
    disarm_s: 5.0
    failsafe_command_s: 2.0
    ack_s: 0.5
    command_retries: 3
  failsafe:
    action: land
  thrust_model:
    hover_thrust: 0.5
    thrust_min: 0.0
    thrust_max: 1.0
    adapt: false
    adapt_time_constant_s: 2.0
    hover_min: 0.1
    hover_max: 0.9
  embedded_sitl:
    auto_disarm_after_landing: false
    free_run_speed: 50.0
    lockstep_timeout_s: 5.0
  signing:
    require_signed: false
