"""Joint trajectories as CSV, for planners outside safemotion and for export.

Layout: a header row ``t,q_1,...,q_n`` and optionally ``qd_1,...,qd_n`` and
``qdd_1,...,qdd_n`` (1-based, in the robot's joint order as ``safemotion robots --json``
lists it), then one row per sample; time [s] strictly increasing, SI units. Lines whose
first non-blank character is ``#`` are comments (``safemotion export`` puts the joint
names, the scenario and the checker's verdict there) and are skipped by the reader.

:func:`read_csv` turns such a file into a :class:`~safemotion.artifacts.Plan` the checker
can judge: rows (``linear`` interpolation, which the checker reads as rows: it judges them
where they are, or refuses rows farther apart than its step unless an interpolation is
named); derivatives that are absent are filled in from the positions
(:func:`safemotion.metrics.derivatives_from_positions`, the checker's own reconstruction),
derivatives that are present are kept as they are (the checker only compares them with the
positions: it judges the motion the positions describe); ``tau`` is recomputed by inverse
dynamics (a CSV carries no torques, and the checker recomputes a Plan's anyway). The file
has no segments: :func:`infer_segments` finds them from the scenario's waypoints (the
checker measures its own from the arrivals in any case).
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from safemotion.artifacts import Plan, Segment
from safemotion.exceptions import ArtifactError
from safemotion.io import MAX_FILE_BYTES, atomic_path, regular_file
from safemotion.metrics import CLOSEST_APPROACH_TOL, derivatives_from_positions
from safemotion.model import RobotModel
from safemotion.scenario import Scenario

FloatArray = NDArray[np.float64]

__all__ = ["COMMENT", "header", "infer_segments", "read_csv", "sample_times", "write_csv"]

#: A line whose first non-blank character is this is a comment.
COMMENT = "#"

#: Grid instants closer than this [s] to a segment boundary or to the final time are
#: replaced by that instant (one row per instant, the waypoint times exact).
SAME_INSTANT_TOL = 1e-9


def header(n: int, derivatives: bool = True) -> list[str]:
    """The column names for n joints."""
    cols = ["t"] + [f"q_{j}" for j in range(1, n + 1)]
    if derivatives:
        cols += [f"qd_{j}" for j in range(1, n + 1)] + [f"qdd_{j}" for j in range(1, n + 1)]
    return cols


def sample_times(plan: Plan, dt: float | None = None) -> FloatArray:
    """The instants [s], shape (M,), at which :func:`write_csv` samples ``plan``: with
    ``dt`` [s] the grid ``t[0] + k dt`` (``k = 0, 1, ...`` while before ``t[-1]``), the
    segment boundaries and the final time ``t[-1]``, exactly (so that the waypoint times
    survive; a grid instant within :data:`SAME_INSTANT_TOL` of one of them gives way to it);
    without ``dt`` the plan's knots."""
    if dt is None:
        return np.array(plan.t, dtype=np.float64)
    grid = np.arange(0.0, plan.duration, dt) + plan.t[0]
    bounds = np.unique([float(plan.t[-1])] + [x for s in plan.segments for x in (s.t0, s.t1)])
    fence = np.concatenate([[-np.inf], bounds, [np.inf]])
    i = np.searchsorted(fence, grid)  # fence[i - 1] < grid <= fence[i]
    near = np.minimum(grid - fence[i - 1], fence[i] - grid) <= SAME_INSTANT_TOL
    t = np.unique(np.concatenate([grid[~near], bounds]))
    keep = np.concatenate([[True], np.diff(t) > SAME_INSTANT_TOL])  # one row per instant
    return np.asarray(t[keep], dtype=np.float64)


