# Paper 1, sec. V (Fig. 6): an iiwa14 on a linear axis along world y (8 DOF, two redundant
# DOF for the 6-D task); the end effector moves 1.5 m along y0 with constant orientation and
# constant x0, z0. Fields: see safemotion/scenario.py.
name: linear_axis_iiwa
description: >-
  Paper 1, sec. V: iiwa14 on a linear axis, the tool (pointing down) moves 1.5 m along y0;
  the reflected mass in y0 is minimised over the 2-D self-motion (q_x, q3).
seed: 0

robot:
  name: iiwa14_linear_axis
  # axis at 0, arm elbow up with the tool down (similar to the paper's Fig. 2a red posture)
  q_home: [0.0, 0.0, 0.7, 0.0, -1.5, 0.0, 0.95, 0.0]
  with_armature: false

# Same curve as the pick-and-place scenarios. Moving along y0 the downward fingertip edge is
# not exposed (the SMU does not bind); the scenario is about the mass in y0 (Fig. 6).
curves:
  edge_upper_arm:
    type: energy_geometry
    body: unconstrained_upper_arm_torso
    geometry: edge

pois:
  - name: gripper_tip
    frame: tcp
    faces:
      - {axis: [0, 0, 1], curve: edge_upper_arm, name: fingertip_edge}

task:
  frame: tcp
  waypoints:
    A: {position: [0.55, -0.75, 0.3], rpy: [3.14159265358979, 0, 3.14159265358979]}
    B: {position: [0.55, 0.75, 0.3], rpy: [3.14159265358979, 0, 3.14159265358979]}
  sequence: [A, B]
  nominal_speed: 0.3               # m/s
  nominal_acceleration: 1.0        # m/s^2

# Simulated robot: joint friction and rotor inertia that the controller's model does not know
# (qpctrl/sim.py), like the paper's real robot.
simulation:
  friction: true
  armature: true
