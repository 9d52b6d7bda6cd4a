# Bring your own robot: a pick-and-place task on an arm described by a URDF file, with no
# builder in the package (the robot is read, checked and built by safemotion/robots/urdf.py;
# every field is documented in the scenario reference, "robot").
#
#   safemotion check docs/examples/urdf_arm.yaml
#   safemotion compare docs/examples/urdf_arm.yaml --out /tmp/urdf_arm
#
# The arm is tests/data/arm7.urdf, a hand-written 7-joint arm with primitive geometry (an SRS
# layout, 1.3 m to the flange stretched out). Units: SI and radians, world z up.

name: urdf_arm
description: >-
  A 7-joint arm read from a URDF file carries a 0.5 kg gripper-like tool; its tip goes down
  15 cm to a pick pose and back up, gripper pointing down, at a nominal 0.5 m/s; the sharp face
  of the gripper may hit an unconstrained upper arm or torso (energy-limited edge contact).

robot:
  urdf: ../../tests/data/arm7.urdf   # relative to this file
  # package_dirs: [meshes]           # folders holding the packages of package:// mesh URIs
  # The TCP without a tool is an existing frame (a link or joint of the URDF), or a new frame:
  #   tcp: {link: link7, offset: [0, 0, 0.045], rpy: [0, 0, 0], name: flange2}
  tcp: {frame: flange}
  # A tool mounted on the TCP frame: a cylinder along its z axis; the frame "tcp" at its tip
  # is then the TCP (com: centre of mass in the mount frame, default half-way).
  tool: {mass: 0.5, length: 0.1, com: [0, 0, 0.05], radius: 0.04}
  # shaft: true                      # or the tool shaft + 2-DoF wrist of ur5_rcm (frames shaft,
  #                                  # wrist, ee; joints wrist_q7, wrist_q8) for a trocar task
  # lock_joints: [finger_joint]      # joints held fixed (a list, or name: position)
  # Tool down, elbow up: IK lands on this branch of the self-motion.
  q_home: [0.0, 0.6, 0.0, -1.5, 0.0, 1.04, 0.0]
  # Position, velocity and effort limits come from the URDF; a URDF has no acceleration
  # limits, so a_max (one per joint) is required. v_max / tau_max lists or v_scale /
  # tau_scale factors override the URDF's.
  limits:
    a_max: [8, 8, 10, 10, 12, 12, 15]  # rad/s^2

# Instead of a URDF file, any arm that example-robot-data ships, by its loader's name
# (ur3, ur5, ur10, kinova, panda, z1, xarm7, ...), meshes found in the package; e.g. a UR10
# with the tool shaft and wrist of the trocar robots:
# robot:
#   example_robot_data: ur10
#   shaft: true
#   limits: {a_max: [8, 8, 10, 10, 10, 10, 20, 20]}   # 6 arm joints + 2 wrist joints

curves:
  edge_upper_arm:
    type: energy_geometry
    body: unconstrained_upper_arm_torso
    geometry: edge

pois:
  - name: gripper_tip
    frame: tcp
    faces:
      - {axis: [0, 0, 1], curve: edge_upper_arm, name: fingertip_edge}   # the tool's z axis

task:
  frame: tcp
  waypoints:
    above: {position: [0.55, 0.0, 0.40], rpy: [3.14159265358979, 0, 3.14159265358979]}
    pick: {position: [0.55, 0.0, 0.25], rpy: [3.14159265358979, 0, 3.14159265358979]}
  sequence: [above, pick, above]
  path: line
  orientation: hold
  nominal_speed: 0.5
  nominal_acceleration: 2.0

planner:
  nodes_per_segment: 12
  multistart: 1
