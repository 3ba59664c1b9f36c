# PTTSMM, the paper's comparator (SPEC §6): integer-order predefined-time terminal sliding mode,
#   s = e_dot + Phi_{q,Tc}(e),  u = (1/b)[y_dd_d - f(y) - Phi'(e) e_dot - Phi_{qs,Td}(s) - k sign s].
# Its gains are not in the paper (reference [6] is not recoverable); the predefined times are Table 2's
# PTFSMC values so that both controllers are asked for the same settling times.

position:                 # x, y, z
  Tc: 2.0                 # s, manifold time (Table 2 position T_c, as for PTFSMC)
  Td: 4.0                 # s, reaching time: not 1.0 (Table 2's position T_s) for the reason given in
                          #   ptfsmc.yaml's tuned preset: the sig^(1-qs) reaching term limit-cycles against
                          #   the attitude loop's lag (43 % of the time saturated with 1.0; 9 % with 4.0)
  q: 0.5                  # SPEC §5/§6 default (q <= 0.5 keeps Phi' mild)
  qs: 0.5                 # SPEC default
  k: auto                 # m/s²; auto = k_margin x max|d| of the scenario's disturbance profile
  eps: 0.05               # m, half-width of the C1 regularisation of Phi' (ours): Phi'(0) = 9.0 /s, a manifold
                          #   the attitude loop can follow (0.01 m: 19.8 /s, chattering doubles)
  sign_boundary: 0.0      # m/s; 0: k sign(s) as SPEC §6 writes it (a boundary layer only for attitude output)
  k_unmodelled_m_s2: [0.0, 0.0, 0.0]  # m/s², x/y/z, added to k: auto: disturbances the profile does not model;
                          #   none in a simulation, where the profile is the whole disturbance (attitude_output: a real one)
attitude:                 # roll, pitch, yaw
  Tc: 0.8851              # s (Table 2 attitude T_c)
  Td: 0.5715              # s (Table 2 attitude T_s)
  q: 0.5                  # SPEC default
  qs: 0.5                 # SPEC default
  k: auto                 # rad/s²; auto as above
  eps: 0.01               # rad, regularisation half-width (ours): Phi'(0) = 44 /s
  sign_boundary: 0.0      # rad/s; 0: k sign(s) as written

k_margin: 1.2             # margin on max|d| (SPEC §5's margin, reused)

attitude_filter:          # second-order command filter for phi_d, theta_d and derivatives (SPEC §3); as PTFSMC
  natural_frequency_rad_s: 20.0   # rad/s; ours (ptfsmc.yaml: 50). The position law's k sign(s) makes phi_d,
                                  #   theta_d chatter; the filter's phi_dd feeds that into the torques: at
                                  #   50 rad/s torques saturate 20-50 % of the paper scenario, at 20 rad/s ~0 %
  damping: 1.0                    # critically damped
  rate_max_rad_s: 3.0             # rad/s; ours
  acc_max_rad_s2: 100.0           # rad/s²; ours, 2/3 of the roll authority at hover (153 rad/s²)

limits:                   # SPEC §3 saturations
  tilt_max_deg: 35.0      # deg, SPEC §3 default
  uc_min_m_s2: 2.0        # m/s², as PTFSMC

