# Land detector (quadfo_mav/land_detector.py), the equivalent of PX4's MulticopterLandDetector for our shells:
# `quadfo-mav sim` (rotors to idle, controller reset and frozen once landed) and the offboard client (the
# scenario stops there; the flight sequence lands and disarms the vehicle). A --config file's `land_detector:`
# section overrides any key. Heights are above the ground, i.e. above where the scenario started.
#
# Landed = all of the following held continuously for `hold_s`:
#   the reference is at or below the ground (the scenario asks to be on the ground, and is not climbing),
#   the vehicle is low, still vertically and horizontally, and does not ask for more thrust than its weight.

ref_max_height_m: 0.01        # m; reference z (above ground) at or below this counts as "asked to be on the
                              #   ground" (ours: the paper's last waypoint is z = 0 exactly; 1 cm of slack)
ref_max_climb_m_s: 0.0        # m/s; reference vertical velocity at or below this (a takeoff ramp is not a landing)
max_height_m: 0.05            # m; vehicle z above ground at or below this ("close to ground"; ours: a few
                              #   position-estimate sigmas of a real vehicle; PX4 uses its distance sensor or
                              #   the land-mode descent instead)
max_climb_rate_m_s: 0.25      # m/s; |vertical speed| below this (PX4 LNDMC_Z_VEL_MAX, 0.25 in v1.10-1.13)
max_horizontal_speed_m_s: 1.5 # m/s; horizontal speed below this (PX4 LNDMC_XY_VEL_MAX default 1.5)
max_thrust_weight_ratio: 1.1  # commanded thrust / (m g) at or below this: not trying to lift off. Ours: the
                              #   resting vehicles of the paper scenario ask 0.6-1.03 m g (the disturbance
                              #   dz = -0.3 m/s² holds them down); a climb would ask well above 1.1.
hold_s: 1.0                   # s; all conditions held this long -> landed (PX4 LNDMC_TRIG_TIME default 1.0 s)
