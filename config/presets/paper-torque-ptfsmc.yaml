# quadfo-mav tune preset: ptfsmc, --output torque, vehicle config/vehicle.yaml.
# Use with --config (quadfo-mav sim / fly).
# Budget 23 evaluations (23 used, 92 flights of 80 s, scalar engine, 2093.5 s wall); score 0.1405 -> 0.11 on the tuning sample.
ptfsmc:
  preset: tuned
  presets:
    tuned:
      attitude:
        Tc: 2.9145
        Td: 0.67351
        gamma: 10.37
        alpha: 0.49156
        q: 0.51611
        qs: 0.59451
        h: auto
        h_jump_window_s: 1.0
      position:
        Tc: 2.4061
        Td: 6.1997
        gamma: 2.1002
        alpha: 0.41853
        q: 0.44397
        qs: 0.77025
        h: auto
        h_jump_window_s: 1.0
provenance:
  tool: quadfo-mav tune
  engine: scalar
  controller: ptfsmc
  output: torque
  vehicle: config/vehicle.yaml
  seed: 0
  budget: 23
  evaluations: 23
  generations: 2
  popsize: 11
  flights_per_evaluation: 4
  flights: 92
  wall_s: 2093.5
  jobs: 2
  objective:
    weights:
      iae_pos: 1.0
      iae_att: 1.0
      tv_torque: 0.001
      saturation: 0.5
    divergence_penalty: 10.0
    excursion_m: 2.0
    robust: cvar
    cvar_level: 0.5
  flight:
    scenario: paper
    duration_s: 0.0
    dt_s: 0.002
    control_dt_s: 0.004
    autopilot_attitude_dt_s: 0.002
  sample:
    size: 4
    control_dt_s:
    - 0.004
    - 0.002
    mass:
    - 0.85
    - 1.15
    inertia:
    - 0.8
    - 1.2
    motor_time_constant:
    - 0.75
    - 1.5
    disturbance:
    - 0.5
    - 1.5
    initial_error_m:
    - 0.0
    - 0.1
    sensor_noise:
    - 0.0
    - 1.0
    noise_profile:
      pos_m: 0.002
      vel_m_s: 0.01
      euler_rad: 0.001
      euler_rate_rad_s: 0.01
  sample_seed: 0
  start_gains:
    position.Tc: 2.0
    position.Td: 4.0
    position.gamma: 5.0
    position.alpha: 0.4
    position.q: 0.5
    position.qs: 0.5
    attitude.Tc: 0.8851
    attitude.Td: 0.5715
    attitude.gamma: 10.5524
    attitude.alpha: 0.4
    attitude.q: 0.5
    attitude.qs: 0.5
  tuned_gains:
    position.Tc: 2.4061
    position.Td: 6.1997
    position.gamma: 2.1002
    position.alpha: 0.41853
    position.q: 0.44397
    position.qs: 0.77025
    attitude.Tc: 2.9145
    attitude.Td: 0.67351
    attitude.gamma: 10.37
    attitude.alpha: 0.49156
    attitude.q: 0.51611
    attitude.qs: 0.59451
  start_score: 0.14054877385797565
  best_score: 0.11002812856020897
  best_found_at_evaluation: 21
  held_out:
    size: 8
    seed: 1000003
    duration_s: 80.0
    dt_s: 0.001
    control_dt_s: 0.004
    start:
      score: 0.1070704446053309
      mean_cost: 0.0933224747392378
      worst_cost: 0.11485023870515654
      iae_pos_per_s_m: 0.05018588134948851
      iae_att_per_s_rad: 0.004704317832916126
      tv_torque_fs_per_s: 35.26196305683314
      saturation_fraction: 0.006340625000000041
      max_pos_err_m: 0.600100464500647
      failed: 0
    tuned:
      score: 0.08940437669706805
      mean_cost: 0.08009250244165614
      worst_cost: 0.10380899201166607
      iae_pos_per_s_m: 0.055177049727154315
      iae_att_per_s_rad: 0.004018710210740108
      tv_torque_fs_per_s: 20.401430003761703
      saturation_fraction: 0.0009906250000000086
      max_pos_err_m: 0.6003481230755797
      failed: 0
    tuned_beats_start: true
