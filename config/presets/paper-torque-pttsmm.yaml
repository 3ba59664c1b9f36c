# quadfo-mav tune preset: pttsmm, --output torque, vehicle config/vehicle.yaml.
# Use with --config (quadfo-mav sim / fly).
# Budget 60 evaluations (51 used, 204 flights of 20 s, scalar engine, 273.8 s wall); score 0.5737 -> 0.3665 on the tuning sample.
pttsmm:
  attitude:
    Tc: 2.3219
    Td: 1.8244
    q: 0.55638
    qs: 0.23289
    k: auto
    eps: 0.10286
    sign_boundary: 0.0
  position:
    Tc: 4.2711
    Td: 2.7999
    q: 0.61373
    qs: 0.41944
    k: auto
    eps: 0.11975
    sign_boundary: 0.0
provenance:
  tool: quadfo-mav tune
  engine: scalar
  controller: pttsmm
  output: torque
  vehicle: config/vehicle.yaml
  seed: 0
  budget: 60
  evaluations: 51
  generations: 5
  popsize: 10
  flights_per_evaluation: 4
  flights: 204
  wall_s: 273.8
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
    position.q: 0.5
    position.qs: 0.5
    position.eps: 0.05
    attitude.Tc: 0.8851
    attitude.Td: 0.5715
    attitude.q: 0.5
    attitude.qs: 0.5
    attitude.eps: 0.01
  tuned_gains:
    position.Tc: 4.2711
    position.Td: 2.7999
    position.q: 0.61373
    position.qs: 0.41944
    position.eps: 0.11975
    attitude.Tc: 2.3219
    attitude.Td: 1.8244
    attitude.q: 0.55638
    attitude.qs: 0.23289
    attitude.eps: 0.10286
  start_score: 0.5737308957597346
  best_score: 0.3664864782047478
  best_found_at_evaluation: 50
  held_out:
    size: 8
    seed: 1000003
    duration_s: 80.0
    dt_s: 0.001
    control_dt_s: 0.004
    start:
      score: 0.370305644551454
      mean_cost: 0.30749721793918133
      worst_cost: 0.4623065974344362
      iae_pos_per_s_m: 0.09568315195579302
      iae_att_per_s_rad: 0.006610535775807955
      tv_torque_fs_per_s: 32.06008104151607
      saturation_fraction: 0.08980625000000003
      max_pos_err_m: 0.5924636254620266
      failed: 0
    tuned:
      score: 0.2745877215575847
      mean_cost: 0.23437619288367287
      worst_cost: 0.3612919810362051
      iae_pos_per_s_m: 0.09143399345119646
      iae_att_per_s_rad: 0.012968830937942178
      tv_torque_fs_per_s: 25.986548698906844
      saturation_fraction: 8.124999999999932e-05
      max_pos_err_m: 0.6007970965624394
      failed: 0
    tuned_beats_start: true
