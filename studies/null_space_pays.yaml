# Where the null space pays: the pick pose of paper 1's pick and place moved
# over the table, for the iiwa14. Per position: the cycle time of the OCP (which chooses the
# postures, null space included) against toppra (the nominal path, null space held), and the
# reflected mass over the self-motion at the pick pose, in the direction the arm arrives
# (down): its minimum and maximum within the joint limits, its value at the nominal (IK)
# posture, and what the curve gives for it, v_safe(m_min) / v_safe(m_nominal).
#   safemotion sweep studies/null_space_pays.yaml        -> results/null_space_pays/
# With one core per worker (the default: as many workers as cores) each point's OCP runs its
# starts one after another; with --workers C/2 on C cores it forks them (planner.multistart).
name: null_space_pays
description: >-
  Pick position (waypoint 2, and waypoint 1 above it) on a 5 x 5 grid over the table at two
  pick heights, iiwa14 with the upper-arm/torso edge curve: T_ocp / T_toppra, the reflected-mass
  range over the self-motion at the pick pose and the safe-speed gain v_safe(m_min) /
  v_safe(m_nominal).
base: ../scenarios/pick_place_iiwa.yaml
axes:
  - name: pick_x
    path: [task.waypoints.1.position.0, task.waypoints.2.position.0]
    linspace: {start: 0.40, stop: 0.70, num: 5}
  - name: pick_y
    path: [task.waypoints.1.position.1, task.waypoints.2.position.1]
    linspace: {start: -0.45, stop: -0.05, num: 5}
  - name: pick_z
    path: task.waypoints.2.position.2
    values: [0.15, 0.30]
methods: [toppra, ocp, selfmotion]
plot:
  - cycle_time_s[ocp] / cycle_time_s[toppra]
  - v_safe_gain
  - m_min_kg
  - m_nominal_kg
