"""MuJoCo model (MJCF text) written from the pinocchio description of a RobotModel.

Each pinocchio joint becomes a MuJoCo body placed by the joint placement, carrying the link
inertia exactly as pinocchio holds it (``inertiafromgeom="false"``) and one hinge or slide
joint of the same name; each pinocchio frame becomes a site of the same name. Geoms are for
looking only (no contact, no mass). Actuators are torque motors, one per joint, limited to the
torque limits. Simulation realism (friction, damping, armature, hard stops at the joint limits)
is opt-in, so the default model is dynamically identical to the other two backends.
"""

from __future__ import annotations

from typing import TYPE_CHECKING
from xml.sax.saxutils import quoteattr

import numpy as np
import pinocchio as pin

if TYPE_CHECKING:
    from safemotion.model import RobotModel


def _fmt(values: np.ndarray | list[float]) -> str:
    return " ".join(f"{float(x):.17g}" for x in np.ravel(values))


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    q = pin.Quaternion(np.asarray(R))
    q.normalize()
    return np.array([q.w, q.x, q.y, q.z])


def to_mjcf(
    robot: RobotModel,
    timestep: float = 1e-3,
    armature: bool = False,
    damping: np.ndarray | None = None,
    frictionloss: np.ndarray | None = None,
    extra_worldbody: str = "",
    joint_limits: bool = False,
) -> str:
    """MJCF text of ``robot``.

    Args:
        robot: the robot.
        timestep: simulation step [s] (1 kHz default).
        armature: add ``robot.armature`` as MuJoCo joint armature (rotor inertia).
        damping: viscous joint friction (n,) [N m s/rad or N s/m]; none by default.
        frictionloss: Coulomb joint friction (n,) [N m or N]; none by default.
        extra_worldbody: MJCF elements appended to the worldbody (e.g. a trocar, tissue).
        joint_limits: hard stops at the position limits (MuJoCo's joint-limit constraint,
            ``limited="true"``); off by default (then the model is the other backends').
    """
    from safemotion.model import joint_axis

    model = robot.model
    n = robot.n
    limited = "true" if joint_limits else "false"
    # a stiff stop: MuJoCo's default limit (solref 0.02 s) let a joint arriving at 10 rad/s
    # sink 0.1 rad into it; the time constant 2 dt is the stiffest MuJoCo integrates stably
    stop = (
        f' solreflimit="{2 * timestep:.17g} 1" solimplimit="0.95 0.99 0.001"'
        if joint_limits
        else ""
    )
    damping = np.zeros(n) if damping is None else np.asarray(damping, float)
    frictionloss = np.zeros(n) if frictionloss is None else np.asarray(frictionloss, float)
    children: list[list[int]] = [[] for _ in range(model.njoints)]
    for i in range(1, model.njoints):
        children[int(model.parents[i])].append(i)
    sites: list[list[str]] = [[] for _ in range(model.njoints)]
    for f in model.frames:
        if f.name == "universe" or f.type == pin.FrameType.JOINT:
            continue
        R, t = np.asarray(f.placement.rotation), np.asarray(f.placement.translation)
        sites[int(f.parentJoint)].append(
            f'<site name={quoteattr(str(f.name))} pos="{_fmt(t)}" quat="{_fmt(_quat_wxyz(R))}"'
            ' size="0.005" group="3"/>'
        )

    def body(i: int, depth: int) -> list[str]:
        pad = "  " * depth
        X = model.jointPlacements[i]
        name = str(model.names[i])
        k = i - 1
        axis, kind = joint_axis(model, i)
        inertia = model.inertias[i]
        I = np.asarray(inertia.inertia)
        jtype = "hinge" if kind == "revolute" else "slide"
        lines = [
            f'{pad}<body name={quoteattr(name)} pos="{_fmt(X.translation)}" '
            f'quat="{_fmt(_quat_wxyz(X.rotation))}">',
            f'{pad}  <inertial pos="{_fmt(inertia.lever)}" mass="{inertia.mass:.17g}" '
            f'fullinertia="{_fmt([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]])}"/>',
            f'{pad}  <joint name={quoteattr(name)} type="{jtype}" axis="{_fmt(axis)}"'
            f' range="{robot.limits.q_min[k]:.17g} {robot.limits.q_max[k]:.17g}"'
            f' limited="{limited}"{stop}'
            f' armature="{robot.armature[k] if armature else 0.0:.17g}"'
            f' damping="{damping[k]:.17g}" frictionloss="{frictionloss[k]:.17g}"/>',
        ]
        for ch in children[i]:
            tc = np.asarray(model.jointPlacements[ch].translation)
            if np.linalg.norm(tc) > 1e-6:
                lines.append(
                    f'{pad}  <geom type="capsule" fromto="0 0 0 {_fmt(tc)}" size="0.04"'
                    ' contype="0" conaffinity="0" mass="0" rgba="0.8 0.8 0.85 1"/>'
                )
        lines += [f"{pad}  {s}" for s in sites[i]]
        for ch in children[i]:
            lines += body(ch, depth + 1)
        lines.append(f"{pad}</body>")
        return lines

    world = ["    " + s for s in sites[0]]
    for ch in children[0]:
        world += body(ch, 2)
    motors = [
        f"    <motor name={quoteattr(robot.joint_names[k])} joint={quoteattr(robot.joint_names[k])}"
        f' gear="1" ctrllimited="true" ctrlrange="{-robot.limits.tau_max[k]:.17g} '
        f'{robot.limits.tau_max[k]:.17g}"/>'
        for k in range(n)
    ]
    return "\n".join(
        [
            f"<mujoco model={quoteattr(robot.name)}>",
            '  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>',
            f'  <option timestep="{timestep:.17g}" gravity="0 0 -9.81" integrator="implicitfast">',
            '    <flag contact="disable"/>',
            "  </option>",
            "  <worldbody>",
            '    <light pos="0 0 3" dir="0 0 -1"/>',
            '    <geom name="floor" type="plane" size="2 2 0.01" contype="0" conaffinity="0"'
            ' rgba="0.9 0.9 0.9 1"/>',
            *world,
            extra_worldbody,
            "  </worldbody>",
            "  <actuator>",
            *motors,
            "  </actuator>",
            "</mujoco>",
        ]
    )
