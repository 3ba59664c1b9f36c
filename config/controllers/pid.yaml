# Cascade PID in the style of PX4's multicopter controller (SPEC §6), the practitioner's baseline.
# Attitude and rate loops: PX4's defaults (v1.14 parameter names in brackets); where PX4 normalises, the code
# applies this vehicle's scale (rate loop: output 1 = full-scale torque of config/vehicle.yaml, as PX4's mixer does).
# Position and velocity loops: PX4's structure, gains from quadfo-mav tune (config/presets/paper-torque-pid.yaml:
# --controller pid --output torque --budget 34 --seed 0, its provenance block says how; held-out score 0.175 ->
# 0.126), PX4's defaults beside them. Why (issue 14, first-step overshoot within 10 %): PX4's defaults expect PX4's
# smoothed trajectories, not raw steps. On the bundled SITL they overshot the paper's steps by 12-15 % without its
# disturbances, and its 0.2 m/s² y push from t = 0 held the vehicle 0.12 m past the first target (0.2 / (0.95 x
# 1.8)) until the 0.4 1/s² integrator caught up: first-step overshoot x / y / z 15.4 / 28.1 / 0.0 %, with these
# 2.8 / 7.4 / 4.8 % (either output). On PX4 SIH (one flight each, attitude output) 23.7 / 42.8 / 4.5 % -> 0.3 / 0.0
# / 7.4 %: the stiffer loop follows EKF2's wandering estimate more closely; on ArduCopter SITL 7.8 / 6.8 / 0.0 % ->
# 4.2 / 3.5 / 0.0 %, phi/theta RMSE 4.5 -> 11.7 mrad. Costs: more tilt (0.22 rad on a step from the ground, PX4's
# 0.08), and far from the setpoint (tilt saturated) PX4's velocity anti-windup settles the integrator at
# a_max - kp e / 2, which with this kp lies past int_lim (tests/test_pid.py).

position:                       # position P -> velocity setpoint (mc_pos_control)
  p: [1.2794, 1.2794, 3.1908]   # 1/s, x y z [MPC_XY_P, MPC_XY_P, MPC_Z_P]; PX4 0.95, 0.95, 1.0
  vel_max_xy_m_s: 12.0          # m/s [MPC_XY_VEL_MAX]
  vel_max_up_m_s: 3.0           # m/s [MPC_Z_VEL_MAX_UP]
  vel_max_down_m_s: 1.0         # m/s [MPC_Z_VEL_MAX_DN]

velocity:                       # velocity PID -> acceleration setpoint (mc_pos_control)
  p: [3.6558, 3.6558, 6.1514]   # (m/s²)/(m/s) [MPC_XY_VEL_P_ACC, MPC_Z_VEL_P_ACC]; PX4 1.8, 1.8, 4.0
  i: [0.32432, 0.32432, 1.4111] # (m/s²)/m [MPC_XY_VEL_I_ACC, MPC_Z_VEL_I_ACC]; PX4 0.4, 0.4, 2.0
  d: [0.14831, 0.14831, 0.0]    # (m/s²)/(m/s²) [MPC_XY_VEL_D_ACC, MPC_Z_VEL_D_ACC], on measured acceleration;
                                #   PX4 0.2, 0.2, 0.0
  int_lim_m_s2: [9.8, 9.8, 9.8] # m/s², integrator clamp (PX4 limits the z integrator to g; same for xy here)
  d_cutoff_hz: 5.0              # Hz, low-pass of the velocity derivative [MPC_VELD_LP]

attitude:                       # attitude P -> rate setpoint (mc_att_control)
  p: [6.5, 6.5, 2.8]            # 1/s [MC_ROLL_P, MC_PITCH_P, MC_YAW_P]
  rate_max_deg_s: [220.0, 220.0, 200.0]  # deg/s [MC_ROLLRATE_MAX, MC_PITCHRATE_MAX, MC_YAWRATE_MAX]

