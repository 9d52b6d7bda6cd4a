# Pick and place on a KUKA LBR iiwa 14: the experiment of the first paper, sec. IV
# (Mansfeld et al., "Improving the performance of biomechanically safe velocity control for
# redundant robots through reflected mass minimization", Fig. 4-5).
#
# This file is the annotated example of the README's scenario reference; every field is
# documented in safemotion/scenario.py. Units: SI and radians, world z up.
# Validate it (reads only, writes nothing):
#   python -c "from safemotion.scenario import load_scenario as l; l('scenarios/pick_place_iiwa.yaml')"

name: pick_place_iiwa              # [a-z0-9_]+; names the results folder results/pick_place_iiwa/
description: >-
  Paper 1, sec. IV: the end effector visits four positions in the y0/z0 plane in the order
  1-2-1-3-4-3-1, gripper pointing down, on straight lines at a nominal 0.5 m/s; the sharp
  face of the gripper may hit an unconstrained hand or forearm.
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
# Why an energy-limited edge-contact curve and not the ISO/TS 15066 force values: the ISO
# hand/finger force limit (280 N, k = 75 N/mm, m_H = 0.6 kg) allows 1.67 m/s at 1 kg and
# still 1.34 m/s at 20 kg: it never binds at the speeds of this task. The edge impactor
# energy of Kirschner et al. (2024) on an unconstrained hand/forearm (E_max = 0.375 J,
# m_H = 2 kg) allows 1.06 m/s at 1 kg, 0.87 m/s at 2 kg, 0.72 m/s at 5 kg and tends to
# 0.61 m/s for heavy robots. At the waypoints the tcp's link-side reflected mass along -z is
# about 5.6 kg, where the curve allows 0.72 m/s: a few tenths of a m/s above the nominal
# 0.5 m/s, so the limit binds for a faster (time-optimal) plan, and it depends strongly on the
# reflected mass, which is what reflected-mass minimisation exploits. The curve is used as
# published: no arbitrary scale or offset.
curves:
  edge_hand:
    type: energy_geometry
    body: unconstrained_hand_forearm
    geometry: edge

# Points of interest: robot points that may hit a person. A face is "exposed" when the point
# moves with a positive component along the face's axis (given in the POI frame); only exposed
# faces limit the speed.
pois:
  - name: gripper_tip
    frame: tcp                     # a frame of the robot; the point is its origin
    faces:
      # The gripper's fingertips form a sharp edge along +z of the tcp frame (the tool axis).
      # With the gripper pointing down, the face is exposed on the downward moves 1->2 and
      # 3->4; on the upward and horizontal moves it is not (a blunt face could be added with
      # axis: null, exposed in every direction).
      - {axis: [0, 0, 1], curve: edge_hand, name: fingertip_edge}

# The task: waypoints of the tcp frame in the world, and the order in which they are visited.
task:
  frame: tcp                       # default: the robot's TCP frame
  waypoints:
    # position [m] (world); orientation: rpy [rad] with R = Rz(yaw) Ry(pitch) Rx(roll). A
    # rotation about x by pi points the tool's z axis down. Alternatives: rotation (3 rows of
    # 3 numbers) or quat_wxyz (4 numbers); exactly one per waypoint.
    1: {position: [0.55, -0.25, 0.45], rpy: [3.14159265358979, 0, 0]}   # above the pick place
    2: {position: [0.55, -0.25, 0.15], rpy: [3.14159265358979, 0, 0]}   # pick, 0.3 m below 1
    3: {position: [0.55, 0.25, 0.45], rpy: [3.14159265358979, 0, 0]}    # above the place place
    4: {position: [0.55, 0.25, 0.15], rpy: [3.14159265358979, 0, 0]}    # place, 0.3 m below 3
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
  multistart: 3                    # attempts from different (seeded) initial guesses
  between_nodes: check             # check the plan on the 1 ms grid and report violations

# Online QP controller: all optional, these are the defaults.
controller:
  rate_hz: 1000                    # Hz
  qp_solver: daqp                  # daqp | proxqp | quadprog

# MuJoCo simulation: all optional, these are the defaults.
simulation:
  dt: 0.001                        # s, simulation step
  duration_margin: 1.0             # s simulated after the plan ends
  friction: false                  # joint friction
  joint_noise_std: 0.0             # rad, noise on the measured joint positions
  payload_kg: 0.0                  # kg at the tcp that the planner does not know about
  force_pulse: null                # or {t: 2.0, duration: 0.1, force: [0, 0, -20]} (s, s, N)
