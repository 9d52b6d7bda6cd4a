# Pick and place on a KUKA LBR iiwa 14: the experiment of the first paper, sec. IV
# (Mansfeld et al., "Improving the performance of biomechanically safe velocity control for
# redundant robots through reflected mass minimization", Fig. 4-5).
#
# This file is the annotated example of the scenario reference (the documentation site's
# Scenario fields page, generated from the schema). Units: SI and radians, world z up.
# Validate it (reads only, writes nothing):
#   python -c "from safemotion.scenario import load_scenario as l; l('scenarios/pick_place_iiwa.yaml')"

name: pick_place_iiwa              # [a-z0-9_]+; names the results folder results/pick_place_iiwa/
description: >-
  Paper 1, sec. IV: the end effector visits four positions in the y0/z0 plane in the order
  1-2-1-3-4-3-1, gripper pointing down, on straight lines at a nominal 0.5 m/s; the sharp
  face of the gripper may hit an unconstrained upper arm or torso (energy-limited edge
  contact).
seed: 0                            # every random number (multistart guesses, noise) comes from it

# The robot: a catalogue name plus build parameters. The iiwa14 carries a gripper-like tool
# (a cylinder of tool_mass on the flange); its tip is the frame "tcp", tool_length beyond the
# flange along the flange's z axis.
robot:
  name: iiwa14
  params: {tool_mass: 0.9, tool_length: 0.15}   # kg, m (the catalogue defaults, spelled out)
  # q_home: IK seed and posture pull (rad). Here a tool-down, elbow-up posture, so that the
  # waypoints' IK lands on the natural branch of the self-motion (an SRS arm has several
  # disjoint ones per pose; the catalogue home [0, pi/4, 0, -pi/2, 0, 0, 0] points the tool
  # forward and the IK would land on the flipped shoulder branch q1+pi, -q2, q3+pi).
  q_home: [0.0, 0.7, 0.0, -1.5, 0.0, 0.94, 0.0]
  with_armature: false             # link-side reflected mass (paper 1, footnote 1)
  # limits: {v_scale: 1.0}         # optional overrides: v_max / a_max / tau_max lists of 7
  #                                # numbers, or one factor v_scale / a_scale / tau_scale in (0, 1]

# Safety curves by name: maximum safe impact speed [m/s] as a function of the robot's
# reflected mass [kg] at the point of interest, in the direction of motion.
#
# The choice (measured with `safemotion curves` and `safemotion massmap`):
# the energy-limited EDGE-contact curve for an unconstrained upper arm / torso of Kirschner
# et al. (2024): E_max = 0.2 J, m_H = 40 kg, v_safe = sqrt(2 E_max (1/m_H + 1/m_u)). For the
# iiwa's link-side reflected mass at the tcp along -z (about 5.5 kg at the elbow-left/right
# minima, up to about 6.8 kg with the elbow up at the low poses) it allows 0.29 m/s down to
# 0.26 m/s and scales about 1/sqrt(m_u): it binds on the downward segments at the nominal
# 0.5 m/s and depends strongly on the reflected mass, which is what the null-space
# minimisation exploits. Used as published: no scale, no offset (the paper shifted its curve
# instead). Rejected: the ISO/TS 15066 hand/finger force limit (1.67 m/s at 1 kg, 1.34 m/s at
# 20 kg: never binds here) and the hand/forearm edge curve (E_max = 0.375 J, m_H = 2 kg), which
# saturates at these masses (0.72 m/s at 5 kg, 0.61 m/s for heavy robots) and hardly depends on
# the mass.
curves:
  edge_upper_arm:
    type: energy_geometry
    body: unconstrained_upper_arm_torso
    geometry: edge

# Points of interest: robot points that may hit a person. A face is "exposed" when the point
# moves inside its exposure cone: within cone_deg (default 85) of the face's axis, given in the
# POI frame; only exposed faces limit the speed. A motion outside the cone approaches with less
# than cos(85 deg) = 8.7 % of its speed along the axis (docs: "The exposure cone").
pois:
  - name: gripper_tip
    frame: tcp                     # a frame of the robot; the point is its origin
    faces:
      # The gripper's fingertips form a sharp edge along +z of the tcp frame (the tool axis).
      # With the gripper pointing down, the face is exposed on the downward moves 1->2 and
      # 3->4; on the upward and horizontal moves (90 deg or more from the axis) it is not (a
      # blunt face could be added with axis: null, exposed in every direction).
      - {axis: [0, 0, 1], curve: edge_upper_arm, name: fingertip_edge}

