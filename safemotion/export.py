"""A Plan's joint trajectory for programs outside safemotion: CSV, JSON, ROS 2 YAML.

``safemotion export`` samples a :class:`~safemotion.artifacts.Plan` under its own
interpolation (:meth:`Plan.sample <safemotion.artifacts.Plan.sample>`) at a given rate, in
the robot's joint order, and writes one of three formats, each carrying the same header
(:func:`export_header`: joint names, robot, scenario and its sha256, the limits, the
independent checker's verdict, the rate):

* ``csv``: exactly the layout ``safemotion evaluate`` reads
  (:mod:`safemotion.trajectory_csv`): ``t,q_1..q_n,qd_1..qd_n,qdd_1..qdd_n``, the header as
  ``# key: <JSON>`` comment lines above the column names.
* ``json``: one object ``{"format", "format_version", "header", "t", "q", "qd", "qdd"}``;
  ``t`` shape (M,), the others (M, n) as lists of rows.
* ``ros2``: a ``trajectory_msgs/msg/JointTrajectory`` as YAML, the layout
  ``ros2 topic pub`` (``--yaml-file``, or the document as its last argument) and rosbag2
  tooling read: ``header: {stamp: {sec, nanosec}, frame_id}``, ``joint_names``,
  ``points: [{positions, velocities, accelerations, effort: [], time_from_start: {sec,
  nanosec}}]``. The header is in YAML comments at the top: the document is the message.
  ``time_from_start`` is ``t - t[0]`` rounded to the nanosecond; ``header.stamp`` is zero
  (a trajectory controller then starts it on receipt).

Samples (:func:`safemotion.trajectory_csv.sample_times`): ``t[0] + k / rate`` for
``k = 0, 1, ...`` before the final time, the segment boundaries (the waypoint instants,
exactly) and the final time ``t[-1]``. Units: SI, time [s], joints [rad | m] and their
derivatives [rad/s | m/s, rad/s² | m/s²]. Every file is written atomically
(:func:`safemotion.io.atomic_path`).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from safemotion.artifacts import Plan
from safemotion.exceptions import ExportError, unknown_choice
from safemotion.io import atomic_path
from safemotion.metric_types import Metrics
from safemotion.model import RobotModel
from safemotion.scenario import Scenario
from safemotion.trajectory_csv import sample_times, write_csv

__all__ = [
    "DEFAULT_RATE_HZ",
    "EXPORT_FORMAT",
    "EXPORT_FORMAT_VERSION",
    "FORMATS",
    "MAX_RATE_HZ",
    "MAX_SAMPLES",
    "ExportError",
    "Samples",
    "check_rate",
    "check_samples",
    "export_header",
    "export_plan",
    "header_lines",
    "joint_trajectory",
    "refusal",
    "sample_plan",
    "write_json",
    "write_ros2_yaml",
]

FloatArray = NDArray[np.float64]

#: Format name -> the file extension of its default output path.
FORMATS: dict[str, str] = {"csv": ".csv", "json": ".json", "ros2": ".yaml"}

#: Default sample rate [Hz] per format: the 1 ms grid of the checker and of the 1 kHz
#: controller for csv and json; 100 Hz for ros2, where a trajectory controller interpolates
#: between points from their velocities and accelerations (and a 1 kHz message of a few
#: seconds is megabytes of YAML).
DEFAULT_RATE_HZ: dict[str, float] = {"csv": 1000.0, "json": 1000.0, "ros2": 100.0}

#: The largest accepted rate [Hz].
MAX_RATE_HZ = 10_000.0

#: The largest number of samples one export writes.
MAX_SAMPLES = 1_000_000

#: ``format`` and ``format_version`` of the JSON export.
EXPORT_FORMAT = "safemotion.trajectory"
EXPORT_FORMAT_VERSION = 1


@dataclasses.dataclass(frozen=True)
class Samples:
    """A plan sampled for export, in the robot's joint order.

    Attributes:
        t: Sample times, shape (M,), strictly increasing [s].
        q: Joint positions, shape (M, n) [rad | m].
        qd: Joint velocities, shape (M, n) [rad/s | m/s].
        qdd: Joint accelerations, shape (M, n) [rad/s² | m/s²].
        joint_names: The n joint names, the column order.
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    joint_names: list[str]

    def __repr__(self) -> str:
        span = f"{self.t[0]:.3f}-{self.t[-1]:.3f} s" if len(self.t) else "empty"
        return f"Samples({len(self.joint_names)} joints, {len(self.t)} samples, {span})"


