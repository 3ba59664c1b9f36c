# quadfo-mav tune preset: pid, --output torque, vehicle config/vehicle.yaml.
# Use with --config (quadfo-mav sim / fly).
# Budget 60 evaluations (56 used, 224 flights of 20 s, scalar engine, 260 s wall); score 0.2616 -> 0.1912 on the tuning sample.
pid:
  attitude:
    p:
    - 5.6478
    - 5.6478
    - 4.6338
    rate_max_deg_s:
    - 220.0
    - 220.0
    - 200.0
  position:
    p:
    - 1.7687
    - 1.7687
    - 1.9776
    vel_max_xy_m_s: 12.0
    vel_max_up_m_s: 3.0
    vel_max_down_m_s: 1.0
  rate:
    p:
    - 0.12682
    - 0.12682
    - 0.67008
    i:
    - 0.13274
    - 0.13274
    - 0.25
    d:
    - 0.0048042
    - 0.0048042
    - 0.0
    int_lim:
    - 0.3
    - 0.3
    - 0.3
    d_cutoff_hz: 30.0
  velocity:
    p:
    - 5.6679
    - 5.6679
    - 3.4219
    i:
    - 0.62743
    - 0.62743
    - 1.3363
    d:
    - 0.29324
    - 0.29324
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
  budget: 60
  evaluations: 56
  generations: 5
  popsize: 11
  flights_per_evaluation: 4
  flights: 224
  wall_s: 260.0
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
    position.p[0,1]: 1.7687
    position.p[2]: 1.9776
    velocity.p[0,1]: 5.6679
    velocity.p[2]: 3.4219
    velocity.i[0,1]: 0.62743
    velocity.i[2]: 1.3363
    velocity.d[0,1]: 0.29324
    attitude.p[0,1]: 5.6478
    attitude.p[2]: 4.6338
    rate.p[0,1]: 0.12682
    rate.p[2]: 0.67008
    rate.i[0,1]: 0.13274
    rate.d[0,1]: 0.0048042
  start_score: 0.26164765603028134
  best_score: 0.19119876797808483
  best_found_at_evaluation: 36
  held_out:
    size: 8
    seed: 1000003
    duration_s: 80.0
    dt_s: 0.001
    control_dt_s: 0.004
    start:
      score: 0.1813079475635134
      mean_cost: 0.1536259209575661
      worst_cost: 0.1874513985042544
      iae_pos_per_s_m: 0.1373081270273496
      iae_att_per_s_rad: 0.00949053997393117
      tv_torque_fs_per_s: 1.365450791257066
      saturation_fraction: 0.0
      max_pos_err_m: 0.5992645010840363
      failed: 0
    tuned:
      score: 0.11079616894499952
      mean_cost: 0.09526548789049624
      worst_cost: 0.14577008662531957
      iae_pos_per_s_m: 0.05768744280772048
      iae_att_per_s_rad: 0.022406970041708184
      tv_torque_fs_per_s: 2.912965008213507
      saturation_fraction: 0.0012125000000000993
      max_pos_err_m: 0.5990938318494802
      failed: 0
    tuned_beats_start: true
