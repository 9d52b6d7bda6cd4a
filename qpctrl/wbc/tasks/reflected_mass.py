"""Task 3: reflected-mass minimisation of each POI in its direction of motion."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
import pinocchio as pin

from qpctrl.wbc.step import CASADI, Cost, Ops, PoiData, StepData
from qpctrl.wbc.tasks.base import Task
from safemotion.model import LWA
from safemotion.reflected_mass import ReflectedMass

if TYPE_CHECKING:
    from qpctrl.wbc.controller import QPTrackingController


def _gradient_function(n: int) -> ca.Function:
    """∇_q m_u (n,) from the terms of :meth:`ReflectedMassTask.gradient`: u (3,), the frame's
    velocity derivative ∂v/∂q (6, n), its Jacobian J (6, n), y = M⁻¹ Jvᵀ u (n,), m_u and
    ∂(M y)/∂q (n, n)."""
    SX = ca.SX
    u, dv, J, y = SX.sym("u", 3), SX.sym("dv", 6, n), SX.sym("J", 6, n), SX.sym("y", n)
    m_u, dtau = SX.sym("m_u"), SX.sym("dtau", n, n)
    # uᵀ ∂(Jv y)/∂q plus the frame origin's own motion, (u × ω)ᵀ Jv, ω = Jω y (kernel)
    dA = 2.0 * (dv[:3, :].T @ u + J[:3, :].T @ CASADI.cross(u, J[3:, :] @ y)) - dtau.T @ y
    names = ["u", "dv", "J", "y", "m_u", "dtau"]
    return ca.Function(
        f"wbc_mass_gradient_{n}", [u, dv, J, y, m_u, dtau], [dA * (-m_u * m_u)], names, ["grad"]
    )


class _GradientKernel:
    """:func:`_gradient_function` as compiled C (``qpctrl.wbc.compiled``): six small products
    that numpy's matmul would dispatch one by one. An argument is bound anew only when it is
    another array than the last call's (checked for dtype, size and column-major memory)."""

    def __init__(self, n: int) -> None:
        from qpctrl.wbc.compiled import CFunction, compile_functions

        f = _gradient_function(n)
        self.fn = CFunction(compile_functions([f]), f)
        self._m = np.zeros(1)
        self._out = np.zeros(n)
        self.fn.bind_in("m_u", self._m)
        self.fn.bind_out("grad", self._out)
        self._bound: dict[str, np.ndarray] = {}

    def __call__(self, **arrays: Any) -> np.ndarray:
        m_u = arrays.pop("m_u")
        for name, a in arrays.items():
            a = np.asfortranarray(a)  # the same array when it is column-major already
            if self._bound.get(name) is not a:
                self.fn.bind_in(name, a)
                self._bound[name] = a
        self._m[0] = m_u
        self.fn()
        return self._out.copy()


class ReflectedMassTask(Task):
    """q̈ = −k ∇_q m_u for every active POI (paper 1, eq. 7-8 in acceleration form): H gets
    w I per active POI (written for both backends), g gets w k ∇m_u (numpy, :meth:`host_cost`:
    pinocchio derivatives). It pulls against the joint task only in the null space of the
    pose task.

    The gradient is recomputed every ``period`` builds and held in between (the safe-speed
    rows use this step's m_u at every step).

    Args:
        weight: w [-].
        k: gradient gain [rad/s² per kg/rad].
        period: builds between two gradient evaluations.
        rm: the reflected mass of the controller's model.
        fast: the analytic gradient from this step's M (no armature); else the kernel's.
    """

    name = "reflected_mass"

    def __init__(self, weight: float, k: float, period: int, rm: ReflectedMass, fast: bool):
        super().__init__(weight)
        self.k, self.period, self.rm, self.fast = k, period, rm, fast
        self._zero = np.zeros(rm.model.nv)
        self._kernel = _GradientKernel(rm.model.nv) if fast else None
        self.reset()

    @classmethod
    def from_controller(cls, ctrl: QPTrackingController) -> list[Task]:
        g = ctrl.gains
        if g.w_mass <= 0:
            return []
        return [cls(g.w_mass, g.k_mass, g.mass_gradient_period, ctrl.rm, ctrl.fast_mass)]

    def _params(self) -> dict[str, Any]:
        return {"k": self.k, "period": self.period, "fast": self.fast}

    def reset(self) -> None:
        self._cache: dict[int, np.ndarray] = {}  # frame id -> held ∇m_u
        self._builds = 0

    def memory(self) -> Any:
        return dict(self._cache), self._builds

    def restore(self, memory: Any) -> None:
        cache, self._builds = memory
        self._cache = dict(cache)

    def cost(self, d: StepData, ops: Ops) -> Cost:
        n = d.qd.shape[0]
        H: Any = 0.0
        for poi in d.pois:
            H = H + ops.if_else(poi.active, self.weight, 0.0)
        return Cost(H=H * ops.eye(n))

    def host_cost(self, q: np.ndarray, pois: list[PoiData], g: np.ndarray) -> None:
        scale = self.weight * self.k
        for poi in pois:
            if not poi.active:
                continue
            if self.fast:
                grad = self.gradient(q, poi.fid, poi.u, poi.frame.J, poi.y, poi.m_u)
            else:
                grad = self.rm.mass_and_gradient_unchecked(q, poi.fid, poi.u)[1]
            g += scale * grad
        self._builds += 1

    def gradient(
        self, q: np.ndarray, fid: int, u: np.ndarray, J: np.ndarray, y: np.ndarray, m_u: float
    ) -> np.ndarray:
        """∇_q m_u (n,) [kg/rad or kg/m] of frame ``fid`` in unit direction u (3,), without
        armature: the analytic gradient of safemotion.reflected_mass from this step's frame
        Jacobian J (6, n), y = M⁻¹ Jvᵀ u (n,) and m_u [kg], with one RNEA-derivative pass
        (yᵀ ∂M/∂q y) and one kinematic-derivative pass (uᵀ ∂Jv/∂q y) on the zero-gravity
        model; held for ``period`` builds."""
        cached = self._cache.get(fid)
        if cached is not None and self._builds % self.period:
            return cached
        rm_model, rm_data, zero = self.rm.model, self.rm.data, self._zero
        dtau_dq = pin.computeRNEADerivatives(rm_model, rm_data, q, zero, y)[0]
        pin.computeForwardKinematicsDerivatives(rm_model, rm_data, q, y, zero)
        dv_dq = pin.getFrameVelocityDerivatives(rm_model, rm_data, fid, LWA)[0]
        assert self._kernel is not None  # fast
        # the products in compiled C (_gradient_function)
        grad = self._kernel(u=u, dv=dv_dq, J=J, y=y, m_u=m_u, dtau=dtau_dq)
        self._cache[fid] = grad
        return grad
