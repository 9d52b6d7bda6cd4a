"""What every field of a scenario file means: the text of the generated scenario reference.

The schema (:mod:`safemotion.scenario`) gives each field's type, default and range; this table
gives what the field means, in which unit, and an example where the shipped scenarios have
none. The documentation's scenario reference is generated from both
(:func:`safemotion_app.docsite.scenario_reference`), and a test fails when a schema field has no
entry here or an entry names no field, so a new field is documented where it is added.

Keys are dotted field paths (``task.nominal_speed``); list items and mapping values are
written without an index (``pois.faces.axis``, ``task.waypoints.position``).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["FIELDS", "FieldDoc", "GROUPS"]


@dataclass(frozen=True)
class FieldDoc:
    """One field's description (Markdown), unit where the schema's range names none, and an
    example value (YAML text) for fields that no shipped scenario sets."""

    text: str
    unit: str = ""
    example: str | None = None


#: The sections of the reference, in order: (field path prefix, title, introduction).
GROUPS: tuple[tuple[str, str, str], ...] = (
    ("", "Top level", "The file's own fields, and the blocks below."),
    (
        "robot",
        "robot",
        "Which robot: exactly one of `name` (a catalogue robot), `urdf` (a URDF file) and "
        "`example_robot_data` (an arm that package ships). `params` is only for `name`; "
        "`package_dirs`, `tcp`, `tool`, `shaft` and `lock_joints` only for `urdf` and "
        "`example_robot_data` (the URDF's file content is part of the scenario's hash, so "
        "editing the URDF makes plans again).",
    ),
    (
        "curves",
        "curves",
        "Mapping of curve name -> curve spec: a curve maps reflected mass [kg] to the safe "
        "speed [m/s] (Concepts: safety curves).",
    ),
    ("pois", "pois", "The points of interest that may touch a person, each with its faces."),
    ("task", "task", "The waypoints, the order that visits them and how to move between them."),
    (
        "trocar",
        "trocar",
        "The entry point in a body wall that a tool shaft must pass through (remote centre of "
        "motion). Default: none.",
    ),
    ("planner", "planner", "Discretisation and solver settings of the offline planner."),
    ("controller", "controller", "Rate and QP solver of the online controllers; RCM gains."),
    (
        "simulation",
        "simulation",
        "The MuJoCo simulation: step, margin, model mismatch, disturbances.",
    ),
)

_VEC = "3 numbers"

#: Every field of the schema, by dotted path.
FIELDS: dict[str, FieldDoc] = {
    # ------------------------------------------------------------------ top level
    "version": FieldDoc("Schema version; only `1`."),
    "name": FieldDoc(
        "Scenario name, `[a-z0-9_]+`, at most 64 characters; names the results folder "
        "(`results/<name>/`)."
    ),
    "description": FieldDoc("Free text.", example='"Pick and place on the Panda"'),
    "seed": FieldDoc(
        "All randomness (multistart guesses, sensor noise) is seeded from it: the same file "
        "gives the same numbers (`Scenario.rng()`).",
        example="0",
    ),
    "robot": FieldDoc("The robot block."),
    "curves": FieldDoc(
        "Safety curves by name: specs of `safemotion.safety.curve_from_spec`, e.g. "
        "`{type: energy_geometry, body: unconstrained_hand_forearm, geometry: edge}`, "
        "`{type: iso_force, region: hand_fingers}`, `{type: energy, E_max_J: 0.375, m_H_kg: 2}`, "
        "`{type: table, masses_kg: [1, 5, 20], speeds_m_s: [2.0, 1.0, 0.8]}`; every type "
        "accepts `scale` [-] and `offset` [m/s]. Every curve must give at least 1e-4 m/s for "
        "every reflected mass in [0.1, 100] kg."
    ),
    "pois": FieldDoc("List of points of interest, names unique."),
    "task": FieldDoc("The task block."),
    "trocar": FieldDoc("The trocar block (trocar scenarios only).", example="null"),
    "planner": FieldDoc("The planner block."),
    "controller": FieldDoc("The controller block."),
    "simulation": FieldDoc("The simulation block."),
    # ------------------------------------------------------------------ robot
    "robot.name": FieldDoc(
        "A catalogue robot (`safemotion robots` lists them: `iiwa14`, `panda`, "
        "`iiwa14_linear_axis`, `ur5_rcm`, `panda_rcm`)."
    ),
    "robot.urdf": FieldDoc(
        "A URDF file, relative to the scenario file (or absolute). What it must be and how it "
        "is read (joint types, one tree, inertias, meshes, limits): `safemotion.robots.urdf`; a "
        "problem names the URDF element and exits 2."
    ),
    "robot.example_robot_data": FieldDoc(
        "An arm of the installed example-robot-data package by its loader's name (`ur3`, "
        "`ur5`, `ur10` and their `_limited` / `_gripper` variants, `kinova`, `panda`, `z1`, "
        "`xarm7`), read like a `urdf` with the package's meshes."
    ),
    "robot.params": FieldDoc(
        "Build parameters of a catalogue robot -> number, passed to `load_robot` (e.g. "
        "`tool_mass` [kg], `tool_length` [m]); an unknown parameter is a problem that lists the "
        "valid ones. Ranges by name ending: `*_mass` [0, 100] kg; `*_length`, `*_radius`, `l7` "
        "at most 10 m; `*_height` [-10, 10] m; `*_range` at most 10; `*_velocity` at most 100, "
        "`*_acceleration` at most 1e4, `*_force` / `*_torque` at most 1e5 (SI). Default: the "
        "catalogue's."
    ),
    "robot.package_dirs": FieldDoc(
        "Folders (relative to the scenario file) in which `package://NAME/...` mesh URIs are "
        "looked up as `DIR/NAME/...`; `example_robot_data` adds its own.",
        example="[my_arm]",
    ),
    "robot.tcp": FieldDoc(
        "The tool centre point, or where a `tool` or `shaft` is mounted: an existing frame "
        "(`{frame: NAME}`) or a new one (`{link, offset, rpy, name}`). Required for `urdf`; for "
        "`example_robot_data` the arm's flange or hand frame (`tool0` on the URs).",
        example="{link: link7, offset: [0, 0, 0.045]}",
    ),
    "robot.tcp.frame": FieldDoc(
        "An existing frame of the URDF (a link or a joint).", example="tool0"
    ),
    "robot.tcp.link": FieldDoc("The link a new TCP frame is attached to.", example="link7"),
    "robot.tcp.offset": FieldDoc(
        "Position of the new frame in the link's frame (default 0).", "m", "[0, 0, 0.045]"
    ),
    "robot.tcp.rpy": FieldDoc(
        "Orientation of the new frame in the link's frame (default 0).", "rad", "[3.14159, 0, 0]"
    ),
    "robot.tcp.name": FieldDoc(
        "Name of the new frame (default `tcp`, or `flange` when a tool or shaft is mounted on it).",
        example="tcp",
    ),
    "robot.tool": FieldDoc(
        "A solid cylinder along the mount's z axis; its tip is the new TCP frame.",
        example="{mass: 0.5, length: 0.1}",
    ),
    "robot.tool.mass": FieldDoc("Mass of the tool.", example="0.5"),
    "robot.tool.length": FieldDoc("From the mount to the tool's tip.", example="0.1"),
    "robot.tool.com": FieldDoc(
        "Centre of mass in the mount frame (default: half-way along the tool).", "m", "[0, 0, 0.05]"
    ),
    "robot.tool.radius": FieldDoc("Radius of the cylinder.", example="0.04"),
    "robot.tool.frame": FieldDoc("Name of the TCP frame at the tool's tip.", example="tcp"),
    "robot.shaft": FieldDoc(
        "`true`, or a mapping of overrides of the trocar robots' shaft and wrist parameters "
        "(`safemotion.robots.SHAFT_AND_WRIST`: `shaft_length`, `shaft_mass`, `l7`, "
        "`wrist_range`, ...): the tool shaft along the mount's z axis (at the tool's tip when "
        "there is a tool) with the 2-DoF wrist of `ur5_rcm`, adding joints `wrist_q7`, "
        "`wrist_q8` and frames `shaft`, `wrist`, `ee` (the TCP).",
        example="true",
    ),
    "robot.lock_joints": FieldDoc(
        "Joints held fixed (fingers): a list of names (each at 0, or the nearest end of its "
        "range) or a mapping name -> position [rad or m]. A `<mimic>` joint must be locked.",
        example="[finger_joint1, finger_joint2]",
    ),
    "robot.q_home": FieldDoc(
        "n joint positions inside the joint limits: **the seed (and posture) of every inverse "
        "kinematics**, so it picks the branch of every waypoint's IK solution (elbow up or "
        "down, a flipped shoulder or wrist). If `check` shows waypoints on different branches, "
        "change `q_home`. Default: the catalogue's home configuration (a URDF robot: 0 in each "
        "joint's range, else the middle of the range; an example-robot-data arm: its reference "
        "posture).",
        "rad (m for prismatic joints)",
        "[0, 0.6, 0, -1.5, 0, 1.04, 0]",
    ),
    "robot.with_armature": FieldDoc(
        "`true`: the reflected mass includes the rotor inertia reflected through the gears; "
        "`false`: link-side inertia (paper 1, footnote 1).",
        example="false",
    ),
    "robot.limits": FieldDoc(
        "Overrides of the joint limits: for each of velocity, acceleration and torque either a "
        "list of n numbers or a factor on the catalogue value, not both. A URDF has no "
        "acceleration limits, so `a_max` is required for `urdf` and `example_robot_data` "
        "(wrist joints of a shaft included); `v_max` / `tau_max` where a joint of the URDF has "
        "none.",
        example="{v_scale: 0.8}",
    ),
    "robot.limits.v_max": FieldDoc(
        "Joint velocity limits, n numbers.", "rad/s or m/s", "[1.7, 1.7, 1.7, 2.2, 2.5, 3.1, 3.1]"
    ),
    "robot.limits.a_max": FieldDoc(
        "Joint acceleration limits, n numbers.", "rad/s² or m/s²", "[8, 8, 10, 10, 12, 12, 15]"
    ),
    "robot.limits.tau_max": FieldDoc(
        "Joint torque limits, n numbers.", "N m or N", "[87, 87, 87, 87, 12, 12, 12]"
    ),
    "robot.limits.v_scale": FieldDoc("Factor on the velocity limits.", "-", "0.8"),
    "robot.limits.a_scale": FieldDoc("Factor on the acceleration limits.", "-", "0.5"),
    "robot.limits.tau_scale": FieldDoc("Factor on the torque limits.", "-", "0.9"),
    # ------------------------------------------------------------------ pois
    "pois.name": FieldDoc("Name of the point."),
    "pois.frame": FieldDoc("A frame of the robot; the point is its origin."),
    "pois.faces": FieldDoc(
        "At least one face; the POI's safe speed is the lowest curve of its exposed faces."
    ),
    "pois.faces.axis": FieldDoc(
        "Outward direction of the face in the POI frame, non-zero, normalised by the loader; "
        "`null` or omitted: a face exposed in every direction.",
        "- (direction)",
    ),
    "pois.faces.curve": FieldDoc("A name from `curves`."),
    "pois.faces.name": FieldDoc("An optional label.", example="sharp_edge"),
    "pois.faces.cone_deg": FieldDoc(
        "Half-angle of the face's exposure cone: the face is exposed when the point moves "
        "within this angle of its axis (90: any positive component along the axis). Why a "
        "cone and why 85°: Concepts, the exposure cone.",
        example="85",
    ),
    # ------------------------------------------------------------------ task
    "task.frame": FieldDoc(
        "The frame that visits the waypoints (default: the robot's TCP).", example="tcp"
    ),
    "task.waypoints": FieldDoc(
        "Mapping of waypoint name -> world pose of `frame`. Names are read as written: `1:` is "
        '`"1"`, `010:` is `"010"`, `yes:` is `"yes"` (also in `sequence`).'
    ),
    "task.waypoints.position": FieldDoc("Position of the frame's origin in the world.", "m"),
    "task.waypoints.rpy": FieldDoc(
        "Roll, pitch, yaw, `R = Rz(yaw) Ry(pitch) Rx(roll)`; exactly one of `rpy`, `rotation`, "
        "`quat_wxyz` per waypoint."
    ),
    "task.waypoints.rotation": FieldDoc(
        "3x3 rotation matrix as 3 rows of 3 numbers: orthonormal within 1e-5, determinant +1, "
        "re-orthonormalised by the loader.",
        "-",
        "[[1, 0, 0], [0, -1, 0], [0, 0, -1]]",
    ),
    "task.waypoints.quat_wxyz": FieldDoc(
        "Quaternion (w, x, y, z), normalised by the loader; zero is a problem.", "-", "[0, 1, 0, 0]"
    ),
    "task.sequence": FieldDoc(
        "At least 2 waypoint names, no two consecutive ones equal or at the same position "
        "(1 µm). Segment i runs from `sequence[i]` to `sequence[i + 1]`."
    ),
    "task.path": FieldDoc(
        "`line`: the frame's origin moves on the straight line between waypoints; `free`: any "
        "joint-space path."
    ),
    "task.orientation": FieldDoc(
        "`hold`: the orientation is prescribed along a segment, interpolated (slerp) from its "
        "start to its end orientation; `free`: prescribed at the waypoints only."
    ),
    "task.nominal_speed": FieldDoc(
        "Cruise speed of the frame's origin along the path. **It drives the nominal path and "
        "the local scheme (the `nominal`, `smu`, `smu+massmin` controllers) and caps each "
        "segment's duration; it does not limit the planners**: toppra and the OCP find their own "
        "speed, bounded by the joint limits and the safety curves."
    ),
    "task.nominal_acceleration": FieldDoc(
        "Acceleration to and from the cruise speed of the nominal time law (the local scheme, "
        "the nominal path and the planners' start)."
    ),
    "task.rest_at_waypoints": FieldDoc(
        "`true`: the robot stops at every waypoint; `false`: it may pass through intermediate "
        "waypoints without stopping."
    ),
    "task.arrival_tolerance": FieldDoc(
        "Distance within which the task frame must come to a segment's end waypoint for the "
        "segment to count as completed, by the controllers and the checker. A run that does "
        "not complete every segment is not finished and has no cycle time.",
        example="0.001",
    ),
    "task.arrival_rotation_tolerance": FieldDoc(
        "Angle within which the task frame's orientation must come to the waypoint's for the "
        "checker to count the waypoint as reached: a waypoint is reached in position and "
        "orientation. The checker's setting, not the planner's (it does not change a plan).",
        example="0.05",
    ),
    "task.dwell": FieldDoc(
        "Pause at each waypoint; > 0 needs `rest_at_waypoints: true`. The nominal cycle (time "
        "law over every segment plus the dwells) is at most 600 s.",
        example="0.2",
    ),
    "task.periodic": FieldDoc(
        "`true`: when the sequence returns to its first waypoint, the task is a cycle, and a "
        "plan returns to its first configuration and velocity, so it can run again and again; "
        "`false`: a one-shot motion, the last configuration is free. No effect on a sequence "
        "that does not close.",
        example="true",
    ),
    "task.payload_kg": FieldDoc(
        "The heaviest load the task frame carries (ISO/TS 15066's effective payload m_L beyond "
        "the tool). The planner, the controllers and the checker of a Plan use the robot "
        "carrying it (a point mass at the task frame): every reflected mass grows with it, so "
        "what is safe for it is safe for any lighter load. The QP controller stops safely when "
        "its disturbance observer reads more than `payload_kg` + 1.5 kg.",
        example="2.0",
    ),
    # ------------------------------------------------------------------ trocar
    "trocar.position": FieldDoc("Trocar point in the world.", "m"),
    "trocar.shaft_frame": FieldDoc(
        "A frame of the robot; the shaft line is `p(s) = origin + s * axis` in that frame."
    ),
    "trocar.shaft_axis": FieldDoc(
        "Direction of the shaft line in the shaft frame, non-zero, normalised (default "
        "`[0, 0, 1]`).",
        "- (direction)",
    ),
    "trocar.lateral_stiffness": FieldDoc(
        "Stiffness of the compliant body wall against lateral shaft motion in simulation."
    ),
    "trocar.insertion_depth": FieldDoc(
        "`{min, max}`, `min < max`: the range of the line coordinate s at which the trocar may "
        "sit on the shaft line. With `shaft_frame` at the shaft's distal end and `shaft_axis` "
        "pointing back along the shaft, s is the insertion depth b of paper 2."
    ),
    "trocar.insertion_depth.min": FieldDoc("Lowest line coordinate."),
    "trocar.insertion_depth.max": FieldDoc("Highest line coordinate."),
    "trocar.lateral_damping": FieldDoc(
        "Damping of the body wall against lateral shaft motion in simulation.", example="5"
    ),
    # ------------------------------------------------------------------ planner
    "planner.nodes_per_segment": FieldDoc("N, the OCP's intervals per segment."),
    "planner.solver": FieldDoc(
        "`ipopt`; `fatrop`: the same NLP in stage order (`planner.stage_nlp`, slower on these "
        "problems; needs `interval_ratio: 1`).",
        example="ipopt",
    ),
    "planner.max_iter": FieldDoc("IPOPT's iteration limit per start.", example="3000"),
    "planner.multistart": FieldDoc(
        "Starts of the OCP on scenarios without detour blocks: the nominal branch, then the "
        "reflected-mass minima, one start per core.",
        example="2",
    ),
    "planner.between_nodes": FieldDoc(
        "`check`: the safety constraint holds at the nodes and check points, the plan is "
        "checked on the dense grid and violations are reported; `refine`: where the dense "
        "check fails, the problem is solved again with twice the nodes, warm-started, at most "
        "twice (the rounds are in the Plan's solver stats).",
        example="check",
    ),
    "planner.interval_ratio": FieldDoc(
        "Free interval lengths: each interval of segment i lasts between `T_i / (r N)` and "
        "`r T_i / N`, summing to `T_i`, so that the switches of a time-optimal profile fall on "
        "nodes; 1: the uniform grid `T_i / N` (needed by `solver: fatrop`)."
    ),
    "planner.tube_radius": FieldDoc(
        "Lateral distance of the task frame from the segment's line allowed at the nodes "
        "(`path: line`).",
        example="0.001",
    ),
    "planner.orientation_tolerance": FieldDoc(
        "Deviation from the held orientation allowed between waypoints (`orientation: hold`; "
        "waypoints themselves are met exactly).",
        example="0.005",
    ),
    "planner.safety_margin": FieldDoc(
        "The planner enforces `|v| <= (1 - safety_margin) v_safe` at its nodes and check "
        "points, so that the plan passes the dense check.",
        "-",
        "0.02",
    ),
    "planner.torque_margin": FieldDoc(
        "Likewise `|tau| <= (1 - torque_margin) tau_max`.", "-", "0.02"
    ),
    "planner.regularisation": FieldDoc(
        "Weight of the mean squared normalised joint acceleration added to the total time in "
        "the cost.",
        example="0.001",
    ),
    "planner.control_margin": FieldDoc(
        "Fraction of the velocity and acceleration limits and of the safe speed that a plan "
        "leaves to the tracking controller (a time-optimal plan rides its limits; the "
        "controller needs headroom for friction, rotor inertia and payload). Plans are still "
        "checked against the full limits; every Plan records its margin.",
        "-",
        "0.05",
    ),
    "planner.start_time_limit_s": FieldDoc("Wall-time limit of one OCP start.", example="600"),
    "planner.start_patience": FieldDoc(
        "Once a start has converged after k iterations and t seconds, every other start ends "
        "at `start_patience` × k iterations or × t seconds (at least 100 iterations and 60 s), "
        "so that one diverging start cannot hold the plan.",
        example="4",
    ),
    "planner.block_starts": FieldDoc(
        "When the robot rests at the waypoints and the sequence has detours a -> b -> a (pick "
        "and place), each detour is solved first as a two-segment problem (in parallel, from "
        "toppra's start) and the cycle runs two starts: toppra's and one made of those "
        "solutions joined by the lines. `multistart` applies to scenarios without detours.",
        example="true",
    ),
    # ------------------------------------------------------------------ controller
    "controller.rate_hz": FieldDoc(
        "Control rate; every controller runs once per simulation step, so it must equal "
        "`1 / simulation.dt`.",
        example="1000",
    ),
    "controller.qp_solver": FieldDoc("QP solver of the whole-body controller.", example="daqp"),
    "controller.rcm": FieldDoc(
        "Gains of the RCM controllers of `safemotion rcm` (`qpctrl.rcm.control`).",
        example="{rcm_gain: 100}",
    ),
    "controller.rcm.ee_gain": FieldDoc("End-effector position/orientation loop.", example="20"),
    "controller.rcm.rcm_gain": FieldDoc("Lateral trocar-error loop.", example="100"),
    "controller.rcm.joint_bandwidth": FieldDoc("Computed-torque joint servo.", example="60"),
    "controller.rcm.wrist_balance_gain": FieldDoc(
        "Pull of the wrist self-motion toward q7 = q8.", example="2"
    ),
    "controller.rcm.posture_gain": FieldDoc(
        "Null-space pull of a redundant arm toward `robot.q_home`.", example="1"
    ),
    "controller.rcm.length_scale": FieldDoc(
        "Weighs rotations against translations in the pseudo-inverse of the RCM Jacobian.",
        example="0.05",
    ),
    "controller.rcm.impedance_stiffness": FieldDoc(
        "Impedance control K_c (eq. 50).", example="300"
    ),
    "controller.rcm.impedance_damping": FieldDoc("Impedance control D_c.", example="40"),
    "controller.rcm.impedance_mass": FieldDoc("Impedance control M_c.", example="1"),
    "controller.rcm.hybrid_force": FieldDoc(
        "Hybrid force/motion control: force set point.", example="2"
    ),
    "controller.rcm.force_gain": FieldDoc("Hybrid control: force loop gain.", example="0.03"),
    "controller.rcm.force_integral_gain": FieldDoc(
        "Hybrid control: integral gain of the force loop.", example="0.3"
    ),
    "controller.rcm.force_axis": FieldDoc(
        "World direction of force control (default: the tissue normal).",
        "- (direction)",
        "[0, 0, 1]",
    ),
    # ------------------------------------------------------------------ simulation
    "simulation.dt": FieldDoc("Simulation step.", example="0.001"),
    "simulation.duration_margin": FieldDoc("Time simulated after the plan ends.", example="1.0"),
    "simulation.friction": FieldDoc(
        "Joint friction in the simulated robot (unknown to every controller's model)."
    ),
    "simulation.armature": FieldDoc(
        "The robot's rotor inertia in the simulated robot (the QP controller models it, the "
        "local scheme does not; a URDF robot has none)."
    ),
    "simulation.hard_stops": FieldDoc(
        "The simulated joints stop at their position limits (MuJoCo's joint limits, like a "
        "real arm's hard stops); a run that reaches one records a `hard stop` event and the "
        "checker counts its samples at or past the limit.",
        example="true",
    ),
    "simulation.joint_noise_std": FieldDoc(
        "Standard deviation of the measured joint positions.", example="1e-4"
    ),
    "simulation.payload_kg": FieldDoc(
        "The mass the simulated robot actually carries at the task frame, unknown to the "
        "planner and the controllers (they know `task.payload_kg`); a Log is judged on this "
        "robot.",
        example="0.5",
    ),
    "simulation.force_pulse": FieldDoc(
        "An external force on a frame for a while.",
        example="{t: 1.0, duration: 0.1, force: [0, 0, -50]}",
    ),
    "simulation.force_pulse.t": FieldDoc("Start time.", example="1.0"),
    "simulation.force_pulse.duration": FieldDoc("How long it acts.", example="0.1"),
    "simulation.force_pulse.force": FieldDoc("The force, world frame.", "N", "[0, 0, -50]"),
    "simulation.force_pulse.frame": FieldDoc(
        "Where it acts, at the frame's origin (default: the task frame).", example="tcp"
    ),
    "simulation.tissue": FieldDoc(
        "A compliant frictionless tissue half-space below the plane through `point` with "
        "outward `normal`, pushing on the origin of `frame` with "
        "`max(0, stiffness * depth - damping * depth rate)` along the normal."
    ),
    "simulation.tissue.point": FieldDoc("A point of the tissue surface.", "m"),
    "simulation.tissue.normal": FieldDoc(
        "Outward normal of the surface (default `[0, 0, 1]`).", "- (direction)", "[0, 0, 1]"
    ),
    "simulation.tissue.stiffness": FieldDoc("Tissue stiffness.", example="500"),
    "simulation.tissue.damping": FieldDoc("Tissue damping.", example="5"),
    "simulation.tissue.frame": FieldDoc(
        "The frame the tissue pushes on (default: the task frame).", example="ee"
    ),
}
