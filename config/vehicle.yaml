# The quadrotor of Elyaalaoui et al. 2023, Table 1 (SPEC §2), plus what a real plant needs.
# Table 1 lost its exponent signs in extraction; they are restored on physical grounds (SPEC §2).

mass_kg: 2.0                                  # m, Table 1
gravity_m_s2: 9.8                             # g, Table 1
inertia_kg_m2: [0.016, 0.016, 0.032]          # Ixx, Iyy, Izz, Table 1
rotor_inertia_kg_m2: 2.8385e-5                # Jr, Table 1
drag_translational_n_s_m: [0.01, 0.01, 0.01]  # kdx, kdy, kdz, Table 1
drag_rotational_n_m_s2: [0.012, 0.012, 0.012] # kax, kay, kaz, Table 1
thrust_coeff_n_s2: 2.9842e-5                  # b, Table 1 (printed "2.9842 x 10 3"; e-5 gives a 405 rad/s hover)
drag_torque_coeff_n_m_s2: 3.2320e-7           # c_d, Table 1 (printed "x 10 2"; e-7 gives c_d/b = 1.08 cm, typical)

# Not in the paper (SPEC §2 defaults):
arm_length_m: 0.25                            # l: not in Table 1; default of the same parameter family
thrust_to_weight: 2.0                         # max thrust / weight; gives rotor speed max ~573 rad/s
rotor_speed_min_rad_s: 0.0                    # rad/s; ESC idle speed (0: rotors may stop)
motor_time_constant_s: 0.02                   # first-order rotor speed lag