rate:                           # rate PID -> normalised torque (mc_rate_control); x full-scale torque
  p: [0.15, 0.15, 0.5]          # per rad/s [MC_ROLLRATE_P, MC_PITCHRATE_P, MC_YAWRATE_P]; yaw scaled x2.5 from
                                #   PX4's 0.2: this vehicle's full-scale yaw acceleration, 2 c_d Omega_max² / Izz
                                #   = 6.6 rad/s², is ~2.5x below a typical PX4 quad's (~16 rad/s², estimate);
                                #   with 0.2/0.1 the paper's yaw disturbance (1.5 rad/s²) leaves 0.16 rad errors
  i: [0.2, 0.2, 0.25]           # per rad [MC_ROLLRATE_I, MC_PITCHRATE_I, MC_YAWRATE_I]; yaw x2.5 as above
  d: [0.003, 0.003, 0.0]        # per rad/s² [MC_ROLLRATE_D, MC_PITCHRATE_D, MC_YAWRATE_D]
  int_lim: [0.3, 0.3, 0.3]      # normalised [MC_RR_INT_LIM, MC_PR_INT_LIM, MC_YR_INT_LIM]
  d_cutoff_hz: 30.0             # Hz, low-pass of the rate derivative [IMU_DGYRO_CUTOFF]

limits:                         # thrust vector (SPEC §3)
  tilt_max_deg: 35.0            # deg, SPEC §3 default (PX4's MPC_TILTMAX_AIR is 45)
  uc_min_m_s2: 2.0              # m/s², smallest upward specific force (PX4: MPC_THR_MIN 0.12 of max thrust
                                #   = 0.12 x 2 g = 2.4 m/s² at thrust-to-weight 2; ours rounded to 2)

tuning:                         # quadfo-mav tune (docs/tuning.md): the gains it searches, bounds and scale, per
                                # --output. [0,1] = one value for x and y (roll and pitch): the vehicle is
                                # symmetric. Bounds ours: about a decade either side of PX4's defaults.
                                # Gains that are 0 above (D of z and yaw) stay 0: a log scale cannot start there.
  torque:
    - {key: "position.p[0,1]", lo: 0.2,  hi: 5.0,  scale: log}    # 1/s
    - {key: "position.p[2]",   lo: 0.2,  hi: 5.0,  scale: log}    # 1/s
    - {key: "velocity.p[0,1]", lo: 0.3,  hi: 10.0, scale: log}    # 1/s
    - {key: "velocity.p[2]",   lo: 0.5,  hi: 20.0, scale: log}    # 1/s
    - {key: "velocity.i[0,1]", lo: 0.05, hi: 5.0,  scale: log}    # 1/s²
    - {key: "velocity.i[2]",   lo: 0.1,  hi: 10.0, scale: log}    # 1/s²
    - {key: "velocity.d[0,1]", lo: 0.02, hi: 1.0,  scale: log}
    - {key: "attitude.p[0,1]", lo: 1.0,  hi: 20.0, scale: log}    # 1/s
    - {key: "attitude.p[2]",   lo: 0.5,  hi: 10.0, scale: log}    # 1/s
    - {key: "rate.p[0,1]",     lo: 0.03, hi: 0.8,  scale: log}    # per rad/s
    - {key: "rate.p[2]",       lo: 0.1,  hi: 2.0,  scale: log}    # per rad/s
    - {key: "rate.i[0,1]",     lo: 0.02, hi: 2.0,  scale: log}    # per rad
    - {key: "rate.d[0,1]",     lo: 0.0003, hi: 0.03, scale: log}  # per rad/s²
  attitude:                     # the autopilot's attitude and rate loops are its own: position side only
    - {key: "position.p[0,1]", lo: 0.2,  hi: 5.0,  scale: log}    # 1/s
    - {key: "position.p[2]",   lo: 0.2,  hi: 5.0,  scale: log}    # 1/s
    - {key: "velocity.p[0,1]", lo: 0.3,  hi: 10.0, scale: log}    # 1/s
    - {key: "velocity.p[2]",   lo: 0.5,  hi: 20.0, scale: log}    # 1/s
    - {key: "velocity.i[0,1]", lo: 0.05, hi: 5.0,  scale: log}    # 1/s²
    - {key: "velocity.i[2]",   lo: 0.1,  hi: 10.0, scale: log}    # 1/s²
    - {key: "velocity.d[0,1]", lo: 0.02, hi: 1.0,  scale: log}