def write_csv(
    plan: Plan,
    path: str | os.PathLike[str],
    robot: RobotModel,
    dt: float | None = None,
    comments: Sequence[str] = (),
) -> Path:
    """Write ``plan`` (robot joint order) as CSV, atomically; returns the path. ``dt`` [s]:
    sample it every ``dt`` plus at its segment boundaries and its final time
    (:func:`sample_times`), else write its knots. ``comments``: lines written first, each
    prefixed with ``# `` (one line each: no newlines)."""
    for line in comments:
        if "\n" in line or "\r" in line:
            raise ArtifactError(f"write_csv: a comment line holds a line break: {line!r}")
    idx = [plan.joint_names.index(name) for name in robot.joint_names]
    t = sample_times(plan, dt)
    q, qd, qdd = plan.sample(t)
    rows = np.column_stack((t, q[:, idx], qd[:, idx], qdd[:, idx]))
    out = Path(path)
    with atomic_path(out) as tmp, open(tmp, "w", newline="") as f:
        for line in comments:
            f.write(f"{COMMENT} {line}\r\n")  # the csv module's line ending
        w = csv.writer(f)
        w.writerow(header(robot.n))
        w.writerows([[repr(float(x)) for x in row] for row in rows])
    return out


def read_csv(
    path: str | os.PathLike[str],
    robot: RobotModel,
    max_bytes: int = MAX_FILE_BYTES,
    max_rows: int | None = None,
) -> Plan:
    """Read a trajectory CSV (module docstring) for ``robot``.

    Comment lines (first non-blank character ``#``) are skipped wherever they are; line
    numbers in the errors are the file's. Only a regular file of at most ``max_bytes``
    bytes is opened (:func:`safemotion.io.regular_file`); reading stops at once past
    ``max_rows`` data rows (None: no limit).

    Raises:
        ArtifactError: unreadable file, not a regular file, larger than ``max_bytes``, more
            than ``max_rows`` rows, a header that is not ``t,q_1..q_n[,qd_..][,qdd_..]`` for
            the robot's n joints, a value that is not a finite number, fewer than two rows,
            or times that do not strictly increase.
    """
    p = regular_file(path, max_bytes)
    numbered: list[tuple[int, str]] = []
    try:
        with open(p, newline="") as f:
            for i, line in enumerate(f, start=1):
                line = line.rstrip("\r\n")
                if _is_comment(line):
                    continue
                numbered.append((i, line))
                if max_rows is not None and len(numbered) > max_rows + 1:
                    raise ArtifactError(
                        f"{p}: more than {max_rows} rows, the checker's sample limit "
                        "(safemotion evaluate --max-samples N raises it)"
                    )
    except (OSError, UnicodeDecodeError) as exc:
        raise ArtifactError(f"{p}: cannot read the trajectory CSV: {exc}") from None
    rows = list(csv.reader([s for _, s in numbered]))
    line_no = [i for i, _ in numbered]  # the file line of each row
    if not rows:
        raise ArtifactError(f"{p}: empty file; expected a header row {','.join(header(1, False))}")
    head = [c.strip() for c in rows[0]]
    n = robot.n
    layouts = {len(header(n, False)): header(n, False), len(header(n)): header(n)}
    with_qd = ["t"] + [f"q_{j}" for j in range(1, n + 1)] + [f"qd_{j}" for j in range(1, n + 1)]
    layouts[len(with_qd)] = with_qd
    if head != layouts.get(len(head)):
        raise ArtifactError(
            f"{p}: header {','.join(head[:4])}{',...' if len(head) > 4 else ''} "
            f"({len(head)} columns) does not fit robot {robot.name!r} with {n} joints "
            f"{robot.joint_names}: expected t,q_1..q_{n} [,qd_1..qd_{n} [,qdd_1..qdd_{n}]]"
        )
    data = np.empty((len(rows) - 1, len(head)))
    for k, row in enumerate(rows[1:]):
        i = line_no[k + 1]
        if len(row) != len(head):
            raise ArtifactError(f"{p}: line {i} has {len(row)} values, the header {len(head)}")
        try:
            data[k] = [float(x) for x in row]
        except ValueError:
            raise ArtifactError(f"{p}: line {i}: a value is not a number") from None
    if data.shape[0] < 2:
        raise ArtifactError(f"{p}: {data.shape[0]} samples; a trajectory needs at least two")
    if not np.all(np.isfinite(data)):
        i = line_no[int(np.argwhere(~np.isfinite(data))[0, 0]) + 1]
        raise ArtifactError(f"{p}: line {i}: a value is not finite")
    t = data[:, 0]
    if np.any(np.diff(t) <= 0):
        i = line_no[int(np.argmax(np.diff(t) <= 0)) + 2]
        raise ArtifactError(f"{p}: line {i}: time does not increase (t must strictly increase)")
    q = data[:, 1 : n + 1]
    derived = []
    qd_r, qdd_r = derivatives_from_positions(t, q)
    if data.shape[1] > n + 1:
        qd = data[:, n + 1 : 2 * n + 1]
    else:
        qd = qd_r
        derived.append("qd")
    if data.shape[1] > 2 * n + 1:
        qdd = data[:, 2 * n + 1 :]
    else:
        qdd = qdd_r
        derived.append("qdd")
    model = robot.model
    d = model.createData()
    tau = np.array([pin.rnea(model, d, a, b, c) for a, b, c in zip(q, qd, qdd, strict=True)])
    return Plan(
        t=t,
        q=q,
        qd=qd,
        qdd=qdd,
        tau=tau,
        joint_names=list(robot.joint_names),
        interpolation="linear",
        meta={"source": str(p), "reconstructed": derived, "tau": "inverse dynamics"},
    )


