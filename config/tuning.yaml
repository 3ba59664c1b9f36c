# quadfo-mav tune (quadfo_mav/tuning, docs/tuning.md): the tuning flight, the Monte-Carlo sample, the objective
# and the optimiser. A --tuning FILE gives a partial copy of this file whose keys replace these.
# All values ours (not the paper's); the reasons are beside them.

flight:                     # the flight every evaluation flies (the gains' own controller files say what is tuned)
  scenario: paper           # bundled scenario name or a YAML path
  duration_s: 0.0           # s; 0 = the scenario's own (80 s for paper), the held-out flight's length. Not the first
                            #   20 s: that window has the take-off, two steps and the 10 s disturbance jump, but not
                            #   the 40-80 s disturbances (theta 0.4 + cos, psi 1 rad/s^2, z -0.3 m/s^2) nor the 50 s
                            #   descent, and it weighs the take-off transient 4x. PTFSMC gains tuned on it lost on
                            #   the 80 s held-out flights (0.124 -> 0.142, 18 Dec 2026). dt 2 ms against held-out's
                            #   1 ms is not a cause: the starting gains score 0.1405 on the tuning sample at both.
                            #   Cost: about 4x the 20 s window (2-3 CPU s per 80 s flight with the scalar engine)
  dt_s: 0.002               # s, plant step (RK4; the 20-50 ms motor lag is integrated exactly)
  control_dt_s: 0.004       # s, controller period when the sample gives none (sample.control_dt_s below)
  autopilot_attitude_dt_s: 0.002   # s, --output attitude: the autopilot's attitude loop period (the SITL's 500 Hz)

held_out:                   # the report's comparison of starting and tuned gains, on samples the tuner never saw
  size: 8                   # flights per gain set
  seed_offset: 1000003      # the held-out sample is drawn with seed + this (a different stream from the tuning sample)
  duration_s: 0.0           # s; 0 = the scenario's full length (80 s for paper)
  dt_s: 0.001               # s; quadfo-mav sim's default
  control_dt_s: 0.004       # s; when the sample gives none (the held-out sample cycles through sample.control_dt_s too)

sample:                     # the Monte-Carlo sample each gain set is scored over (drawn once per tune, seeded)
  size: 4                   # flights per evaluation (the same flights for every gain set: common random numbers)
  control_dt_s: [0.004, 0.002]   # s; flight k flies item k mod 2: 250 Hz (fly's default rate) and 500 Hz.
                            #   Why: PTFSMC gains tuned at 250 Hz only flew at 250 Hz and diverged in quadfo-mav sim
                            #   at 500 Hz and 1 kHz (x, y flew off within 10 s; measured 18 Dec 2026). 1 kHz (sim's
                            #   default) needs flight.dt_s 0.001, twice the cost per flight
  mass: [0.85, 1.15]        # factor on the plant's mass (uniform); the controller is designed for the nominal vehicle
  inertia: [0.8, 1.2]       # factor on the plant's moments of inertia (one factor for all three)
  motor_time_constant: [0.75, 1.5]   # factor on the motor time constant
  disturbance: [0.5, 1.5]   # factor on every disturbance of the scenario
  initial_error_m: [0.0, 0.1]        # m, start offset in a random horizontal direction
  sensor_noise: [0.0, 1.0]  # factor on the noise profile below (white noise now; a gps profile later)
  noise_profile:            # 1-sigma white noise on what the controller sees, at factor 1
    pos_m: 0.002
    vel_m_s: 0.01
    euler_rad: 0.001
    euler_rate_rad_s: 0.01

objective:                  # per flight: a weighted sum of SPEC §8 metrics, each per second of flight
  weights:
    iae_pos: 1.0            # per m: position IAE (x + y + z) / duration = mean |error| summed over the axes
    iae_att: 1.0            # per rad: attitude IAE (phi, theta, psi, airborne) / duration; against the setpoint
    tv_torque: 0.001        # per (full scale/s): torque total variation, each axis over the vehicle's full-scale
                            #   torque, per second (chattering); today's presets with the sample's noise: PTFSMC
                            #   ~40, PTTSMM ~57, PID ~3 at 250 Hz. Not 0.005: with it chattering outweighed
                            #   tracking, and the tuned PTFSMC traded RMSE x 6.8 -> 17.6 cm (nominal, noise-free)
                            #   for a third of the torque variation
    saturation: 0.5         # per fraction of the flight with any saturation flag set (tilt, thrust, torque, rotor)
  divergence_penalty: 10.0  # added for a flight that diverged or left excursion_m, times (1 + fraction of the flight
                            #   lost): ~100x the score of a good flight, and earlier failures score worse
  excursion_m: 2.0          # m; a position error beyond this counts as divergence
  robust: cvar              # cvar: mean of the worst (1 - cvar_level) share of the sample; worst; or mean
  cvar_level: 0.5           # with 4 flights: the mean of the worst 2

optimiser:                  # CMA-ES (the cma package) in normalised coordinates [0, 1]^n
  sigma0: 0.15              # initial step, in units of each gain's [lo, hi] range (log or linear)
  popsize: 0                # gain sets per generation; 0 = cma's default 4 + 3 ln n (11 for n = 12)
