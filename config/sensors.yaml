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
    accel_noise_m_s2_rt_hz: [0.032, 0.108, 0.089]  # m/s²/√Hz per body axis FLU x, y, z: PX4 SIH v1.16's IMU (sih.cpp
                                    #   reconstruct_sensors_signals, armed: noiseGauss3f(0.5, 1.7, 1.4) m/s² per sample at
                                    #   its 250 Hz loop, i.e. sigma/√250). Not isotropic: y is 3.4x x (measured in EKF2's
                                    #   velocity jitter: y/x 3.1, z/x 2.5, docs/sensing.md)
    accel_bias_sigma_m_s2: 0.03     # m/s²; turn-on bias, 1 sigma per axis, constant over a flight (ours)
    gyro_noise_rad_s_rt_hz: [0.0089, 0.0044, 0.0019]  # rad/s/√Hz per body axis (roll, pitch, yaw rate): PX4 SIH v1.16
                                    #   (noiseGauss3f(0.14, 0.07, 0.03) rad/s per 250 Hz sample; EKF2's roll/pitch/yaw
                                    #   jitter measured 2.0 : 1 : 0.49)
    gyro_bias_sigma_rad_s: 0.002    # rad/s; turn-on gyro bias per axis, left in the published rates (ours)
    published_rate_noise_rad_s: [0.04, 0.02, 0.0085]  # rad/s per published sample (roll, pitch, yaw rate): what PX4
                                    #   SIH's ATTITUDE rates carry (measured sample to sample), its gyro after PX4's
                                    #   low-pass filter; the raw density above would be 0.089/0.044/0.019 at 100 Hz
  attitude:                   # the attitude filter in its small-angle error form: δθ' = −(δθ − n_ref)/τ + b_g + w_g
    tilt_time_constant_s: 4.0       # s; roll/pitch correction time (tuned to PX4 SIH EKF2's roll/pitch error τ 2.4-5.7 s)
    heading_time_constant_s: 6.0    # s; yaw correction time (measured: PX4 SIH yaw error τ 6.1 s)
    tilt_reference_noise_rad: 0.02  # rad; accelerometer-tilt reference noise per sample at the filter rate (ours)
    heading_reference_noise_rad: 0.05  # rad; magnetometer heading noise per sample (ours)
    residual_gyro_bias_rad_s: [0.002, 0.002, 0.015]  # rad/s; 1 sigma per axis (roll, pitch, yaw) of the bias the
                                    #   attitude filter integrates. Roll/pitch: ours, small (SIH's gyro has no bias, sih.cpp;
                                    #   EKF2's estimate of it wanders a little). Yaw: tuned to PX4 SIH's yaw error, 45-146
                                    #   mrad RMS and mostly a flight-long offset (EKF2's mechanism not identified; it does
                                    #   not drive the position error, docs/sensing.md)
  gps:
    rate_hz: 8                      # Hz; PX4 SIH v1.16's SensorGpsSim (125 ms; GPS_RAW_INT measured 8.06 Hz)
    pos_noise_m: [0.2, 0.135, 0.5]  # m; white, per world axis N, W, up: SensorGpsSim adds 0.2 m as an angle to latitude
                                    #   and longitude alike, so east gets 0.2 cos(47.4°) = 0.135 m (GPS_RAW_INT - truth
                                    #   measured 0.19-0.20 / 0.136-0.139 / 0.49-0.52 m over 3 flights)
    vel_noise_m_s: [0.06, 0.077, 0.158]  # m/s; white, per world axis: SensorGpsSim noiseGauss3f(0.06, 0.077, 0.158)
                                    #   (measured N 0.053-0.064, W 0.074-0.083)
  baro:
    rate_hz: 20                     # Hz; PX4 SIH v1.16's SensorBaroSim (ScheduleOnInterval 50 ms)
    noise_m: 0.085                  # m; white: SensorBaroSim adds 1 Pa RMS, 1 / (rho g) = 0.085 m at SIH's 489 m
    drift_sigma_m: 0.35             # m; 1 sigma of a slow drift, a Gauss-Markov process (ours: SIH's baro has none, a
                                    #   real one drifts with weather and temperature; it is what the filter's baro bias is
                                    #   for, and what made the estimate meet the ground while the baro was trusted over GNSS)
    drift_time_constant_s: 30.0     # s; correlation time of the drift (ours)
  filter:                     # the Kalman filter's own tuning (what it assumes, not what the sensors do)
    accel_process_noise_m_s2_rt_hz: 0.035  # m/s²/√Hz; EKF2_ACC_NOISE 0.35 m/s² at EKF2's 100 Hz: 0.35·√0.01
    accel_bias_process_noise_m_s3_rt_hz: 0.0003  # m/s³/√Hz; EKF2_ACC_B_NOISE 0.003 at 100 Hz: 0.003·√0.01
    accel_bias_init_m_s2: 0.2       # m/s²; initial bias uncertainty (EKF2_ABL_LIM 0.4 / 2)
    gps_pos_h_m: 0.5                # m; EKF2_GPS_P_NOISE (EKF2 itself takes max(it, eph) = 0.9 m with SIH's GPS; with
                                    #   0.9 / 0.4 these 3-state filters, which lack EKF2's tilt-velocity coupling, wander
                                    #   ~2x PX4's y error: docs/sensing.md)
    gps_pos_v_m: 0.75               # m; EKF2 uses 1.5 x EKF2_GPS_P_NOISE vertically
    gps_vel_m_s: 0.3                # m/s; EKF2_GPS_V_NOISE (EKF2 takes max(it, sAcc) = 0.4 m/s with SIH's GPS, see above)
    gps_vel_v_m_s: 0.3              # m/s; vertical: EKF2_GPS_V_NOISE as horizontally (EKF2 itself takes 1.5 x max(it, sAcc)
                                    #   = 0.6 m/s; at 0.45 the height error grows from 13 to 17 cm RMS and the estimate
                                    #   wanders 0.45 m above the truth in 30 % of 55 s hovers instead of 15 %: docs/sensing.md)
    baro_m: 3.5                     # m; EKF2_BARO_NOISE
    height_reference: gnss          # gnss | baro: the height sensor fused as it is; the other is fused through a bias of its
                                    #   own. EKF2_HGT_REF, GNSS by default since PX4 1.14 (EKF2 also has range finder, vision)
    height_bias_nsd_m_s_rt_hz: 0.13 # m/s/√Hz; random walk of the other sensor's bias: EKF2's baro_bias_nsd (and
                                    #   gps_hgt_bias_nsd), 0.13 (ekf2 common.h); its variance is capped at the
                                    #   sensor's own measurement variance (setMaxStateNoise)
