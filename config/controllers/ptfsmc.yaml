# PTFSMC, the paper's controller (SPEC §5; Elyaalaoui et al. 2023, eq. 19-23 and 42-49).
# Units: s (times), 1/s (gamma), dimensionless (alpha, q, qs); h in the channel's acceleration unit
# (m/s² or rad/s²) per s^(1-alpha). Loops: position = x, y, z (Table 2 indices 7, 9, 11),
# attitude = roll, pitch, yaw (indices 1, 3, 5).

preset: tuned          # which entry of `presets` runs: paper (Table 2 as printed) | tuned (see below).
                       # Default tuned: with the paper's values the closed loop on config/vehicle.yaml (20 ms
                       # motor lag) chatters with the tilt saturated 98 % of the paper scenario's first 50 s,
                       # errors up to 26 cm, no step settling to 1 cm (also with the paper's Oustaloup method).

presets:
  paper:
    position:
      Tc: 2.0          # s, manifold time T_c (Table 2 "T c7,c9,c11")
      Td: 1.0          # s, reaching time T_d (Table 2 "T s7,s9,s11")
      gamma: 5.0       # 1/s, gamma (Table 2 "k y7,y9,y11", read as gamma per SPEC §5)
      alpha: 0.4       # fractional order (Table 2, symbol lost)
      q: 0.5           # not in the paper: SPEC §5 default
      qs: 0.5          # not in the paper: SPEC §5 default
      h: auto          # SPEC §5 default: h_margin x max |D^(1-alpha) d| of the scenario's profile
      h_jump_window_s: 0.0   # s; 0 = the plain supremum of SPEC §5 (jumps included)
    attitude:
      Tc: 0.8851       # s (Table 2 "T c1,c3,c5")
      Td: 0.5715       # s (Table 2 "T s1,s3,s5")
      gamma: 10.5524   # 1/s (Table 2 "k y1,y3,y5", read as gamma)
      alpha: 0.4       # Table 2
      q: 0.5           # SPEC §5 default
      qs: 0.5          # SPEC §5 default
      h: auto          # SPEC §5 default
      h_jump_window_s: 0.0   # s; plain supremum
  tuned:               # = paper, except the two changes marked CHANGED (measured on the paper scenario, 1 ms)
    position:
      Tc: 2.0          # s, Table 2
      Td: 4.0          # s, CHANGED from 1.0: with Td = 1 the reaching law's sig^(1-qs) term, whose gain grows
                       #   without bound as sigma -> 0, limit-cycles against the attitude loop's lag (motor
                       #   20 ms + command filter). Paper scenario, first 50 s, this preset but Td = 1: tilt
                       #   or torque saturated 12.6 % of the time, attitude total variation 1.22 rad/s, and
                       #   with a 20 rad/s command filter it flies away; with Td = 4: 0.6 %, 0.39 rad/s.
                       #   Td = 4 cuts k_s = pi/(2 qs Td) by 4; 0.3 m steps still settle to 1 cm in ~2.4 s,
                       #   well inside the 10 s between reference steps.
      gamma: 5.0       # 1/s, Table 2
      alpha: 0.4       # Table 2
      q: 0.5           # SPEC §5 default
      qs: 0.5          # SPEC §5 default
      h: auto          # SPEC §5 default
      h_jump_window_s: 1.0   # s, CHANGED from 0: eq. 50's disturbances jump, and at a jump D^(1-alpha) d is
                             #   singular (sampled: ~60x the jump at 1 ms), so the plain supremum gives
                             #   h = 26..43 (position), 39..128 (attitude): a relay that holds the tilt at its
                             #   limit (this preset without the window: saturated 95 % of the first 50 s,
                             #   errors up to 21 cm). Leaving 1 s after each jump out of the supremum gives
                             #   h = 0.16..0.26 (position), 0.41..0.84 (attitude), the same at any controller
                             #   step; the reaching condition holds again 1 s after each jump.
    attitude:
      Tc: 0.8851       # s, Table 2
      Td: 0.5715       # s, Table 2
      gamma: 10.5524   # 1/s, Table 2
      alpha: 0.4       # Table 2
      q: 0.5           # SPEC §5 default
      qs: 0.5          # SPEC §5 default
      h: auto          # SPEC §5 default
      h_jump_window_s: 1.0   # s, CHANGED from 0, see position

h_margin: 1.2          # margin on the computed bound of |D^(1-alpha) d| (SPEC §5)
fractional_method: sumexp   # default operator method (SPEC §4 accurate default); the paper used oustaloup
fractional_options:         # per-method options of quadfo_mav.fractional.make_operator
  sumexp:
    tol: 1.0e-10            # relative error of the history kernel (fractional module default)
    horizon_s: 86400.0      # s, history span kept to tol (fractional module default)
  oustaloup:
    n: 2                    # 2n+1 poles/zeros: "two-order Oustaloup modified filter" (paper, Remark 4)
    band_rad_s: [0.02, 100.0]   # rad/s, the paper's band (Remark 4)
  gl:
    memory_s: 10.0          # s, short-memory length (SPEC §4; 0 = full memory, cost grows with time);
                            #   ours: 10 s of history, 10^4 taps at 1 ms

