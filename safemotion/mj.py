"""Small MuJoCo helpers that hide API differences between MuJoCo 3 and 4.

MuJoCo 4 changed ``mj_fullM(m, dst, d.qM)`` to ``mj_fullM(m, d, dst)``; callers use
:func:`full_mass_matrix` and never touch either form.
"""

from __future__ import annotations

import mujoco
import numpy as np


def full_mass_matrix(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    """Dense joint-space inertia (nv, nv) of the last ``mj_forward``/``mj_crb`` call."""
    M = np.zeros((m.nv, m.nv))
    if hasattr(d, "qM"):  # MuJoCo 3
        mujoco.mj_fullM(m, M, d.qM)
    else:  # MuJoCo 4
        mujoco.mj_fullM(m, d, M)
    return M


def dof_indices(m: mujoco.MjModel, joint_names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """qpos and dof addresses of ``joint_names`` (joint order by name, never by index)."""
    qadr = np.array([m.joint(j).qposadr[0] for j in joint_names], dtype=int)
    dadr = np.array([m.joint(j).dofadr[0] for j in joint_names], dtype=int)
    return qadr, dadr
