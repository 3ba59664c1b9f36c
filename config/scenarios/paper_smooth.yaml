# The paper scenario (paper.yaml) with minimum-jerk transitions instead of steps (SPEC §7: "a real vehicle
# cannot follow steps"). Not in the paper. Everything not listed here comes from `base`.
base: paper
name: paper_smooth
description: "Table 3 waypoints joined by minimum-jerk transitions; eq. 50 disturbances"
reference:
  transition: min_jerk              # position (and yaw) follow 10s^3 - 15s^4 + 6s^5, s = (t - t_k)/transition_s,
                                    # with exact velocity and acceleration; the first one starts from `start`
  transition_s: 2.0                 # s; a 0.3 m move then peaks at 0.28 m/s and 0.43 m/s² (0.6 m: twice that)