attitude_filter:       # second-order command filter giving phi_d, theta_d and their derivatives (SPEC §3)
  natural_frequency_rad_s: 50.0   # rad/s; ours, not the paper's. Its lag adds to the attitude loop's in the
                                  #   position loop: still-air limit cycle of the tuned preset 0.15 mm / 1.3 Hz at
                                  #   50 rad/s, 2 mm at 20 rad/s. (pttsmm.yaml uses 20 rad/s, for its own reason.)
  damping: 1.0                    # critically damped: no overshoot of the attitude reference
  rate_max_rad_s: 3.0             # rad/s (~170 deg/s), limit on phi_d/theta_d rates; ours
  acc_max_rad_s2: 100.0           # rad/s², limit on the feed-forward phi_dd; ours: 2/3 of the roll authority at
                                  #   hover (full-scale torque 2.45 N m / Ixx 0.016 kg m² = 153 rad/s²)

limits:                # SPEC §3 saturations (not in the paper)
  tilt_max_deg: 35.0   # deg, SPEC §3 default
  uc_min_m_s2: 2.0     # m/s², smallest upward specific force Uc (ours: ~g/5 keeps thrust and tilt authority)

attitude_output:       # --output attitude (SET_ATTITUDE_TARGET): an autopilot's attitude loop flies the setpoint,
                       # not this controller's torque law. Applied over the selected preset's position loop by the
                       # offboard client (quadfo_mav/controllers/__init__.py, load_gains(output="attitude")).
                       # Why: PX4's attitude loop (MC_ROLL_P 6.5 1/s + rate PID; the bundled SITL's copy) follows a
                       # tilt setpoint with a ~0.15 s time constant, no phi_dd feed-forward. This position loop's
                       # velocity feedback (gamma = 5 1/s, plus the unbounded slopes of Phi's and Phi_s's
                       # sig^0.5 terms near zero error) crosses over at ~5 rad/s, where that attitude loop already
                       # lags ~40 deg: on the SITL, paper scenario, the preset above limit-cycles at 1.0 Hz with
                       # a growing amplitude (tilt setpoint up to 0.35 rad, 11 % of the flight at the 35 deg limit,
                       # phi/theta RMSE 207/228 mrad, steady errors 10 cm). The cascade PID, whose velocity loop
                       # crosses at ~1.8 rad/s, flies fine. Measured on the SITL, 40 s of the paper scenario,
                       # attitude output (Tc/Td/gamma): 2/4/5 limit cycle as above; 2/4/2.5 tilt limit never hit
                       # but phi RMSE 56 mrad; 4/8/2.5 21 mrad; 4/8/2.0 19 mrad, steady errors 1.3 cm.
  use: true
  position:
    gamma: 2.0         # 1/s, CHANGED from 5 (Table 2): velocity crossover ~2 rad/s, a third of the attitude loop's
                       #   bandwidth (6.5 rad/s), as PX4's own cascade (MPC_XY_VEL_P_ACC 1.8) keeps it
    Tc: 4.0            # s, CHANGED from 2: halves k_c of Phi(e) (its sig^0.5 slope near e = 0 is what
                       #   keeps the cycle going once gamma is lowered: 2/4/2.5 -> 4/8/2.5 cut phi RMSE 56 -> 21 mrad)
    Td: 8.0            # s, CHANGED from 4 (tuned): halves k_s of the reaching law, the same reason as Tc

tuning:                # quadfo-mav tune (docs/tuning.md): the gains it searches, bounds and scale, per --output.
                       # Keys are paths into the selected preset (position.* / attitude.*); units are the gains'
                       # own (above). Bounds are ours: about a decade either side of Table 2, inside the ranges
                       # where the law is defined (alpha, q, qs in (0, 1)); log for times and gains (relative
                       # steps), linear for the exponents. h stays auto (it follows alpha and the scenario).
  torque:
    - {key: position.Tc,    lo: 0.3,  hi: 20.0,  scale: log}      # s
    - {key: position.Td,    lo: 0.3,  hi: 40.0,  scale: log}      # s
    - {key: position.gamma, lo: 0.3,  hi: 50.0,  scale: log}      # 1/s
    - {key: position.alpha, lo: 0.1,  hi: 0.9,   scale: linear}
    - {key: position.q,     lo: 0.1,  hi: 0.9,   scale: linear}
    - {key: position.qs,    lo: 0.1,  hi: 0.9,   scale: linear}
    - {key: attitude.Tc,    lo: 0.05, hi: 5.0,   scale: log}      # s
    - {key: attitude.Td,    lo: 0.05, hi: 10.0,  scale: log}      # s
    - {key: attitude.gamma, lo: 1.0,  hi: 100.0, scale: log}      # 1/s
    - {key: attitude.alpha, lo: 0.1,  hi: 0.9,   scale: linear}
    - {key: attitude.q,     lo: 0.1,  hi: 0.9,   scale: linear}
    - {key: attitude.qs,    lo: 0.1,  hi: 0.9,   scale: linear}
  attitude:            # the autopilot flies the attitude: only the position loop is this controller's
    - {key: position.Tc,    lo: 0.3,  hi: 40.0,  scale: log}      # s
    - {key: position.Td,    lo: 0.3,  hi: 80.0,  scale: log}      # s
    - {key: position.gamma, lo: 0.1,  hi: 20.0,  scale: log}      # 1/s
    - {key: position.alpha, lo: 0.1,  hi: 0.9,   scale: linear}
    - {key: position.q,     lo: 0.1,  hi: 0.9,   scale: linear}
    - {key: position.qs,    lo: 0.1,  hi: 0.9,   scale: linear}