attitude_output:          # --output attitude (SET_ATTITUDE_TARGET): an autopilot's attitude loop flies the setpoint;
                          # applied over position by the offboard client (load_gains(output="attitude")).
                          # Why: behind PX4's attitude loop (MC_ROLL_P 6.5 1/s, ~0.15 s time constant) the
                          # position law's velocity feedback near zero error (Phi'(0) = 9 /s with eps 0.05, plus
                          # the reaching term's sig^0.5 slope) and the relay k sign(s) limit-cycle at ~1 Hz: SITL,
                          # 40 s of the paper scenario, attitude output: tilt at its 35 deg limit 37 % of the time,
                          # phi/theta RMSE 240/258 mrad, steady errors 24 cm. This law has no integral action:
                          # only the relay rejects the constant disturbances, so calming it leaves an offset.
                          # Measured (Tc/Td/eps/sign_boundary): 4/8/0.05/0 tilt limit never hit, steady 8.6 cm
                          # still cycling; 4/8/0.2/0.05 7 cm; 4/8/0.2/0.1 5.7 cm; 4/16/0.3/0.1 4.0 cm with
                          # phi RMSE 9 mrad (calm, the remaining error is mostly the disturbance offset).
                          # On a real autopilot, autopilot below: what it adds (k_unmodelled_m_s2) and a boundary layer
                          # widened with it.
  use: true
  position:
    Tc: 4.0               # s, CHANGED from 2: halves k_c of Phi(e)
    Td: 16.0              # s, CHANGED from 4: k_s / 4, the reaching term's sig^0.5 slope near s = 0
    eps: 0.3              # m, CHANGED from 0.05: Phi'(0) from 9.0 to 2.1 /s (with Tc 4; velocity gain below the attitude
                          #   loop's bandwidth, as PX4's MPC_XY_VEL_P_ACC 1.8)
    sign_boundary: 0.1    # m/s, CHANGED from 0: k sat(s/0.1) instead of the relay k sign(s), which limit-cycles
                          #   behind the attitude loop's lag whatever the other gains
  autopilot:              # over position when the vehicle is a real autopilot (--connect; not the bundled SITL, whose
                          # only disturbance is the scenario's profile: there these values made the steady error worse,
                          # x 4.0 -> 5.3 cm, and the tilt-setpoint error 9/21 -> 15/18 mrad phi/theta)
    use: true
    position:
      k_unmodelled_m_s2: [0.5, 0.5, 0.9]  # m/s², x/y/z, CHANGED from 0: SPEC's k >= sup|d| counts every disturbance,
                          #   and on a real autopilot the scenario's profile (not even injected there) is not all of it.
                          #   Measured trim demands (mean tilt setpoint x g, 15-50 s, 18 Dec 2026): PX4 SIH 6-43 mrad of
                          #   roll, to 0.42 m/s² (either sign, different at every PX4 start: EKF2's tilt and yaw bias),
                          #   pitch to 40 mrad; ArduPilot's MOT_THST_HOVER 0.39 against its true hover thrust 0.362: 7.7 %
                          #   or 0.75 m/s² at liftoff, until the client's hover estimate has adapted. With the profile's
                          #   bound alone (y 0.24, x/z 0.36) the rest came from Phi_s(s), at a steady y error of 0.5-1.1 m
                          #   on PX4 SIH (issue 11's excursion failsafe) and a 33 % first-step z overshoot on ArduPilot
                          #   (issue 14). 1.2 x the largest measured (k_margin); x as y: the bias's direction is arbitrary.
                          #   z on ArduPilot, first-step overshoot: +0 33 %, +0.2 27 %, +0.5 14-15 %, +0.9 4.3-4.9 %
      sign_boundary: 0.4  # m/s, CHANGED from 0.1: the boundary layer's slope k/b, not k alone, is what limit-cycles
                          #   behind the attitude loop; with the k above, bundled SITL 50 s phi/theta RMSE: 0.1: 78/90 mrad,
                          #   0.25: 39/66, 0.3: 22/32, 0.4: 15/18, 0.5: 12/15 (steady errors growing with it)

tuning:                   # quadfo-mav tune (docs/tuning.md): the gains it searches, bounds and scale, per --output;
                          # the counterparts of PTFSMC's (no gamma, alpha: this law has none) plus the
                          # regularisation eps. Bounds ours (about a decade either side of the values above);
                          # k stays auto. sign_boundary is searched only for attitude output, where it is in use.
  torque:
    - {key: position.Tc,  lo: 0.3,   hi: 20.0, scale: log}      # s
    - {key: position.Td,  lo: 0.3,   hi: 40.0, scale: log}      # s
    - {key: position.q,   lo: 0.1,   hi: 0.9,  scale: linear}
    - {key: position.qs,  lo: 0.1,   hi: 0.9,  scale: linear}
    - {key: position.eps, lo: 0.005, hi: 0.5,  scale: log}      # m
    - {key: attitude.Tc,  lo: 0.05,  hi: 5.0,  scale: log}      # s
    - {key: attitude.Td,  lo: 0.05,  hi: 10.0, scale: log}      # s
    - {key: attitude.q,   lo: 0.1,   hi: 0.9,  scale: linear}
    - {key: attitude.qs,  lo: 0.1,   hi: 0.9,  scale: linear}
    - {key: attitude.eps, lo: 0.001, hi: 0.2,  scale: log}      # rad
  attitude:
    - {key: position.Tc,  lo: 0.3,   hi: 40.0, scale: log}      # s
    - {key: position.Td,  lo: 0.3,   hi: 80.0, scale: log}      # s
    - {key: position.q,   lo: 0.1,   hi: 0.9,  scale: linear}
    - {key: position.qs,  lo: 0.1,   hi: 0.9,  scale: linear}
    - {key: position.eps, lo: 0.01,  hi: 1.0,  scale: log}      # m
    - {key: position.sign_boundary, lo: 0.0, hi: 0.5, scale: linear}   # m/s
