# quadfo-mav tune preset: ptfsmc, --output torque, vehicle config/vehicle.yaml.
# Use with --config (quadfo-mav sim / fly).
# Budget 60 evaluations (56 used, 224 flights of 20 s, scalar engine, 220.1 s wall); score 0.518 -> 0.2972 on the tuning sample.
ptfsmc:
  preset: tuned
  presets:
    tuned:
      attitude:
        Tc: 0.41526
        Td: 1.2767
        gamma: 2.8606
        alpha: 0.25996
        q: 0.51675
        qs: 0.73609
        h: auto
        h_jump_window_s: 1.0
      position:
        Tc: 2.0219
        Td: 12.438
        gamma: 0.5485
        alpha: 0.26318
        q: 0.18008
        qs: 0.78929
        h: auto
        h_jump_window_s: 1.0
provenance:
  tool: quadfo-mav tune
  engine: scalar
  controller: ptfsmc
  output: torque
  vehicle: config/vehicle.yaml
  seed: 0
  budget: 60
  evaluations: 56
  generations: 5
  popsize: 11
  flights_per_evaluation: 4
  flights: 224
  wall_s: 220.1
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
    position.Tc: 2.0219
    position.Td: 12.438
    position.gamma: 0.5485
    position.alpha: 0.26318
    position.q: 0.18008
    position.qs: 0.78929
    attitude.Tc: 0.41526
    attitude.Td: 1.2767
    attitude.gamma: 2.8606
    attitude.alpha: 0.25996
    attitude.q: 0.51675
    attitude.qs: 0.73609
  start_score: 0.5179522652783173
  best_score: 0.29716063770790735
  best_found_at_evaluation: 50
  held_out:
    size: 8
    seed: 1000003
    duration_s: 80.0
    dt_s: 0.001
    control_dt_s: 0.004
    start:
      score: 0.19128063424929462
      mean_cost: 0.16293776568585733
      worst_cost: 0.27251761185022844
      iae_pos_per_s_m: 0.07106553453292505
      iae_att_per_s_rad: 0.007249880694596112
      tv_torque_fs_per_s: 15.205095091667236
      saturation_fraction: 0.017193750000000032
      max_pos_err_m: 0.6265977630298427
      failed: 0
    tuned:
      score: 0.18418433078436575
      mean_cost: 0.1577520998386957
      worst_cost: 0.2401964780287611
      iae_pos_per_s_m: 0.1213907606747488
      iae_att_per_s_rad: 0.009712620974741322
      tv_torque_fs_per_s: 5.024743637841109
      saturation_fraction: 0.0030500000000000397
      max_pos_err_m: 0.6481652793657109
      failed: 0
    tuned_beats_start: true
