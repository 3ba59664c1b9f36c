# quadfo-mav tune preset: pid, --output torque, vehicle config/vehicle.yaml.
# Use with --config (quadfo-mav sim / fly).
# Budget 34 evaluations (34 used, 136 flights of 20 s, scalar engine, 267.3 s wall); score 0.2426 -> 0.1864 on the tuning sample.
pid:
  attitude:
    p:
    - 6.2474
    - 6.2474
    - 3.9731
    rate_max_deg_s:
    - 220.0
    - 220.0
    - 200.0
  position:
    p:
    - 1.2794
    - 1.2794
    - 3.1908
    vel_max_xy_m_s: 12.0
    vel_max_up_m_s: 3.0
    vel_max_down_m_s: 1.0
  rate:
    p:
    - 0.16721
    - 0.16721
    - 0.29803
    i:
    - 0.17733
    - 0.17733
    - 0.25
    d:
    - 0.006337
    - 0.006337
    - 0.0
    int_lim:
    - 0.3
    - 0.3
    - 0.3
    d_cutoff_hz: 30.0
  velocity:
    p:
    - 3.6558
    - 3.6558
    - 6.1514
    i:
    - 0.32432
    - 0.32432
    - 1.4111
    d:
    - 0.14831
    - 0.14831
    - 0.0
    int_lim_m_s2:
    - 9.8
    - 9.8
    - 9.8
    d_cutoff_hz: 5.0
provenance:
  tool: quadfo-mav tune
  engine: scalar
  controller: pid
  output: torque
  vehicle: config/vehicle.yaml
  seed: 0
  budget: 34
  evaluations: 34
  generations: 3
  popsize: 11
  flights_per_evaluation: 4
  flights: 136
  wall_s: 267.3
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
    position.p[0,1]: 0.95
    position.p[2]: 1.0
    velocity.p[0,1]: 1.8
    velocity.p[2]: 4.0
    velocity.i[0,1]: 0.4
    velocity.i[2]: 2.0
    velocity.d[0,1]: 0.2
    attitude.p[0,1]: 6.5
    attitude.p[2]: 2.8
    rate.p[0,1]: 0.15
    rate.p[2]: 0.5
    rate.i[0,1]: 0.2
    rate.d[0,1]: 0.003
  tuned_gains:
    position.p[0,1]: 1.2794
    position.p[2]: 3.1908
    velocity.p[0,1]: 3.6558
    velocity.p[2]: 6.1514
    velocity.i[0,1]: 0.32432
    velocity.i[2]: 1.4111
    velocity.d[0,1]: 0.14831
    attitude.p[0,1]: 6.2474
    attitude.p[2]: 3.9731
    rate.p[0,1]: 0.16721
    rate.p[2]: 0.29803
    rate.i[0,1]: 0.17733
    rate.d[0,1]: 0.006337
  start_score: 0.24260678476841047
  best_score: 0.18643166378709175
  best_found_at_evaluation: 13
  held_out:
    size: 8
    seed: 1000003
    duration_s: 80.0
    dt_s: 0.001
    control_dt_s: 0.004
    start:
      score: 0.17533301612523597
      mean_cost: 0.14868092338447464
      worst_cost: 0.18577703867093356
      iae_pos_per_s_m: 0.13711908398999917
      iae_att_per_s_rad: 0.009519547006450562
      tv_torque_fs_per_s: 2.0422923880249306
      saturation_fraction: 0.0
      max_pos_err_m: 0.5991762254878221
      failed: 0
    tuned:
      score: 0.12620998938684666
      mean_cost: 0.10826143027599168
      worst_cost: 0.14559575962931
      iae_pos_per_s_m: 0.09126293405344513
      iae_att_per_s_rad: 0.013127825096418234
      tv_torque_fs_per_s: 2.9956711261283435
      saturation_fraction: 0.001749999999999953
      max_pos_err_m: 0.5986616423203591
      failed: 0
    tuned_beats_start: true