def _is_comment(line: str) -> bool:
    return line.lstrip().startswith(COMMENT)


def infer_segments(scenario: Scenario, plan: Plan) -> list[Segment]:
    """The scenario's segments found in a trajectory that has none: each waypoint of the
    sequence, in order, is reached at its closest approach within
    ``task.arrival_tolerance`` (the first sample within
    :data:`safemotion.metrics.CLOSEST_APPROACH_TOL` of the window's minimum distance) and
    left at the last such sample of that window. Returns the segments completed in order
    (fewer than the scenario's if a waypoint is never reached). The checker does not use
    them: it measures its own (:func:`safemotion.metrics.arrivals`, orientation included)."""
    robot = scenario.robot
    idx = [plan.joint_names.index(name) for name in robot.joint_names]
    fid = robot.frame_id(scenario.task_frame)
    model, data = robot.model, robot.model.createData()
    pos = np.empty((plan.n_samples, 3))
    for k, qk in enumerate(plan.q[:, idx]):
        pin.framesForwardKinematics(model, data, qk)
        pos[k] = data.oMf[fid].translation
    tol = float(scenario.spec.task.arrival_tolerance)
    visits: list[tuple[float, float]] = []  # (arrival, departure) per waypoint visited
    k0 = 0
    for name in scenario.sequence:
        dist = np.linalg.norm(pos[k0:] - scenario.waypoints[name].translation, axis=1)
        inside = np.flatnonzero(dist <= tol)
        if inside.size == 0:
            break
        a = int(inside[0])
        gaps = np.flatnonzero(np.diff(inside) > 1)
        b = int(inside[gaps[0]]) if gaps.size else int(inside[-1])  # end of this window
        window = dist[a : b + 1]
        close = np.flatnonzero(window <= window.min() + CLOSEST_APPROACH_TOL)
        arrive, leave = k0 + a + int(close[0]), k0 + a + int(close[-1])
        visits.append((float(plan.t[arrive]), float(plan.t[leave])))
        k0 = leave
    segments = []
    for i in range(len(visits) - 1):
        start, end = scenario.sequence[i], scenario.sequence[i + 1]
        t0, t1 = visits[i][1], visits[i + 1][0]
        if not math.isfinite(t1 - t0) or t1 <= t0:
            break
        segments.append(Segment.between(start, end, t0, t1))
    return segments