def check_rate(rate_hz: float) -> float:
    """``rate_hz`` [Hz] as a float if finite, > 0 and at most :data:`MAX_RATE_HZ`.

    Raises:
        ExportError: Otherwise, naming ``--rate`` and the valid range.
    """
    try:
        rate = float(rate_hz)
    except (TypeError, ValueError):
        raise ExportError(f"--rate: {rate_hz!r} is not a number (expected Hz)") from None
    if not math.isfinite(rate) or rate <= 0 or rate > MAX_RATE_HZ:
        raise ExportError(
            f"--rate: {rate_hz!r} Hz (expected a finite rate > 0 and <= {MAX_RATE_HZ:g} Hz)"
        )
    return rate


def check_samples(plan: Plan, robot: RobotModel, rate_hz: float) -> float:
    """The checked rate [Hz] for sampling ``plan`` on ``robot`` (before any sampling).

    Raises:
        ExportError: A bad rate (:func:`check_rate`), more than :data:`MAX_SAMPLES` samples,
            or a plan whose joints are not the robot's.
    """
    rate = check_rate(rate_hz)
    if sorted(plan.joint_names) != sorted(robot.joint_names):
        raise ExportError(
            f"the plan's joints {plan.joint_names} are not robot {robot.name!r}'s "
            f"{robot.joint_names}"
        )
    expected = math.floor(plan.duration * rate) + 2 + 2 * len(plan.segments)
    if expected > MAX_SAMPLES:
        raise ExportError(
            f"--rate: {rate:g} Hz over the plan's {plan.duration:.3f} s is about {expected} "
            f"samples, more than {MAX_SAMPLES} (expected a rate <= "
            f"{MAX_SAMPLES / max(plan.duration, 1e-9):.0f} Hz for this plan)"
        )
    return rate


def sample_plan(plan: Plan, robot: RobotModel, rate_hz: float) -> Samples:
    """Sample ``plan`` at ``rate_hz`` [Hz] (module docstring) in ``robot``'s joint order,
    under the plan's own interpolation (:meth:`Plan.sample`).

    Raises:
        ExportError: See :func:`check_samples`.
    """
    rate = check_samples(plan, robot, rate_hz)
    t = sample_times(plan, 1.0 / rate)
    idx = [plan.joint_names.index(name) for name in robot.joint_names]
    q, qd, qdd = plan.sample(t)
    return Samples(
        t=t, q=q[:, idx], qd=qd[:, idx], qdd=qdd[:, idx], joint_names=list(robot.joint_names)
    )


def refusal(checked: Metrics) -> str | None:
    """Why a plan with the checker's judgement ``checked`` is not exported without force:
    None when the verdict is ``safe``, else one line naming the verdict and its counts."""
    if checked.verdict == "safe" and not (checked.unsafe_samples or checked.limit_violations_total):
        return None
    return (
        f"checker verdict {checked.verdict!r} (unsafe_samples {checked.unsafe_samples}, "
        f"limit_violations_total {checked.limit_violations_total})"
    )


