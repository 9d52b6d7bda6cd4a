"""The certificate of a comparison, cached like the plans: ``certificate.json`` in the output
folder holds the cycle-time lower bound (:class:`planner.lower_bound.LowerBound`) and the
default N's discretisation error (:func:`planner.api.discretisation_error`), keyed by what
they depend on: the scenario file (sha256), the planner code (its fingerprint), the planner
options and the OCP plan they were computed from (sha256 of its knots). A second ``compare``
with the same key reuses them instead of solving the bound's relaxations and the cycle at 2N
again; any other key solves them again.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from safemotion.artifacts import Plan
from safemotion.scenario import Scenario

__all__ = ["FILE", "certificate_key", "load_certificate", "save_certificate"]

FILE = "certificate.json"
SCHEMA = "safemotion.certificate/1"


def plan_digest(plan: Plan) -> str:
    """sha256 of a Plan's knots (times, positions, velocities, accelerations)."""
    h = hashlib.sha256()
    for a in (plan.t, plan.q, plan.qd, plan.qdd):
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    return h.hexdigest()


def certificate_key(scenario: Scenario, ocp_plan: Plan) -> dict[str, Any]:
    """What the certificate depends on (JSON): reused only when all of it matches."""
    from planner.api import planner_fingerprint, planner_options

    return {
        "scenario_sha256": scenario.hash,
        "planner_fingerprint": planner_fingerprint(),
        "planner_options": planner_options(scenario),
        "ocp_plan_sha256": plan_digest(ocp_plan),
    }


def load_certificate(path: Path, key: dict[str, Any]) -> dict[str, Any] | None:
    """The cached parts (``lower_bound``, ``discretisation``: JSON objects, either may be
    absent) of the certificate at ``path`` when its key is ``key``; None when there is none,
    it is unreadable or its key differs."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("schema") != SCHEMA or data.get("key") != key:
        return None
    return {k: data[k] for k in ("lower_bound", "discretisation") if data.get(k) is not None}


def save_certificate(path: Path, key: dict[str, Any], parts: dict[str, Any]) -> None:
    """Write the certificate's computed ``parts`` under ``key`` (atomically: a temporary file
    renamed into place). Non-finite numbers (an unbounded safe speed of the kinematic bound)
    are kept as JSON's ``Infinity``, which :func:`load_certificate` reads back exactly."""
    path = Path(path)
    data = {"schema": SCHEMA, "key": key, **{k: v for k, v in parts.items() if v is not None}}
    part = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    part.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    os.replace(part, path)
