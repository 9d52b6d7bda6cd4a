"""The constraint-group interface of the OCP: point outputs, rows of ``g`` and their bounds.

A :class:`ConstraintGroup` contributes to the NLP of :class:`planner.ocp.TaskOcp` in two ways:

* *point outputs*: named SX expressions of one evaluation point's symbols (:class:`Point`),
  evaluated at every node (:meth:`ConstraintGroup.node_outputs`) or at every check point
  between the nodes (:meth:`ConstraintGroup.mid_outputs`). All groups' outputs are stacked
  into the two point functions ``f_node`` and ``f_mid``, mapped over the points, and
  differentiated by compiled per-point code (:mod:`planner.compiled`). Two groups may
  declare the same output name (the waypoint, tube and orientation groups share the task
  frame's pose error): it is one output, and the expressions must be the same object (build
  shared quantities once, as a cached :class:`Point` property);
* *rows* (:meth:`ConstraintGroup.rows`): blocks of ``g`` with their bounds and the label
  reported when they are violated (``OcpResult.violations``). A block either selects rows
  and points of a point output by the output's *name* (:meth:`Rows.at_nodes`,
  :meth:`Rows.at_checks`), or is an MX expression of the decision variables
  (:meth:`Rows.of`, e.g. the dynamics), differentiated as SX.

``g`` is the concatenation of the groups' rows in registration order
(:data:`planner.groups.DEFAULT_GROUPS`, then ``OcpOptions.extra_groups``); point outputs are
ordered by ``(point_rank, registration order)``.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import casadi as ca
import numpy as np

if TYPE_CHECKING:
    from planner.ocp import OcpOptions
    from safemotion.model import RobotModel
    from safemotion.path import Line
    from safemotion.scenario import Scenario

__all__ = ["ConstraintGroup", "GroupContext", "Nlp", "Point", "Rows"]

REF_ROWS = 25
"""Rows of a node's line reference: start p0 (3), basis e1, e2 (3 + 3), direction d (3),
vec(R_start) (9), rotation axis a (3, start frame) and rate κ [rad/m] (1)."""


def orientation_error(R: Any, R_ref: Any) -> Any:
    """Sine-vector ½ vee(R_refᵀ R − Rᵀ R_ref) (3,) [-] (≈ rotation vector for small errors)."""
    E = R_ref.T @ R
    return 0.5 * ca.vertcat(E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1])


@dataclasses.dataclass(frozen=True)
class GroupContext:
    """What a constraint group may read: the task, the options and the grid's sizes, nothing
    of the transcription that places the points (that comes as :class:`Nlp`).

    Attributes:
        sc: The scenario (task, POIs and their curves, trocar, robot).
        robot: The robot (its limits, as planned, and its CasADi twin ``robot.casadi``).
        opt: The OCP's options (:class:`planner.ocp.OcpOptions`).
        n: Joints.
        lines: The task frame's line of every segment.
        exposure: Per segment and POI, the kind of every face (:func:`planner.ocp.exposure_table`).
        use_safety: Safety rows are part of the OCP (``opt.safety`` and some POI).

    Where the points lie (how many nodes, which of them a segment has) is the transcription's
    and comes with its :class:`Nlp`.
    """

    sc: Scenario
    robot: RobotModel
    opt: OcpOptions
    n: int
    lines: tuple[Line, ...]
    exposure: list[list[list[str]]]
    use_safety: bool


class Point:
    """The SX symbols of one evaluation point and the quantities several groups share.

    Attributes:
        q, v: Joint positions [rad | m] and velocities (n,) at the point.
        a_in, a_out: Normalised accelerations (n,) [-] of the intervals before and after a
            node (``q̈ / a_max``); not available to check-point outputs.
        ref: The line reference (REF_ROWS,) of the point's segment (:data:`REF_ROWS`).
        ys: Lifted variables ``y`` (n,) per POI (empty without safety).
    """

    def __init__(self, ctx: GroupContext, ys: list[Any]):
        n = ctx.n
        self.ctx = ctx
        self.q, self.v, self.a_in, self.a_out = (
            ca.SX.sym(s, n) for s in ("q", "v", "a_in", "a_out")
        )
        self.ys = ys
        self.ref = ca.SX.sym("ref", REF_ROWS)  # p0, e1, e2, d, vec(R_start), axis, rad per m
        self._shared: dict[str, Any] = {}

    def shared(self, key: str, build: Callable[[], Any]) -> Any:
        """``build()`` once per key: a quantity used by several outputs (node and check point)
        or groups is one expression."""
        if key not in self._shared:
            self._shared[key] = build()
        return self._shared[key]

    @property
    def p0(self) -> Any:
        return self.ref[0:3]

    @property
    def e1(self) -> Any:
        return self.ref[3:6]

    @property
    def e2(self) -> Any:
        return self.ref[6:9]

    @property
    def d(self) -> Any:
        return self.ref[9:12]

    @functools.cached_property
    def task_pose_error(self) -> Any:
        """(6,): the task frame's position in line coordinates (e1, e2, d: lateral, lateral,
        progress [m]) and its orientation error [-] from the reference at its own progress.

        Reference (as the line's ``pose(s)``): ``R_start exp(φ [a]x)``, ``φ = κ d·(p − p0)``,
        by Rodrigues (smooth at κ = 0).
        """
        twin, ref = self.ctx.robot.casadi, self.ref
        p, R = twin.frame_pose_expr(self.q, self.ctx.sc.task_frame)
        dp = p - self.p0
        A = ca.skew(ref[21:24])
        phi = ref[24] * ca.dot(self.d, dp)
        Rref = ca.reshape(ref[12:21], 3, 3) @ (
            ca.DM.eye(3) + ca.sin(phi) * A + (1 - ca.cos(phi)) * (A @ A)
        )
        return ca.vertcat(
            ca.dot(self.e1, dp), ca.dot(self.e2, dp), ca.dot(self.d, dp), orientation_error(R, Rref)
        )


@dataclasses.dataclass
class Nlp:
    """The transcription: the NLP's decision variables, the expressions that rows of ``g``
    are written in, and where its points lie. A group names points only through the lists
    here (a node's id is its column of Q and V, a check point's its column of the check
    outputs), so that another transcription can place them differently.

    Attributes:
        Q, V: MX (n, K) node positions and velocities.
        A: MX (n, S N) normalised accelerations per interval.
        T: MX (S,) segment durations [s].
        h: MX (1, S N) interval lengths [s].
        Hn: MX (n, S N) the interval lengths repeated per joint.
        Aphys: MX (n, S N) accelerations [rad/s² | m/s²].
        ref: (REF_ROWS, K) line reference per node.
        pose_lo, pose_hi: (6, K) bounds of the task pose error per node.
        waypoint_nodes: Nodes at a waypoint (pose equalities).
        inner_nodes: The other nodes.
        has_checks: There are check points between the nodes (and outputs there).
        nodes: Every node, in time order; first_node, last_node: its ends.
        rest_nodes: Nodes where the robot rests (v = 0); moving_nodes: the others.
        closing_node: In a cycle, the last node (its configuration is the first's), else None.
        segment_nodes: Per segment, its nodes from its start to its end waypoint.
        segment_checks: Per segment, its check points.
    """

    Q: Any
    V: Any
    A: Any
    T: Any
    h: Any
    Hn: Any
    Aphys: Any
    ref: np.ndarray
    pose_lo: np.ndarray
    pose_hi: np.ndarray
    waypoint_nodes: list[int]
    inner_nodes: list[int]
    has_checks: bool
    nodes: list[int]
    first_node: int
    last_node: int
    rest_nodes: list[int]
    moving_nodes: list[int]
    closing_node: int | None
    segment_nodes: list[list[int]]
    segment_checks: list[list[int]]


@dataclasses.dataclass(frozen=True)
class Rows:
    """One block of rows of ``g``, with its bounds and the label its violations are reported
    under.

    Use the constructors: :meth:`at_nodes`, :meth:`at_checks` (rows of a named point output at
    some points; bounds shaped (rows, points) or scalars) and :meth:`of` (an MX expression of
    the decision variables).
    """

    label: str
    lo: Any
    hi: Any
    expr: Any = None
    kind: str | None = None  # "node" | "mid" | None (expr)
    output: str = ""
    rows: tuple[int, ...] | None = None
    points: tuple[int, ...] | None = None

    @classmethod
    def at_nodes(
        cls,
        label: str,
        output: str,
        lo: Any,
        hi: Any,
        rows: Sequence[int] | None = None,
        points: Sequence[int] | None = None,
    ) -> Rows:
        """Rows ``rows`` (default all) of node output ``output`` at nodes ``points`` (all)."""
        return cls(label, lo, hi, None, "node", output, _tuple(rows), _tuple(points))

    @classmethod
    def at_checks(
        cls,
        label: str,
        output: str,
        lo: Any,
        hi: Any,
        rows: Sequence[int] | None = None,
        points: Sequence[int] | None = None,
    ) -> Rows:
        """Rows of check-point output ``output`` at check points ``points`` (default all;
        check point ``m = c S N + i`` is fraction ``c`` of interval ``i``)."""
        return cls(label, lo, hi, None, "mid", output, _tuple(rows), _tuple(points))

    @classmethod
    def of(cls, label: str, expr: Any, lo: Any, hi: Any) -> Rows:
        """An MX expression of the decision variables (any shape; bounds in its shape)."""
        return cls(label, lo, hi, expr)


def _tuple(a: Sequence[int] | None) -> tuple[int, ...] | None:
    return None if a is None else tuple(int(i) for i in a)


class ConstraintGroup:
    """Base class of the OCP's constraint groups (module docstring).

    Subclasses set ``name`` (unique; the key by which outputs and groups are looked up) and
    override what they contribute. ``point_rank`` orders point outputs before registration
    order (it fixes the point functions' layout, hence the summation order of the compiled
    derivatives; new groups keep the default).
    """

    name: ClassVar[str] = ""
    point_rank: ClassVar[int] = 0

    def active(self, ctx: GroupContext) -> bool:
        """Whether the group is part of this OCP (default: always)."""
        return True

    def node_outputs(self, ctx: GroupContext, pt: Point) -> dict[str, Any]:
        """Named SX outputs at a node, of ``pt``'s symbols (default: none)."""
        return {}

    def mid_outputs(self, ctx: GroupContext, pt: Point) -> dict[str, Any]:
        """Named SX outputs at a check point, of ``pt.q, pt.v, pt.ref, pt.ys`` (default: none)."""
        return {}

    def rows(self, ctx: GroupContext, nlp: Nlp) -> list[Rows]:
        """The group's rows of ``g`` and their bounds."""
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"
