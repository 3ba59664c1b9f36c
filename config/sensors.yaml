# Sensor profiles (quadfo_mav/sensing/): what the controller sees instead of the true state, in the bundled SITL
# (`quadfo-sitl --sensors NAME`) and the in-process simulation (`quadfo-mav sim --sensors NAME`). A --config
# file's `sensors:` section overrides any key (e.g. `sensors: {profile: gps, gps: {gps: {rate_hz: 5}}}`).
# Every value carries its unit in its name; the comment says where it comes from.

profile: perfect        # the profile used when none is named: perfect = the true state (the SITL's behaviour before)

mocap:                  # motion capture (Vicon/OptiTrack class): white noise on the published state
  pos_noise_m: 0.001          # m, 1 sigma; ours: "millimetre-grade" (typical Vicon position jitter 0.1-1 mm)
  vel_noise_m_s: 0.005        # m/s; ours: differentiated, filtered mocap positions at 100-250 Hz
  att_noise_rad: 0.001        # rad; ours: marker-tree attitude jitter ~0.05 deg
  rate_noise_rad_s: 0.002     # rad/s; ours: a quiet MEMS gyro (rates come from the IMU even with mocap)

gps:                    # GPS-grade: IMU + GPS + barometer fused by a loosely coupled Kalman filter (EKF2-like)
  estimator_rate_hz: 100      # Hz; filter rate (EKF2's: it predicts at 100 Hz on accumulated IMU deltas; between
                              #   steps the SITL carries the estimate forward by the true motion, as EKF2's output
                              #   predictor does with the IMU at its full rate)
  imu:
    accel_noise_m_s2_rt_hz: 0.004   # m/s²/√Hz; accelerometer white noise density (ICM-20602 class: 100 µg/√Hz)
    accel_bias_sigma_m_s2: 0.03     # m/s²; turn-on bias, 1 sigma per axis, constant over a flight (ours)
    gyro_noise_rad_s_rt_hz: 0.0003  # rad/s/√Hz; gyro white noise density (ICM-20602 class: 0.004 °/s/√Hz ~ 7e-5;
                                    #   ours x4 for vibration)
    gyro_bias_sigma_rad_s: 0.002    # rad/s; turn-on gyro bias per axis, left in the published rates (ours)
  attitude:                   # the attitude filter in its small-angle error form: δθ' = −(δθ − n_ref)/τ + b_g + w_g
    tilt_time_constant_s: 4.0       # s; roll/pitch correction time (tuned to PX4 SIH EKF2's roll/pitch error τ 2.4-5.7 s)
    heading_time_constant_s: 6.0    # s; yaw correction time (measured: PX4 SIH yaw error τ 6.1 s)
    tilt_reference_noise_rad: 0.02  # rad; accelerometer-tilt reference noise per sample at the filter rate (ours)
    heading_reference_noise_rad: 0.05  # rad; magnetometer heading noise per sample (ours)
    residual_gyro_bias_rad_s: 0.008 # rad/s; 1 sigma per axis of the bias the attitude filter integrates (tuned so the
                                    #   tilt error is 13-17 mrad RMS like PX4 SIH's 13-18 mrad)
  gps:
    rate_hz: 10                     # Hz; PX4 SIH's simulated GPS (issue 11: 5-10 Hz)
    pos_noise_h_m: 0.2              # m; white, per axis (PX4 SIH README: 0.2 m horizontal)
    pos_noise_v_m: 0.5              # m; white (PX4 SIH README: 0.5 m vertical)
    vel_noise_h_m_s: 0.06           # m/s; white, per axis (PX4 SIH README: velocity noise 0.06-0.16 m/s)
    vel_noise_v_m_s: 0.16           # m/s; white (ditto, upper end for the vertical)
  baro:
    rate_hz: 50                     # Hz; ours (PX4 SIH's barometer runs at 50 Hz... we assume the same)
    noise_m: 0.1                    # m; white altitude noise (ours; a BMP388 class sensor: ~0.1 m RMS)
    drift_sigma_m: 0.5              # m; 1 sigma of the slow drift, a Gauss-Markov process (tuned; PX4 README: z reads
                                    #   0.3-0.5 m below the start after landing)
    drift_time_constant_s: 30.0     # s; correlation time of the drift (ours: weather/thermal drift is slower still)
  filter:                     # the Kalman filter's own tuning (what it assumes, not what the sensors do)
    accel_process_noise_m_s2_rt_hz: 0.035  # m/s²/√Hz; EKF2_ACC_NOISE 0.35 m/s² at EKF2's 100 Hz: 0.35·√0.01
    accel_bias_process_noise_m_s3_rt_hz: 0.0003  # m/s³/√Hz; EKF2_ACC_B_NOISE 0.003 at 100 Hz: 0.003·√0.01
    accel_bias_init_m_s2: 0.2       # m/s²; initial bias uncertainty (EKF2_ABL_LIM 0.4 / 2)
    gps_pos_h_m: 1.0                # m; tuned (docs/sensing.md); EKF2_GPS_P_NOISE is 0.5, a floor under the receiver's eph
    gps_pos_v_m: 0.75               # m; EKF2 uses 1.5 x EKF2_GPS_P_NOISE vertically
    gps_vel_m_s: 0.6                # m/s; tuned (docs/sensing.md); EKF2_GPS_V_NOISE is 0.3, a floor under the receiver's sAcc
    baro_m: 1.0                     # m; tuned (docs/sensing.md); EKF2_BARO_NOISE is 3.5
