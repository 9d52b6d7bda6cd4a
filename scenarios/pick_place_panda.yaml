# Pick and place on a Franka Panda: the task of scenarios/pick_place_iiwa.yaml (paper 1,
# sec. IV, Fig. 4-5) on the panda of the catalogue. Fields: see safemotion/scenario.py.
name: pick_place_panda
description: >-
  Paper 1, sec. IV on the Panda: four positions in the y0/z0 plane visited 1-2-1-3-4-3-1,
  gripper pointing down, straight lines at a nominal 0.5 m/s; the sharp fingertip edge may
  hit an unconstrained upper arm or torso (energy-limited edge contact).
seed: 0

robot:
  name: panda
  # IK seed and posture pull: the catalogue's home (elbow up, hand pointing down).
  q_home: [0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398]
  with_armature: false             # link-side reflected mass (paper 1, footnote 1)

# The same curve as pick_place_iiwa.yaml: energy-limited EDGE contact on an
# unconstrained upper arm / torso (Kirschner et al. 2024, E_max = 0.2 J, m_H = 40 kg), used as
# published (no scale, no offset). It binds at a few tenths of a m/s for the Panda's few kg at
# the tcp and scales about 1/sqrt(m_u). The Panda's m_u varies much less over its
# self-motion than the iiwa's: expect small gains from the minimisation.
curves:
  edge_upper_arm:
    type: energy_geometry
    body: unconstrained_upper_arm_torso
    geometry: edge

pois:
  - name: gripper_tip
    frame: panda_hand_tcp
    faces:
      # sharp fingertips along +z of the tcp frame (the hand axis): exposed moving down
      - {axis: [0, 0, 1], curve: edge_upper_arm, name: fingertip_edge}

task:
  frame: panda_hand_tcp
  waypoints:
    # rpy [pi, 0, 0]: the hand's z axis down, as at the catalogue's home.
    # Placement (checked with `safemotion massmap ... --direction 0,0,-1`, as the issue asks:
    # the nominal posture must not already be a minimum for the downward segments): at
    # x0 = 0.6 m the elbow-up posture that IK gives at the low poses (z = 0.15 m) is the
    # largest reachable m_u in -z0 (4.7 kg) and the reachable self-motion goes down to 4.0 kg
    # (at a joint limit); at x0 = 0.45-0.5 m it was already within 1 % of a local minimum.
    # The Panda's m_u varies only about 15 % over the reachable self-motion (the iiwa's 25 %).
    1: {position: [0.6, -0.2, 0.45], rpy: [3.14159265358979, 0, 0]}   # above pick
    2: {position: [0.6, -0.2, 0.15], rpy: [3.14159265358979, 0, 0]}   # pick, 0.3 m below 1
    3: {position: [0.6, 0.2, 0.45], rpy: [3.14159265358979, 0, 0]}    # above place
    4: {position: [0.6, 0.2, 0.15], rpy: [3.14159265358979, 0, 0]}    # place, 0.3 m below 3
  sequence: [1, 2, 1, 3, 4, 3, 1]
  nominal_speed: 0.5               # m/s (paper 1)
  nominal_acceleration: 2.0        # m/s^2

# Simulated robot: joint friction and rotor inertia that the controller's model does not know
# (qpctrl/sim.py), like the paper's real robot.
simulation:
  friction: true
  armature: true
