# quadfo-mav tune preset: ptfsmc, --output torque, vehicle config/vehicle.yaml.
# Use with --config (quadfo-mav sim / fly).
# Budget 45 evaluations (45 used, 180 flights of 80 s, scalar engine, 2929.9 s wall); score 0.1405 -> 0.1045 on the tuning sample.
ptfsmc:
  preset: tuned
  presets:
    tuned:
      attitude:
        Tc: 4.9958
        Td: 0.47374
        gamma: 4.9297
        alpha: 0.33121
        q: 0.51075
        qs: 0.48492
        h: auto
        h_jump_window_s: 1.0
      position:
        Tc: 3.8661
        Td: 4.0046
        gamma: 2.2247
        alpha: 0.36735
        q: 0.27494
        qs: 0.69489
        h: auto
        h_jump_window_s: 1.0
provenance:
  tool: quadfo-mav tune
  engine: scalar
  controller: ptfsmc
  output: torque
  vehicle: config/vehicle.yaml
  seed: 0
  budget: 45
  evaluations: 45
  generations: 4
  popsize: 11
  flights_per_evaluation: 4
  flights: 180
  wall_s: 2929.9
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
    position.Tc: 3.8661
    position.Td: 4.0046
    position.gamma: 2.2247
    position.alpha: 0.36735
    position.q: 0.27494
    position.qs: 0.69489
    attitude.Tc: 4.9958
    attitude.Td: 0.47374
    attitude.gamma: 4.9297
    attitude.alpha: 0.33121
    attitude.q: 0.51075
    attitude.qs: 0.48492
  start_score: 0.14054877385797565
  best_score: 0.104532502357955
  best_found_at_evaluation: 38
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
      score: 0.08734816978391427
      mean_cost: 0.07894717368821312
      worst_cost: 0.10372793059427828
      iae_pos_per_s_m: 0.058382733830820134
      iae_att_per_s_rad: 0.005763390576683704
      tv_torque_fs_per_s: 13.461986780709235
      saturation_fraction: 0.002678125000000095
      max_pos_err_m: 0.6012493564327481
      failed: 0
    tuned_beats_start: true