def export_header(
    scenario: Scenario,
    plan: Plan,
    checked: Metrics,
    rate_hz: float,
    *,
    plan_path: str | os.PathLike[str] | None = None,
    forced: Sequence[str] = (),
) -> dict[str, Any]:
    """The metadata every format carries (JSON-compatible).

    Args:
        scenario: The scenario the plan was judged against.
        plan: The plan.
        checked: The checker's judgement of ``plan`` (:func:`safemotion.metrics.evaluate`).
        rate_hz: The sample rate [Hz].
        plan_path: The plan file, recorded as ``plan``.
        forced: Why the export needed ``force`` (:func:`refusal`, a scenario mismatch): each
            becomes one ``EXPORTED WITH --force: ...`` line of ``forced`` (empty if none).

    Returns:
        ``{"forced", "joint_names", "robot", "scenario", "scenario_file",
        "scenario_sha256", "plan", "plan_scenario_sha256", "method", "limits", "verdict",
        "rate_hz", "samples", "units"}``. ``limits``: the robot's ``q_min``, ``q_max``,
        ``v_max``, ``a_max``, ``tau_max`` in joint order (what the checker holds the plan
        to) and ``control_margin`` (the planner planned for ``v_max`` and ``a_max`` scaled by
        ``1 - control_margin``; None if the plan does not record it).
    """
    robot = scenario.robot
    return dict(
        forced=[f"EXPORTED WITH --force: {why}" for why in forced],
        joint_names=list(robot.joint_names),
        robot=robot.name,
        scenario=scenario.name,
        scenario_file=None if scenario.path is None else str(scenario.path),
        scenario_sha256=scenario.hash,
        plan=None if plan_path is None else str(plan_path),
        plan_scenario_sha256=plan.meta.get("scenario_sha256"),
        method=plan.meta.get("method", plan.meta.get("planner")),
        limits={**robot.limits.as_dict(), "control_margin": plan.meta.get("control_margin")},
        verdict={
            "checker": "safemotion.metrics.evaluate",
            "verdict": checked.verdict,
            "unsafe_samples": checked.unsafe_samples,
            "limit_violations_total": checked.limit_violations_total,
            "max_speed_ratio": checked.max_speed_ratio,
            "cycle_time_s": checked.cycle_time_s,
            "finished": checked.finished,
            "consistent": checked.consistent,
            "dt_s": checked.dt_s,
        },
        rate_hz=float(rate_hz),
        samples="t[0] + k / rate_hz, the segment boundaries and the final time",
        units="SI: t [s], q [rad | m], qd [rad/s | m/s], qdd [rad/s^2 | m/s^2]",
    )


def header_lines(header: Mapping[str, Any]) -> list[str]:
    """The header as comment lines (without the ``#``): the ``EXPORTED WITH --force`` lines
    first (if any), then one ``key: <JSON>`` line per other entry."""
    lines = [str(x) for x in header.get("forced", [])]
    lines += [f"{k}: {json.dumps(v, allow_nan=False)}" for k, v in header.items() if k != "forced"]
    return lines


def write_json(samples: Samples, path: str | os.PathLike[str], header: Mapping[str, Any]) -> Path:
    """Write ``samples`` and ``header`` as one JSON object, atomically; returns the path.

    Layout: ``{"format": "safemotion.trajectory", "format_version": 1, "header": {...},
    "t": [M], "q": [M][n], "qd": [M][n], "qdd": [M][n]}`` (floats exactly, as Python's
    ``repr`` writes them)."""
    doc = {
        "format": EXPORT_FORMAT,
        "format_version": EXPORT_FORMAT_VERSION,
        "header": dict(header),
        "t": samples.t.tolist(),
        "q": samples.q.tolist(),
        "qd": samples.qd.tolist(),
        "qdd": samples.qdd.tolist(),
    }
    out = Path(path)
    with atomic_path(out) as tmp, open(tmp, "w", encoding="utf-8") as f:
        json.dump(doc, f, allow_nan=False)
        f.write("\n")
    return out