# The task: waypoints of the tcp frame in the world, and the order in which they are visited.
task:
  frame: tcp                       # default: the robot's TCP frame
  waypoints:
    # position [m] (world); orientation: rpy [rad] with R = Rz(yaw) Ry(pitch) Rx(roll).
    # rpy [pi, 0, pi] points the tool's z axis down with q7 near 0 for the elbow-up posture.
    # Alternatives: rotation (3 rows of 3 numbers) or quat_wxyz (4 numbers); one per waypoint.
    # Placement (checked with `safemotion massmap ... --direction 0,0,-1`): at the low poses
    # 2 and 4 (tcp z = 0.15 m) the elbow-up posture that IK gives is a local MAXIMUM of m_u in
    # -z0 (6.8 kg) and elbow left/right are minima (5.5 kg), as in the paper's Fig. 2; at the
    # high poses 1 and 3 (z = 0.45 m) elbow up is already near the minimum (5.5 kg). So the
    # nominal posture is not a minimum for the critical downward segments 1->2 and 3->4.
    1: {position: [0.55, -0.25, 0.45], rpy: [3.14159265358979, 0, 3.14159265358979]}  # above pick
    2: {position: [0.55, -0.25, 0.15], rpy: [3.14159265358979, 0, 3.14159265358979]}  # pick
    3: {position: [0.55, 0.25, 0.45], rpy: [3.14159265358979, 0, 3.14159265358979]}   # above place
    4: {position: [0.55, 0.25, 0.15], rpy: [3.14159265358979, 0, 3.14159265358979]}   # place
  sequence: [1, 2, 1, 3, 4, 3, 1]  # integer names are read as "1", "2", ...
  path: line                       # straight Cartesian lines between waypoints (free: any path)
  orientation: hold                # orientation prescribed along each segment (constant here)
  nominal_speed: 0.5               # m/s, cruise speed of the tcp along the path (paper 1)
  nominal_acceleration: 2.0        # m/s^2, to and from the cruise speed
  rest_at_waypoints: true          # stop at every waypoint (pick, place)
  dwell: 0.0                       # s, pause at each waypoint

# No trocar in this task. For a surgical scenario (robot ur5_rcm or panda_rcm):
# trocar:
#   position: [0.5, 0.0, 0.3]      # m, world
#   shaft_frame: wrist             # the shaft line is this frame's origin + s * shaft_axis
#   shaft_axis: [0, 0, -1]         # from the shaft's distal end back along the shaft: s = depth
#   lateral_stiffness: 500.0       # N/m, compliant body wall in simulation
#   insertion_depth: {min: 0.02, max: 0.25}   # m, range of s at the trocar

# Offline planner (optimal control): all optional, these are the defaults.
planner:
  nodes_per_segment: 20            # collocation nodes per segment of the sequence
  solver: ipopt
  max_iter: 3000                   # solver iterations per attempt
  multistart: 2                    # starts: nominal, global min-mass branch (one per core; with
                                   # detours a->b->a: nominal and blocks, planner.solve.BLOCK_STARTS)
  between_nodes: check             # check the plan on the 1 ms grid and report violations

# Online QP controller: all optional, these are the defaults.
controller:
  rate_hz: 1000                    # Hz
  qp_solver: daqp                  # daqp | proxqp | quadprog

# MuJoCo simulation: all optional. The local-scheme runs simulate what the controller's model
# does not know, like the paper's real robot: joint friction (Coulomb 1 % and viscous 0.5 % of
# the torque limit per rad/s, qpctrl/sim.py) and the rotor inertia (armature).
simulation:
  dt: 0.001                        # s, simulation step
  duration_margin: 1.0             # s simulated after the plan ends
  friction: true                   # joint friction (the controller's model has none)
  armature: true                   # rotor inertia in the simulated robot only
  joint_noise_std: 0.0             # rad, noise on the measured joint positions
  payload_kg: 0.0                  # kg at the tcp that the planner does not know about
  force_pulse: null                # or {t: 2.0, duration: 0.1, force: [0, 0, -20]} (s, s, N)
