# quadfo-mav tune --tuning config/tuning/px4_sih.yaml: the sample for a preset that flies PX4 SIH
# (keys not given here are config/tuning.yaml's).
# Why: PX4 SIH has no disturbances but GPS-grade sensing through EKF2. Tuned against the paper's eq. 50
# disturbances (factor 0.5-1.5) and motion-capture noise, the PTFSMC attitude-output gains were better in the
# model (held-out score 1.19 -> 0.35) and worse on PX4 SIH: RMSE x/y 52/64 cm against 11/15 cm for the
# starting gains, and the excursion failsafe fired at 47.7 s (measured 18 Dec 2026). Without disturbances the
# model agreed with PX4 (starting gains better: position IAE/T 0.080 against 0.141 m).

flight:
  duration_s: 50.0          # s; fly hands over to PX4's own LAND at 50 s (the paper scenario's z = 0 step), so a PX4
                            #   flight is the first 50 s of the scenario: tune on that, not on 30 s on the ground

objective:
  weights:
    tv_torque: 0.005        # the weight these presets were tuned with (attitude output: the torques are the
                            #   autopilot's, a few full scales per second, so the term is small either way)

sample:
  mass: [0.95, 1.05]        # SIH's own parameters are known exactly (../shared/px4-sih/README.md): the tolerances
  inertia: [0.9, 1.1]       #   stand for our plant's approximations of SIH (thrust law, drag), not for an unknown
  motor_time_constant: [0.9, 1.1]   #   airframe. Why: with the paper vehicle's 0.75-1.5 x motor lag, the starting
                            #   gains failed in the model on the slow-motor flights, and the PTFSMC tuned there
                            #   bought robustness to a 75 ms motor SIH does not have: better in the model (held-out
                            #   0.98 -> 0.30), worse on PX4 SIH (RMSE x/y 19/25 cm against 10/18 cm, 18 Dec 2026)
  control_dt_s: []          # fly's 250 Hz only (flight.control_dt_s): PX4 flies the attitude setpoint at that rate
  disturbance: [0.0, 0.3]   # small unmodelled forces and torques, not the paper's profile
  sensor_noise: [0.5, 1.0]
  noise_profile:            # white noise near EKF2's output on SIH (velocity std ~0.1 m/s in hover, measured)
    pos_m: 0.02
    vel_m_s: 0.05
    euler_rad: 0.002
    euler_rate_rad_s: 0.02

held_out:
  duration_s: 50.0          # s; as flight.duration_s: what PX4 flies before its LAND
  dt_s: 0.002               # the autopilot loop's step (flight.autopilot_attitude_dt_s); half the cost of 1 ms
