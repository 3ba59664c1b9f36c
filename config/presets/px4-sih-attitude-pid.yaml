# quadfo-mav tune preset: pid, --output attitude, vehicle config/vehicles/px4_sih.yaml.
# Use with --config (quadfo-mav sim --output attitude / fly --output attitude).
# Budget 28 evaluations (28 used, 112 flights of 20 s, scalar engine, 254 s wall); score 0.8061 -> 0.3326 on the tuning sample.
pid:
  position:
    p:
    - 1.1682
    - 1.1682
    - 1.4742
    vel_max_xy_m_s: 12.0
    vel_max_up_m_s: 3.0
    vel_max_down_m_s: 1.0
  velocity:
    p:
    - 1.4144
    - 1.4144
    - 2.5457
    i:
    - 0.13939
    - 0.13939
    - 3.009
    d:
    - 0.048351
    - 0.048351
    - 0.0
    int_lim_m_s2:
    - 9.8
    - 9.8
    - 9.8
    d_cutoff_hz: 5.0
vehicle:
  mass_kg: 1.0
  gravity_m_s2: 9.80665
  inertia_kg_m2:
  - 0.025
  - 0.025
  - 0.03
  rotor_inertia_kg_m2: 0.0
  drag_translational_n_s_m:
  - 1.0
  - 1.0
  - 1.0
  drag_rotational_n_m_s2:
  - 0.0
  - 0.0
  - 0.0
  thrust_coeff_n_s2: 5.0e-06
  drag_torque_coeff_n_m_s2: 1.0e-07
  arm_length_m: 0.2
  thrust_to_weight: 2.0394
  rotor_speed_min_rad_s: 0.0
  motor_time_constant_s: 0.05
provenance:
  tool: quadfo-mav tune
  engine: scalar
  controller: pid
  output: attitude
  vehicle: config/vehicles/px4_sih.yaml
  seed: 0
  budget: 28
  evaluations: 28
  generations: 3
  popsize: 9
  flights_per_evaluation: 4
  flights: 112
  wall_s: 254.0
  jobs: 2
  objective:
    weights:
      iae_pos: 1.0
      iae_att: 1.0
      tv_torque: 0.005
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
    control_dt_s: []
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
    - 0.0
    - 0.3
    initial_error_m:
    - 0.0
    - 0.1
    sensor_noise:
    - 0.5
    - 1.0
    noise_profile:
      pos_m: 0.02
      vel_m_s: 0.05
      euler_rad: 0.002
      euler_rate_rad_s: 0.02
  sample_seed: 0
  start_gains:
    position.p[0,1]: 0.95
    position.p[2]: 1.0
    velocity.p[0,1]: 1.8
    velocity.p[2]: 4.0
    velocity.i[0,1]: 0.4
    velocity.i[2]: 2.0
    velocity.d[0,1]: 0.2
  tuned_gains:
    position.p[0,1]: 1.1682
    position.p[2]: 1.4742
    velocity.p[0,1]: 1.4144
    velocity.p[2]: 2.5457
    velocity.i[0,1]: 0.13939
    velocity.i[2]: 3.009
    velocity.d[0,1]: 0.048351
  start_score: 0.8060729792677155
  best_score: 0.33262884624482053
  best_found_at_evaluation: 11
  held_out:
    size: 8
    seed: 1000003
    duration_s: 80.0
    dt_s: 0.002
    control_dt_s: 0.004
    start:
      score: 0.7204376026489555
      mean_cost: 0.46218841981856507
      worst_cost: 0.9762779456267097
      iae_pos_per_s_m: 0.14551816511605817
      iae_att_per_s_rad: 0.22299414133740003
      tv_torque_fs_per_s: 17.80522267302139
      saturation_fraction: 0.009299999999999808
      max_pos_err_m: 0.6016371769163287
      failed: 0
    tuned:
      score: 0.18347429948899566
      mean_cost: 0.16507265249578876
      worst_cost: 0.21248431509121
      iae_pos_per_s_m: 0.08766518908197811
      iae_att_per_s_rad: 0.020470264376417597
      tv_torque_fs_per_s: 11.387439807478609
      saturation_fraction: 0.0
      max_pos_err_m: 0.6011886134779324
      failed: 0
    tuned_beats_start: true
