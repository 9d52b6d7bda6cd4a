# Bring your own robot, the example-robot-data way: the UR10 that package ships, with a
# gripper-like tool, on the pick-and-place of docs/examples/urdf_arm.yaml (no builder in the
# package: safemotion/robots/urdf.py reads the URDF, checks it and builds the three backends).
#
#   safemotion check docs/examples/ur10_pick.yaml
#   safemotion compare docs/examples/ur10_pick.yaml --out /tmp/ur10_pick
#
# The UR10 has 6 joints: no null space, so smu+massmin does not apply (compare says so).

name: ur10_pick
description: >-
  The example-robot-data UR10 carries a 0.5 kg gripper-like tool; its tip goes down 15 cm to
  a pick pose and back up, gripper pointing down, at a nominal 0.5 m/s; the sharp face of the
  gripper may hit an unconstrained upper arm or torso (energy-limited edge contact).

robot:
  example_robot_data: ur10
  tool: {mass: 0.5, length: 0.1}
  limits:
    a_max: [8, 8, 10, 10, 10, 10]  # rad/s^2 (a URDF has none)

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
