# Paper 1's Fig. 5 in the set-up where its finding can show: the pick and place of
# scenarios/pick_place_iiwa.yaml (robot, tool, curve, waypoints, sequence: unchanged), with the
# nominal speed chosen by a rule stated in advance instead of a shifted curve.
#
# Paper 1 (sec. IV) shifted its curve "such that the effect of the SMU becomes visible" without
# saying by how much. Here the published curve is kept and the nominal speed is set between the
# safe speed at the nominal posture's reflected mass and the safe speed at the reachable
# minimum of the pick pose's self-motion, by the rule
#
#     nominal_speed = 0.97 * v_safe(m_min)   (rounded down to 0.1 mm/s)
#
# measured with (both low poses 2 and 4 give the same numbers):
#   safemotion massmap scenarios/pick_place_iiwa.yaml --waypoint 2 --direction 0,0,-1
#     nominal posture: m_u =  6.834 kg, v_safe = 0.2618 m/s (POI gripper_tip, along u)
#     reachable min: m_u =  5.517 kg, v_safe = 0.2872 m/s (POI gripper_tip, along u)
# so nominal_speed = 0.97 * 0.2872 = 0.2785 m/s: above the safe speed at the nominal posture
# (the nominal controller is unsafe near the low poses, the SMU must slow down there) and below
# the one at the minimum (mass minimisation can keep the nominal speed). Nothing else is tuned.
# The effect is bounded by the robot and the curve: sqrt(6.834 / 5.517) = 1.11 at most in speed.

name: paper1_fig5_iiwa
description: >-
  Paper 1, Fig. 5 set-up: pick_place_iiwa with nominal speed 0.97 v_safe(m_min) of the pick
  pose (0.2785 m/s), so that the nominal controller is unsafe on the downward moves, the SMU
  slows down and SMU + mass minimisation can keep the nominal speed.
seed: 0

robot:
  name: iiwa14
  params: {tool_mass: 0.9, tool_length: 0.15}
  q_home: [0.0, 0.7, 0.0, -1.5, 0.0, 0.94, 0.0]
  with_armature: false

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
    1: {position: [0.55, -0.25, 0.45], rpy: [3.14159265358979, 0, 3.14159265358979]}
    2: {position: [0.55, -0.25, 0.15], rpy: [3.14159265358979, 0, 3.14159265358979]}
    3: {position: [0.55, 0.25, 0.45], rpy: [3.14159265358979, 0, 3.14159265358979]}
    4: {position: [0.55, 0.25, 0.15], rpy: [3.14159265358979, 0, 3.14159265358979]}
  sequence: [1, 2, 1, 3, 4, 3, 1]
  path: line
  orientation: hold
  nominal_speed: 0.2785            # m/s: the rule above
  nominal_acceleration: 2.0
  rest_at_waypoints: true
  dwell: 0.0

simulation:
  friction: true
  armature: true
