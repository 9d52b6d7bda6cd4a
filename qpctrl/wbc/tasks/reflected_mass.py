"""Task 3: reflected-mass minimisation of each POI in its direction of motion."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from qpctrl.wbc.step import Cost, Ops, PoiData, StepData
from qpctrl.wbc.tasks.base import Task
from safemotion.model import RobotModel
from safemotion.reflected_mass import ReflectedMass

if TYPE_CHECKING:
    from qpctrl.wbc.controller import QPTrackingController


def _gradient_function(robot: RobotModel, frame: str) -> ca.Function:
    """∇_q m_u [(n,)] of ``frame`` (no armature) from q [(n,)], u [(3,)], y = M⁻¹ Jvᵀ u
    [(n,)] and m_u [kg], on the robot's CasADi twin.

    With A = 1/m_u = fᵀ M⁻¹ f and f = Jvᵀ u, the product rule at this step's y gives
    ∂A/∂q = 2 uᵀ (∂Jv/∂q) y − yᵀ (∂M/∂q) y, the gradient of the scalar
    φ(q) = 2 uᵀ Jv(q) y − yᵀ M(q) y with u and y held; M(q) y is the twin's recursive
    Newton-Euler at rest without gravity, so ∇φ is one reverse sweep through it and the
    frame Jacobian; ∇m_u = −m_u² ∇φ."""
    twin, n = robot.casadi, robot.n
    SX = ca.SX
    q, u, y, m_u = SX.sym("q", n), SX.sym("u", 3), SX.sym("y", n), SX.sym("m_u")
    Jv = twin.frame_jacobian_expr(q, frame)[:3, :]
    My = twin.rnea_expr(q, ca.DM.zeros(n), y, gravity=False)
    phi = 2.0 * ca.dot(u, Jv @ y) - ca.dot(y, My)
    grad = (-m_u * m_u) * ca.gradient(phi, q)
    fid = robot.frame_id(frame)
    return ca.Function(
        f"wbc_mass_gradient_f{fid}", [q, u, y, m_u], [grad], ["q", "u", "y", "m_u"], ["grad"]
    )


class _GradientKernels:
    """:func:`_gradient_function` of each frame as compiled C (``qpctrl.wbc.compiled``, one
    library), on input and output buffers bound once; a call copies q, u and y into them."""

    def __init__(self, robot: RobotModel, fids: list[int]) -> None:
        from qpctrl.wbc.compiled import CFunction, compile_functions

        n = robot.n
        self._q, self._u, self._y, self._m = np.zeros(n), np.zeros(3), np.zeros(n), np.zeros(1)
        self._out = np.zeros(n)
        fids = list(dict.fromkeys(fids))
        functions = [_gradient_function(robot, robot.model.frames[f].name) for f in fids]
        self._fns: dict[int, CFunction] = {}
        if not functions:
            return
        lib = compile_functions(functions)
        for fid, f in zip(fids, functions, strict=True):
            fn = CFunction(lib, f)
            for name, a in (("q", self._q), ("u", self._u), ("y", self._y), ("m_u", self._m)):
                fn.bind_in(name, a)
            fn.bind_out("grad", self._out)
            self._fns[fid] = fn

    @property
    def frames(self) -> tuple[int, ...]:
        return tuple(self._fns)

    def __call__(
        self, fid: int, q: np.ndarray, u: np.ndarray, y: np.ndarray, m_u: float
    ) -> np.ndarray:
        """∇_q m_u [(n,)] of frame ``fid`` (one of :attr:`frames`)."""
        self._q[...] = q
        self._u[...] = u
        self._y[...] = y
        self._m[0] = m_u
        self._fns[fid]()
        return self._out.copy()


class ReflectedMassTask(Task):
    """q̈ = −k ∇_q m_u for every active POI (paper 1, eq. 7-8 in acceleration form): H gets
    w I per active POI (written for both backends), g gets w k ∇m_u (:meth:`host_cost`, after
    the build: compiled C on the robot's CasADi twin from the build's y and m_u; with armature
    the kernel's pinocchio derivatives). It pulls against the joint task only in the null
    space of the pose task.

    The gradient is recomputed every ``period`` builds and held in between (the safe-speed
    rows use this step's m_u at every step).

    Args:
        weight: w [-].
        k: gradient gain [rad/s² per kg/rad].
        period: builds between two gradient evaluations.
        rm: the reflected mass of the controller's model.
        fast: the analytic gradient from this step's y and m_u (no armature; compiled C on
            the CasADi twin); else the kernel's.
        frames: the POI frames (indices) whose gradient is compiled when the task is built
            (another frame's is compiled when first asked for).
    """

    name = "reflected_mass"

    def __init__(
        self,
        weight: float,
        k: float,
        period: int,
        rm: ReflectedMass,
        fast: bool,
        frames: tuple[int, ...] = (),
    ):
        super().__init__(weight)
        self.k, self.period, self.rm, self.fast = k, period, rm, fast
        self._kernels = _GradientKernels(rm.robot, list(frames)) if fast else None
        self.reset()

    @classmethod
    def from_controller(cls, ctrl: QPTrackingController) -> list[Task]:
        g = ctrl.gains
        if g.w_mass <= 0:
            return []
        frames = tuple(ctrl.robot.frame_id(p.frame) for p in ctrl.pois)
        return [cls(g.w_mass, g.k_mass, g.mass_gradient_period, ctrl.rm, ctrl.fast_mass, frames)]

    def _params(self) -> dict[str, Any]:
        return {"k": self.k, "period": self.period, "fast": self.fast}

    def reset(self) -> None:
        self._cache: dict[int, np.ndarray] = {}  # frame id -> held ∇m_u
        # frame id -> (the held ∇m_u, w k ∇m_u): the scaled gradient made once per held one
        self._scaled: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._builds = 0

    def memory(self) -> Any:
        return dict(self._cache), self._builds

    def restore(self, memory: Any) -> None:
        cache, self._builds = memory
        self._cache = dict(cache)  # the held arrays themselves: their scaled copies stay valid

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
                grad = self.gradient(q, poi.fid, poi.u, poi.y, poi.m_u)
                held = self._scaled.get(poi.fid)
                if held is None or held[0] is not grad:  # a new gradient: scale it once
                    held = self._scaled[poi.fid] = (grad, scale * grad)
                g += held[1]
            else:
                g += scale * self.rm.mass_and_gradient_unchecked(q, poi.fid, poi.u)[1]
        self._builds += 1

    def gradient(
        self, q: np.ndarray, fid: int, u: np.ndarray, y: np.ndarray, m_u: float
    ) -> np.ndarray:
        """∇_q m_u (n,) [kg/rad or kg/m] of frame ``fid`` in unit direction u (3,), without
        armature, from this step's y = M⁻¹ Jvᵀ u (n,) and m_u [kg]: compiled C on the
        robot's CasADi twin (:func:`_gradient_function`); held for ``period`` builds."""
        cached = self._cache.get(fid)
        if cached is not None and self._builds % self.period:
            return cached
        kernels = self._kernels
        assert kernels is not None  # fast
        if fid not in kernels.frames:  # a frame the task was not built for
            kernels = self._kernels = _GradientKernels(self.rm.robot, [*kernels.frames, fid])
        grad = kernels(fid, q, u, y, m_u)
        self._cache[fid] = grad
        return grad
