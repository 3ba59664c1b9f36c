# quadfo-mav tune preset: pttsmm, --output torque, vehicle config/vehicle.yaml.
# Use with --config (quadfo-mav sim / fly).
# Budget 23 evaluations (21 used, 84 flights of 80 s, scalar engine, 1510.2 s wall); score 0.1874 -> 0.1458 on the tuning sample.
pttsmm:
  attitude:
    Tc: 1.3273
    Td: 1.1133
    q: 0.61174
    qs: 0.53427
    k: auto
    eps: 0.020208
    sign_boundary: 0.0
  position:
    Tc: 2.4163
    Td: 3.0888
    q: 0.3629
    qs: 0.45808
    k: auto
    eps: 0.043281
    sign_boundary: 0.0
provenance:
  tool: quadfo-mav tune
  engine: scalar
  controller: pttsmm
  output: torque
  vehicle: config/vehicle.yaml
  seed: 0
  budget: 23
  evaluations: 21
  generations: 2
  popsize: 10
  flights_per_evaluation: 4
  flights: 84
  wall_s: 1510.2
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
    position.q: 0.5
    position.qs: 0.5
    position.eps: 0.05
    attitude.Tc: 0.8851
    attitude.Td: 0.5715
    attitude.q: 0.5
    attitude.qs: 0.5
    attitude.eps: 0.01
  tuned_gains:
    position.Tc: 2.4163
    position.Td: 3.0888
    position.q: 0.3629
    position.qs: 0.45808
    position.eps: 0.043281
    attitude.Tc: 1.3273
    attitude.Td: 1.1133
    attitude.q: 0.61174
    attitude.qs: 0.53427
    attitude.eps: 0.020208
  start_score: 0.1873930623909541
  best_score: 0.14582152905044232
  best_found_at_evaluation: 6
  held_out:
    size: 8
    seed: 1000003
    duration_s: 80.0
    dt_s: 0.001
    control_dt_s: 0.004
    start:
      score: 0.22271461067554604
      mean_cost: 0.16109247459084475
      worst_cost: 0.27140359501176775
      iae_pos_per_s_m: 0.09055381077820376
      iae_att_per_s_rad: 0.004959442852922713
      tv_torque_fs_per_s: 45.7995334597182
      saturation_fraction: 0.03955937500000012
      max_pos_err_m: 0.5996137869246982
      failed: 0
    tuned:
      score: 0.13853600358988188
      mean_cost: 0.11349086901950524
      worst_cost: 0.16602011845168244
      iae_pos_per_s_m: 0.05640562101867537
      iae_att_per_s_rad: 0.009704342191357674
      tv_torque_fs_per_s: 46.463718309472185
      saturation_fraction: 0.0018343750000000152
      max_pos_err_m: 0.6002913949588446
      failed: 0
    tuned_beats_start: true
