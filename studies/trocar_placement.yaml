# Trocar placement: paper 2's trocar task on the UR5 with shaft and wrist,
# moved as a whole (trocar, every waypoint and the tissue surface shifted together) over a
# 5 x 5 grid in the vertical plane of the task (x forward, z up; the task lies in the plane
# y = y_trocar, which the shift keeps). Per placement: feasible or not (the IK through the
# trocar, the planners), the cycle time, the largest lateral RCM error and the smallest
# distance of any joint from its position limits.
#   safemotion sweep studies/trocar_placement.yaml       -> results/trocar_placement/
name: trocar_placement
description: >-
  rcm_ur5's trocar task shifted by (dx, dz) in [-0.1, 0.1] m (trocar, waypoints and tissue
  together): feasibility, cycle time (toppra, OCP), RCM error and joint-limit margin per
  placement.
base: ../scenarios/rcm_ur5.yaml
axes:
  - name: trocar_dx
    path: [trocar.position.0, "task.waypoints.*.position.0", simulation.tissue.point.0]
    linspace: {start: -0.10, stop: 0.10, num: 5}
    relative: true
  - name: trocar_dz
    path: [trocar.position.2, "task.waypoints.*.position.2", simulation.tissue.point.2]
    linspace: {start: -0.10, stop: 0.10, num: 5}
    relative: true
methods: [toppra, ocp]
metrics:
  - rcm_max_lateral_error_m
  - joint_limit_margin.min
  - joint_limit_margin.joint
  - max_waypoint_position_error_m
  - planner_status
  - iterations
plot:
  - cycle_time_s
  - rcm_max_lateral_error_m
  - joint_limit_margin.min
