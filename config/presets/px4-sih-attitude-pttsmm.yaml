# quadfo-mav tune preset: pttsmm, --output attitude, vehicle config/vehicles/px4_sih.yaml.
# Use with --config (quadfo-mav sim --output attitude / fly --output attitude).
# Budget 28 evaluations (28 used, 112 flights of 20 s, scalar engine, 246 s wall); score 1.013 -> 0.8467 on the tuning sample.
pttsmm:
  attitude_output:
    use: true
    position:
      Tc: 7.7482
      Td: 9.0222
      q: 0.48525
      qs: 0.3877
      k: auto
      eps: 0.24932
      sign_boundary: 0.13978
    autopilot: {use: false}   # as tuned and flown: before pttsmm.yaml's attitude_output.autopilot (18 Dec 2026)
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
  controller: pttsmm
  output: attitude
  vehicle: config/vehicles/px4_sih.yaml
  seed: 0
  budget: 28
  evaluations: 28
  generations: 3
  popsize: 9
  flights_per_evaluation: 4
  flights: 112
  wall_s: 246.0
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
    position.Tc: 4.0
    position.Td: 16.0
    position.q: 0.5
    position.qs: 0.5
    position.eps: 0.3
    position.sign_boundary: 0.1
  tuned_gains:
    position.Tc: 7.7482
    position.Td: 9.0222
    position.q: 0.48525
    position.qs: 0.3877
    position.eps: 0.24932
    position.sign_boundary: 0.13978
  start_score: 1.0132640505503385
  best_score: 0.8466975311353101
  best_found_at_evaluation: 5
  held_out:
    size: 8
    seed: 1000003
    duration_s: 80.0
    dt_s: 0.002
    control_dt_s: 0.004
    start:
      score: 1.4791942996461946
      mean_cost: 0.9817250648608049
      worst_cost: 1.509526303711492
      iae_pos_per_s_m: 0.8720651222847406
      iae_att_per_s_rad: 0.06460196516530356
      tv_torque_fs_per_s: 9.011595482152117
      saturation_fraction: 0.0
      max_pos_err_m: 0.8517396757992266
      failed: 0
    tuned:
      score: 1.4469890216304802
      mean_cost: 0.9199902035548255
      worst_cost: 1.5095278905361056
      iae_pos_per_s_m: 0.8239525762170523
      iae_att_per_s_rad: 0.049495053799881686
      tv_torque_fs_per_s: 9.308514707578317
      saturation_fraction: 0.0
      max_pos_err_m: 0.7998536337773947
      failed: 0
    tuned_beats_start: true