def _duration_msg(seconds: float) -> dict[str, int]:
    """``builtin_interfaces/msg/Duration`` of ``seconds`` >= 0 [s], rounded to 1 ns."""
    ns = int(round(seconds * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def joint_trajectory(samples: Samples, frame_id: str = "") -> dict[str, Any]:
    """``samples`` as a ``trajectory_msgs/msg/JointTrajectory`` (a dict of its fields;
    ``time_from_start`` counted from ``samples.t[0]``, ``effort`` empty)."""
    t0 = float(samples.t[0])
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": frame_id},
        "joint_names": list(samples.joint_names),
        "points": [
            {
                "positions": q.tolist(),
                "velocities": qd.tolist(),
                "accelerations": qdd.tolist(),
                "effort": [],
                "time_from_start": _duration_msg(float(t) - t0),
            }
            for t, q, qd, qdd in zip(samples.t, samples.q, samples.qd, samples.qdd, strict=True)
        ],
    }


def _yaml_float(x: float) -> str:
    """A float as a YAML 1.1 float (PyYAML, ROS 2): ``repr``, with ``.0`` before an exponent
    that has no decimal point (``1e-05`` would be read as a string)."""
    r = repr(float(x))
    return r.replace("e", ".0e", 1) if "e" in r and "." not in r else r


def _yaml_list(xs: Sequence[float]) -> str:
    return "[" + ", ".join(_yaml_float(x) for x in xs) + "]"


def write_ros2_yaml(
    samples: Samples,
    path: str | os.PathLike[str],
    header: Mapping[str, Any],
    frame_id: str = "",
) -> Path:
    """Write ``samples`` as a ``trajectory_msgs/msg/JointTrajectory`` YAML document
    (:func:`joint_trajectory`), ``header`` as ``#`` comment lines above it, atomically;
    returns the path."""
    msg = joint_trajectory(samples, frame_id)
    out_lines = [f"# {line}" for line in header_lines(header)]
    out_lines += [
        "header:",
        "  stamp:",
        "    sec: 0",
        "    nanosec: 0",
        f"  frame_id: {json.dumps(frame_id)}",
        "joint_names:",
        *[f"- {json.dumps(name)}" for name in msg["joint_names"]],
        "points:",
    ]
    for p in msg["points"]:
        out_lines += [
            f"- positions: {_yaml_list(p['positions'])}",
            f"  velocities: {_yaml_list(p['velocities'])}",
            f"  accelerations: {_yaml_list(p['accelerations'])}",
            "  effort: []",
            "  time_from_start:",
            f"    sec: {p['time_from_start']['sec']}",
            f"    nanosec: {p['time_from_start']['nanosec']}",
        ]
    out = Path(path)
    with atomic_path(out) as tmp, open(tmp, "w", encoding="utf-8") as f:
        f.write("\n".join(out_lines) + "\n")
    return out


def export_plan(
    plan: Plan,
    robot: RobotModel,
    fmt: str,
    path: str | os.PathLike[str],
    rate_hz: float,
    header: Mapping[str, Any],
) -> tuple[Path, int]:
    """Sample ``plan`` at ``rate_hz`` [Hz] and write it as ``fmt`` (a key of
    :data:`FORMATS`) to ``path``, atomically.

    Returns:
        The path written and the number of samples.

    Raises:
        ExportError: An unknown format, a bad rate or too many samples.
    """
    if fmt not in FORMATS:
        raise ExportError("--format: " + unknown_choice("format", fmt, list(FORMATS)))
    if fmt == "csv":  # the evaluate reader's own writer: the same rows sample_plan gives
        rate = check_samples(plan, robot, rate_hz)
        out = write_csv(plan, path, robot, dt=1.0 / rate, comments=header_lines(header))
        return out, len(sample_times(plan, 1.0 / rate))
    samples = sample_plan(plan, robot, rate_hz)
    if fmt == "json":
        return write_json(samples, path, header), len(samples.t)
    return write_ros2_yaml(samples, path, header), len(samples.t)
