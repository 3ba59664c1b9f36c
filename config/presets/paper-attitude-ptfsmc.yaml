# quadfo-mav tune preset: ptfsmc, --output attitude, vehicle config/vehicle.yaml.
# Use with --config (quadfo-mav sim --output attitude / fly --output attitude).
# Budget 28 evaluations (28 used, 112 flights of 20 s, scalar engine, 392.9 s wall); score 0.3166 -> 0.2561 on the tuning sample.
ptfsmc:
  attitude_output:
    use: true
    position:
      Tc: 1.7039
      Td: 21.181
      gamma: 4.2319
      alpha: 0.56105
      q: 0.43368
      qs: 0.46316
      h: auto
      h_jump_window_s: 1.0
provenance:
  tool: quadfo-mav tune
  engine: scalar
  controller: ptfsmc
  output: attitude
  vehicle: config/vehicle.yaml
  seed: 0
  budget: 28
  evaluations: 28
  generations: 3
  popsize: 9
  flights_per_evaluation: 4
  flights: 112
  wall_s: 392.9
  jobs: 1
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
    duration_s: 20.0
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
    position.Tc: 4.0
    position.Td: 8.0
    position.gamma: 2.0
    position.alpha: 0.4
    position.q: 0.5
    position.qs: 0.5
  tuned_gains:
    position.Tc: 1.7039
    position.Td: 21.181
    position.gamma: 4.2319
    position.alpha: 0.56105
    position.q: 0.43368
    position.qs: 0.46316
  start_score: 0.3165748170879492
  best_score: 0.2561182533066198
  best_found_at_evaluation: 26
  held_out:
    size: 8
    seed: 1000003
    duration_s: 80.0
    dt_s: 0.001
    control_dt_s: 0.004
    start:
      score: 0.2979868610547381
      mean_cost: 0.23973221097773098
      worst_cost: 0.34881091781135404
      iae_pos_per_s_m: 0.2253857220494062
      iae_att_per_s_rad: 0.012721870831756759
      tv_torque_fs_per_s: 1.6246180965680337
      saturation_fraction: 0.0
      max_pos_err_m: 0.6983133802586751
      failed: 0
    tuned:
      score: 0.18647653726097943
      mean_cost: 0.14884577748371852
      worst_cost: 0.22646517199306532
      iae_pos_per_s_m: 0.12556764878956855
      iae_att_per_s_rad: 0.02170012977976249
      tv_torque_fs_per_s: 1.5779989143874338
      saturation_fraction: 0.0
      max_pos_err_m: 0.6461680187391573
      failed: 0
    tuned_beats_start: true
