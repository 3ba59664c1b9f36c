# The PX4 v1.16 SIH quadrotor (../shared/px4-sih/README.md: PX4's SIH_* defaults) in this project's model
# (SPEC §2, config/vehicle.yaml's fields). Use: quadfo-mav tune --vehicle config/vehicles/px4_sih.yaml.
# Where SIH's model differs from ours the mapping is said; SIH is an "x" quad, ours a "+" (only the allocation
# differs; the tuned gains see the same roll/pitch authority per N m).

mass_kg: 1.0                                  # SIH_MASS
gravity_m_s2: 9.80665                         # PX4's CONSTANTS_ONE_G
inertia_kg_m2: [0.025, 0.025, 0.030]          # SIH_IXX, SIH_IYY, SIH_IZZ
rotor_inertia_kg_m2: 0.0                      # SIH models no rotor gyroscopic torque
drag_translational_n_s_m: [1.0, 1.0, 1.0]     # SIH_KDV 1.0 N s/m, linear in velocity as in our plant
drag_rotational_n_m_s2: [0.0, 0.0, 0.0]       # not SIH_KDW: SIH's 0.025 N m s/rad is a LINEAR damping; our plant's
                                              #   term (the paper's eq. 9, -k rate², whatever the rate's sign) would
                                              #   push one way only (at 0.025: 1 rad/s² at 1 rad/s). Left out: SIH's
                                              #   damping is ~1/s on these inertias, small beside the attitude loop
thrust_coeff_n_s2: 5.0e-6                     # ours: SIH's thrust is T_MAX x command, no rotor speed; b is chosen
                                              #   so that Omega_max = 1000 rad/s gives SIH_T_MAX = 5 N per rotor
drag_torque_coeff_n_m_s2: 1.0e-7              # SIH_Q_MAX 0.1 N m at Omega_max = 1000 rad/s
arm_length_m: 0.2                             # SIH_L_ROLL = SIH_L_PITCH
thrust_to_weight: 2.0394                      # 4 x 5 N / (1 kg x 9.80665): hover at 0.490 of full thrust
                                              #   (README: PX4's hover thrust 0.491)
rotor_speed_min_rad_s: 0.0                    # SIH: thrust from 0
motor_time_constant_s: 0.05                   # SIH_T_TAU; SIH lags the thrust, ours the rotor speed
