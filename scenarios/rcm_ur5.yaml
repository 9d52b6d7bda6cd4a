# Trocar task of the second paper (From et al., RCM kinematics) on the UR5 + shaft + 2-DoF wrist.
# The tool enters through the trocar (entry), moves to a 3 cm circle in the vertical plane
# through the trocar (so the insertion depth changes along the circle), closes the circle,
# reorients the wrist by 0.5 rad about its axes, presses 8 mm into a compliant tissue
# surface, comes back and retracts to the entry depth.
#   safemotion rcm scenarios/rcm_ur5.yaml --controller position|impedance|hybrid

name: rcm_ur5
description: >-
  Paper 2: entry through a trocar, a 3 cm circle at changing insertion depth, a wrist
  reorientation, a press into compliant tissue, retraction; body wall 500 N/m.
seed: 0

robot:
  name: ur5_rcm
  q_home: [0, -1.5708, 1.5708, -1.5708, -1.5708, 0, 0, 0]   # IK seed and posture (shaft pointing down)

curves:
  hand_force: {type: iso_force, region: hand_fingers}
  edge_hand: {type: energy_geometry, body: unconstrained_hand_forearm, geometry: edge}

pois:
  - name: tool_tip
    frame: ee
    faces:
      - {axis: null, curve: edge_hand, name: jaws}

task:
  frame: ee
  waypoints:
    # End-effector poses. Rotation rows: x_e = world -y (the wrist axes), z_e down. The
    # parallel-axis wrist of the paper reaches only poses with x_e . (p_e - p_t) = 0, so
    # every position lies in the plane y = y_trocar and every reorientation is about x_e.
    entry: {position: [0.49, 0.11, 0.2], rotation: [[0, -1, 0], [-1, 0, 0], [0, 0, -1]]}
    c0: {position: [0.505, 0.11, 0.13], rotation: [[0, -1, 0], [-1, 0, 0], [0, 0, -1]]}
    c1: {position: [0.50299, 0.11, 0.1375], rotation: [[0, -1, 0], [-1, 0, 0], [0, 0, -1]]}
    c2: {position: [0.4975, 0.11, 0.14299], rotation: [[0, -1, 0], [-1, 0, 0], [0, 0, -1]]}
    c3: {position: [0.49, 0.11, 0.145], rotation: [[0, -1, 0], [-1, 0, 0], [0, 0, -1]]}
    c4: {position: [0.4825, 0.11, 0.14299], rotation: [[0, -1, 0], [-1, 0, 0], [0, 0, -1]]}
    c5: {position: [0.47701, 0.11, 0.1375], rotation: [[0, -1, 0], [-1, 0, 0], [0, 0, -1]]}
    c6: {position: [0.475, 0.11, 0.13], rotation: [[0, -1, 0], [-1, 0, 0], [0, 0, -1]]}
    c7: {position: [0.47701, 0.11, 0.1225], rotation: [[0, -1, 0], [-1, 0, 0], [0, 0, -1]]}
    c8: {position: [0.4825, 0.11, 0.11701], rotation: [[0, -1, 0], [-1, 0, 0], [0, 0, -1]]}
    c9: {position: [0.49, 0.11, 0.115], rotation: [[0, -1, 0], [-1, 0, 0], [0, 0, -1]]}
    c10: {position: [0.4975, 0.11, 0.11701], rotation: [[0, -1, 0], [-1, 0, 0], [0, 0, -1]]}
    c11: {position: [0.50299, 0.11, 0.1225], rotation: [[0, -1, 0], [-1, 0, 0], [0, 0, -1]]}
    reorient: {position: [0.505, 0.11, 0.12], rotation: [[0, -0.877583, 0.479426], [-1, 0, 0], [0, -0.479426, -0.877583]]}
    press: {position: [0.505, 0.11, 0.095], rotation: [[0, -0.877583, 0.479426], [-1, 0, 0], [0, -0.479426, -0.877583]]}
  sequence: [entry, c0, c1, c2, c3, c4, c5, c6, c7, c8, c9, c10, c11, c0, reorient, press, reorient, entry]
  path: line
  orientation: hold
  nominal_speed: 0.02            # m/s, a careful surgical speed
  nominal_acceleration: 0.2      # m/s^2
  rest_at_waypoints: true
  dwell: 0.4                     # s at each waypoint (quasi-static contact at the press)

trocar:
  position: [0.49, 0.11, 0.25]
  shaft_frame: wrist             # distal end of the shaft
  shaft_axis: [0, 0, -1]         # back along the shaft: s = insertion depth b
  lateral_stiffness: 500.0       # N/m, body wall
  lateral_damping: 5.0           # N s/m
  insertion_depth: {min: 0.02, max: 0.25}

controller:
  rcm:
    ee_gain: 20.0
    rcm_gain: 100.0
    joint_bandwidth: 60.0
    impedance_stiffness: 300.0   # K_c, N/m
    impedance_damping: 40.0      # D_c, N s/m
    impedance_mass: 1.0          # M_c, kg
    hybrid_force: 2.0            # N along the tissue normal
    force_gain: 0.03             # m/(N s)
    force_integral_gain: 0.3     # m/(N s^2)

simulation:
  dt: 0.001
  duration_margin: 0.5
  tissue:                        # compliant tissue below the circle (press segment)
    point: [0.49, 0.11, 0.103]
    normal: [0, 0, 1]
    stiffness: 500.0             # N/m
    damping: 5.0                 # N s/m

# OCP sizing for the trocar. nodes_per_segment 8: the joint path between nodes must
# stay within 5 um of the trocar; a chord of the trocar-consistent path leaves it by 0.43 mm
# (N = 4), 0.12 mm (8), 0.06 mm (12) on the 7-8 cm entry/retraction lines, so N = 4 leaves
# IPOPT a large repair; 8 keeps the NLP at ~140 nodes. max_iter 3000: the guess moves at the
# nominal 0.02 m/s (moving time 18.7 s), the optimum is ~4-5 s away from it and IPOPT was still
# descending at 1000 iterations (4.8 s, near-feasible) with the waypoint-node LICQ fix. The
# guesses are trocar-consistent (planner.guesses.trocar_cycle). multistart 1: the tool tip
# reflects 0.04-0.1 kg and toppra reaches only half its safe speed: no low-mass branch pays.
# interval_ratio 1: the uniform grid. The free interval lengths (the default) buy nothing
# here (the curve does not bind; the OCP is at its no-safety bound, 1.000), and on
# rcm_panda IPOPT ran into the 600 s start limit with them (on the uniform grid it converges).
planner: {max_iter: 3000, nodes_per_segment: 8, multistart: 1, interval_ratio: 1}
