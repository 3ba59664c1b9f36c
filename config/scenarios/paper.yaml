# The benchmark scenario of Elyaalaoui et al. 2023, Section 5 (SPEC §7): Table 3 step references and the
# eq. 50 disturbances. Times in s, positions in m (world NWU: x north, y west, z up), angles in rad.
# Loaded and validated by quadfo_mav/scenario.py; a --config file's `scenario:` section overrides any key.

name: paper
description: "Table 3 step references and eq. 50 disturbances (Elyaalaoui et al. 2023, Section 5)"
duration_s: 80.0                    # Section 5 / Table 3 ("50 -> 80"; figures end at 80 s)

start:                              # initial condition, Section 5: [x0 y0 z0] = 0, [phi0 theta0 psi0] = 0
  pos_nwu_m: [0.0, 0.0, 0.0]        # on the ground
  yaw_rad: 0.0

reference:
  transition: step                  # step: Table 3 as printed (zero derivatives between steps);
                                    # min_jerk: smoothed transitions (see paper_smooth.yaml)
  transition_s: 0.0                 # s, duration of each min_jerk transition (ignored for step)
  yaw_rad: 0.001                    # psi_d, Table 3 ("[0.001] at 0"; the "[0.0] at 80" row is read as the end)
  waypoints:                        # Table 3; each position holds from t_s until the next waypoint.
    - {t_s: 0.0,  pos_nwu_m: [0.6, 0.6, 0.6]}
    - {t_s: 10.0, pos_nwu_m: [0.3, 0.6, 0.6]}
    - {t_s: 20.0, pos_nwu_m: [0.3, 0.3, 0.6]}
    - {t_s: 30.0, pos_nwu_m: [0.6, 0.3, 0.6]}
    - {t_s: 40.0, pos_nwu_m: [0.6, 0.6, 0.6]}
    - {t_s: 50.0, pos_nwu_m: [0.6, 0.6, 0.0]}   # Table 3's last row (80 s) repeats this one: end of run

# Additive accelerations (eq. 50): x, y, z in m/s² (NWU), phi, theta, psi in rad/s². Each segment is
# offset + sum(a sin(w t)) + sum(a cos(w t)) on [from_s, to_s) ([from_s, to_s] when to_s is the end,
# duration_s); zero outside the segments. The minus signs were lost in the paper's text extraction;
# the alternating signs below are SPEC §7's reconstruction.
disturbance_scale: 1.0              # factor on every disturbance (1: eq. 50 as reconstructed)
disturbance:
  x:                                # dx = 0 on [0,10); 0.3 on [10,80]
    - {from_s: 10.0, to_s: 80.0, offset: 0.3}
  y:                                # dy = 0.2 on [0,20); -0.2 on [20,50); 0.2 on [50,80]
    - {from_s: 0.0,  to_s: 20.0, offset: 0.2}
    - {from_s: 20.0, to_s: 50.0, offset: -0.2}
    - {from_s: 50.0, to_s: 80.0, offset: 0.2}
  z:                                # dz = 0 on [0,10); 0.2 on [10,40); -0.3 on [40,80]
    - {from_s: 10.0, to_s: 40.0, offset: 0.2}
    - {from_s: 40.0, to_s: 80.0, offset: -0.3}
  phi:                              # dphi = 0.5 sin(0.5 t) on [0,40)
    - {from_s: 0.0,  to_s: 40.0, sin: [[0.5, 0.5]]}        # [amplitude, angular frequency rad/s]
  theta:                            # dtheta = 0.5 cos(t) on [10,40); 0.5 cos(0.2 t) + cos(0.3 t) + 0.4 on [40,80]
    - {from_s: 10.0, to_s: 40.0, cos: [[0.5, 1.0]]}
    - {from_s: 40.0, to_s: 80.0, offset: 0.4, cos: [[0.5, 0.2], [1.0, 0.3]]}
  psi:                              # dpsi = 0.5 sin(0.7 t) on [0,10); 0.5 sin(0.1 t) + 1 on [40,80]
    - {from_s: 0.0,  to_s: 10.0, sin: [[0.5, 0.7]]}
    - {from_s: 40.0, to_s: 80.0, offset: 1.0, sin: [[0.5, 0.1]]}

# Not in the paper: white Gaussian noise added to what the controller sees (1-sigma values), drawn from a
# generator seeded by `quadfo-mav sim --seed`. 0 disables it (the paper's perfect measurements).
sensor_noise:
  pos_m: 0.0
  vel_m_s: 0.0
  euler_rad: 0.0
  euler_rate_rad_s: 0.0
