"""Scenario files: schema (version 1), loader and validation.

The package's modules: :mod:`.schema` (the pydantic specs and their ranges),
:mod:`.loading` (the bounded YAML reader and the loaders), :mod:`.semantics` (the checks
that need the robot), :mod:`.errors` (problem lines), :mod:`.result` (:class:`Scenario`,
:class:`Trocar`); everything a caller needs is importable from here.

A scenario is one YAML file that says which robot does which task, and which of its points
may hit a person with which safety curve. :func:`load_scenario` reads it in two passes and
never writes anything:

1. **schema** (pydantic, every mapping ``extra="forbid"``): keys, types, signs, list lengths
   that do not depend on the robot, exactly one orientation form per waypoint, ...
2. **semantics** (needs the robot): robot name and parameters, frame names, per-joint list
   lengths, curve specs, references from faces to curves and from the sequence to the
   waypoints. No inverse kinematics runs here: reachability is not a schema matter.

Every problem of a pass is collected (not only the first) and reported in one
:class:`~safemotion.exceptions.ScenarioError`, one line per problem::

    <file>: <field.path>: <what is wrong> (expected <what was expected>)

Field paths use dots and ``[i]`` for list items; keys of a name -> value mapping are
path parts (``task.waypoints.2.position``, ``curves.edge_forearm``). Problems of the file
itself use ``line N`` (YAML syntax errors, duplicate keys), ``(file)`` or ``(top level)`` in
place of the field path. Pass 2 runs only when pass 1 found nothing.

What every field means, with its unit, default, range and an example: the documentation's
scenario reference, generated from this schema (types, defaults, the ``_range`` bounds) and
the descriptions of :mod:`safemotion.scenario.fields` (``make docs``). The schema is the one
place a default or a range lives; the YAML reader (:func:`parse_yaml`) also bounds the file itself:
at most :data:`MAX_FILE_BYTES`, :data:`MAX_DEPTH` levels of nested lists and mappings and
:data:`MAX_NODES` nodes once every alias is expanded (a recursive alias is a problem).
PyYAML has no such limits.
"""

from __future__ import annotations

from safemotion.scenario.errors import problem_line, spec_at
from safemotion.scenario.loading import (
    MAX_DEPTH,
    MAX_FILE_BYTES,
    MAX_NODES,
    load_scenario,
    load_scenario_dict,
    parse_yaml,
    scenario_hash,
    scenario_problems,
    with_absolute_paths,
)
from safemotion.scenario.result import IK_POSTURE_GAIN, PLAN_RELEVANT, Scenario, Trocar
from safemotion.scenario.schema import (
    BETWEEN_NODES,
    PLANNER_SOLVERS,
    QP_SOLVERS,
    SCHEMA_VERSION,
    ControllerSpec,
    Name,
    Number,
    PlannerSpec,
    RobotSpec,
    ScenarioSpec,
    SimulationSpec,
    TaskSpec,
    TrocarSpec,
)

__all__ = [
    "BETWEEN_NODES",
    "IK_POSTURE_GAIN",
    "MAX_DEPTH",
    "MAX_FILE_BYTES",
    "MAX_NODES",
    "PLANNER_SOLVERS",
    "PLAN_RELEVANT",
    "QP_SOLVERS",
    "SCHEMA_VERSION",
    "ControllerSpec",
    "Name",
    "Number",
    "PlannerSpec",
    "RobotSpec",
    "Scenario",
    "ScenarioSpec",
    "SimulationSpec",
    "TaskSpec",
    "Trocar",
    "TrocarSpec",
    "load_scenario",
    "load_scenario_dict",
    "parse_yaml",
    "problem_line",
    "scenario_hash",
    "scenario_problems",
    "spec_at",
    "with_absolute_paths",
]
