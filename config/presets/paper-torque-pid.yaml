# quadfo-mav tune preset: pid, --output torque, vehicle config/vehicle.yaml.
# Use with --config (quadfo-mav sim / fly).
# Budget 23 evaluations (23 used, 92 flights of 80 s, scalar engine, 2021.3 s wall); score 0.1463 -> 0.1153 on the tuning sample.
pid:
  attitude:
    p:
    - 10.346
    - 10.346
    - 2.3933
    rate_max_deg_s:
    - 220.0
    - 220.0
    - 200.0
  position:
    p:
    - 3.4914
    - 3.4914
    - 0.58079
    vel_max_xy_m_s: 12.0
    vel_max_up_m_s: 3.0
    vel_max_down_m_s: 1.0
  rate:
    p:
    - 0.29839
    - 0.29839
    - 0.24062
    i:
    - 0.56618
    - 0.56618
    - 0.25
    d:
    - 0.0065424
    - 0.0065424
    - 0.0
    int_lim:
    - 0.3
    - 0.3
    - 0.3
    d_cutoff_hz: 30.0
  velocity:
    p:
    - 2.9532
    - 2.9532
    - 6.1683
    i:
    - 0.40463
    - 0.40463
    - 3.0072
    d:
    - 0.17035
    - 0.17035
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
  budget: 23
  evaluations: 23
  generations: 2
  popsize: 11
  flights_per_evaluation: 4
  flights: 92
  wall_s: 2021.3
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
    position.p[0,1]: 3.4914
    position.p[2]: 0.58079
    velocity.p[0,1]: 2.9532
    velocity.p[2]: 6.1683
    velocity.i[0,1]: 0.40463
    velocity.i[2]: 3.0072
    velocity.d[0,1]: 0.17035
    attitude.p[0,1]: 10.346
    attitude.p[2]: 2.3933
    rate.p[0,1]: 0.29839
    rate.p[2]: 0.24062
    rate.i[0,1]: 0.56618
    rate.d[0,1]: 0.0065424
  start_score: 0.14631072138008872
  best_score: 0.11530532485517361
  best_found_at_evaluation: 20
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
      score: 0.11061018193988975
      mean_cost: 0.10064979296862187
      worst_cost: 0.1265230437590304
      iae_pos_per_s_m: 0.07208768626379441
      iae_att_per_s_rad: 0.022296136460702602
      tv_torque_fs_per_s: 5.114407744124857
      saturation_fraction: 0.002303125
      max_pos_err_m: 0.5981863741117173
      failed: 0
    tuned_beats_start: true
