# quadfo-mav tune preset: ptfsmc, --output attitude, vehicle config/vehicles/px4_sih.yaml.
# Use with --config (quadfo-mav sim --output attitude / fly --output attitude).
# Budget 37 evaluations (37 used, 148 flights of 50 s, scalar engine, 2703.3 s wall); score 0.2071 -> 0.198 on the tuning sample.
ptfsmc:
  attitude_output:
    use: true
    position:
      Tc: 3.5275
      Td: 32.283
      gamma: 2.0853
      alpha: 0.27285
      q: 0.47862
      qs: 0.5257
      h: auto
      h_jump_window_s: 1.0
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
  controller: ptfsmc
  output: attitude
  vehicle: config/vehicles/px4_sih.yaml
  seed: 0
  budget: 37
  evaluations: 37
  generations: 4
  popsize: 9
  flights_per_evaluation: 4
  flights: 148
  wall_s: 2703.3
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
    duration_s: 50.0
    dt_s: 0.002
    control_dt_s: 0.004
    autopilot_attitude_dt_s: 0.002
  sample:
    size: 4
    control_dt_s: []
    mass:
    - 0.95
    - 1.05
    inertia:
    - 0.9
    - 1.1
    motor_time_constant:
    - 0.9
    - 1.1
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
    position.Tc: 4.0
    position.Td: 8.0
    position.gamma: 2.0
    position.alpha: 0.4
    position.q: 0.5
    position.qs: 0.5
  tuned_gains:
    position.Tc: 3.5275
    position.Td: 32.283
    position.gamma: 2.0853
    position.alpha: 0.27285
    position.q: 0.47862
    position.qs: 0.5257
  start_score: 0.20711386709029822
  best_score: 0.19802085650799656
  best_found_at_evaluation: 24
  held_out:
    size: 8
    seed: 1000003
    duration_s: 50.0
    dt_s: 0.002
    control_dt_s: 0.004
    start:
      score: 0.18562846181648926
      mean_cost: 0.17638241374805608
      worst_cost: 0.1977485430083779
      iae_pos_per_s_m: 0.08772419550108335
      iae_att_per_s_rad: 0.02665466061250965
      tv_torque_fs_per_s: 12.400711526892627
      saturation_fraction: 0.0
      max_pos_err_m: 0.6043287398654441
      failed: 0
    tuned:
      score: 0.17439872165642314
      mean_cost: 0.1674021073255695
      worst_cost: 0.19268396125954193
      iae_pos_per_s_m: 0.0883361936140288
      iae_att_per_s_rad: 0.01707884600529285
      tv_torque_fs_per_s: 12.397413541249573
      saturation_fraction: 0.0
      max_pos_err_m: 0.6025304485953731
      failed: 0
    tuned_beats_start: true
