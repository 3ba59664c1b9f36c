# quadfo-mav tune preset: pid, --output torque, vehicle config/vehicle.yaml.
# Use with --config (quadfo-mav sim / fly).
# Budget 45 evaluations (45 used, 180 flights of 80 s, scalar engine, 2761.6 s wall); score 0.1463 -> 0.08526 on the tuning sample.
pid:
  attitude:
    p:
    - 5.3585
    - 5.3585
    - 5.3097
    rate_max_deg_s:
    - 220.0
    - 220.0
    - 200.0
  position:
    p:
    - 1.8633
    - 1.8633
    - 1.2228
    vel_max_xy_m_s: 12.0
    vel_max_up_m_s: 3.0
    vel_max_down_m_s: 1.0
  rate:
    p:
    - 0.15687
    - 0.15687
    - 0.44379
    i:
    - 0.37988
    - 0.37988
    - 0.25
    d:
    - 0.0063786
    - 0.0063786
    - 0.0
    int_lim:
    - 0.3
    - 0.3
    - 0.3
    d_cutoff_hz: 30.0
  velocity:
    p:
    - 2.6806
    - 2.6806
    - 3.7814
    i:
    - 1.5906
    - 1.5906
    - 2.1597
    d:
    - 0.076989
    - 0.076989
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
  budget: 45
  evaluations: 45
  generations: 4
  popsize: 11
  flights_per_evaluation: 4
  flights: 180
  wall_s: 2761.6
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
    position.p[0,1]: 1.8633
    position.p[2]: 1.2228
    velocity.p[0,1]: 2.6806
    velocity.p[2]: 3.7814
    velocity.i[0,1]: 1.5906
    velocity.i[2]: 2.1597
    velocity.d[0,1]: 0.076989
    attitude.p[0,1]: 5.3585
    attitude.p[2]: 5.3097
    rate.p[0,1]: 0.15687
    rate.p[2]: 0.44379
    rate.i[0,1]: 0.37988
    rate.d[0,1]: 0.0063786
  start_score: 0.14631072138008872
  best_score: 0.08526205229947818
  best_found_at_evaluation: 25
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
      score: 0.08421997542171022
      mean_cost: 0.07703551752807217
      worst_cost: 0.09387335462101115
      iae_pos_per_s_m: 0.06012221304442247
      iae_att_per_s_rad: 0.01449267830277328
      tv_torque_fs_per_s: 2.4206261808764205
      saturation_fraction: 0.0
      max_pos_err_m: 0.599637987647347
      failed: 0
    tuned_beats_start: true
