"""The README's results sections, generated from ``results/*/metrics.json``.

Every number the README quotes from ``results/`` sits between a pair of markers
``<!-- BEGIN generated: NAME -->`` / ``<!-- END generated: NAME -->`` and is written by this
module, so it cannot drift from the committed results: ``python -m safemotion_app.readme``
rewrites the sections (``make results`` runs it), ``--check`` exits 1 when the README differs
(a test runs it).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from typing import Any

from safemotion.io import atomic_write_text

ROOT = Path(__file__).resolve().parents[1]
CONTROLLERS = ("nominal", "smu", "smu+massmin", "toppra+qp", "ocp+qp")
_SECTION = re.compile(
    r"(<!-- BEGIN generated: (?P<name>[a-z-]+) -->\n)(?P<body>.*?)"
    r"(<!-- END generated: (?P=name) -->)",
    re.S,
)


def load_results(root: Path = ROOT) -> dict[str, dict[str, Any]]:
    """``results/<scenario>/metrics.json`` of every shipped scenario, by scenario name."""
    out = {}
    for scenario in sorted((root / "scenarios").glob("*.yaml")):
        path = root / "results" / scenario.stem / "metrics.json"
        out[scenario.stem] = json.loads(path.read_text())
    return out


def _s(x: float | None, digits: int = 2) -> str:
    return "–" if x is None else f"{x:.{digits}f}"


def _cell(m: dict[str, Any] | None, trocar: bool) -> str:
    """One controller's cell: cycle time, or why there is none, plus what went wrong."""
    if m is None:
        return "omitted"
    if m.get("cycle_time_s") is None:
        text = f"not finished ({m['completed_segments']}/{m.get('expected_segments', '?')})"
    else:
        text = f"{m['cycle_time_s']:.2f} s"
    extra = []
    if m["unsafe_samples"]:
        extra.append(f"{m['unsafe_samples']} unsafe")
    if m["limit_violations_total"]:
        extra.append(f"{m['limit_violations_total']} over limits")
    if trocar and m.get("rcm_max_lateral_error_m") is not None:
        extra.append(f"RCM {m['rcm_max_lateral_error_m'] * 1e3:.3f} mm")
    return text + (f" ({', '.join(extra)})" if extra else "")


def results_table(results: dict[str, dict[str, Any]]) -> str:
    """Cycle time per scenario and controller, with unsafe samples, limit violations and the
    RCM error where there are any, and the lower bound."""
    lines = [
        "| scenario | " + " | ".join(CONTROLLERS) + " | lower bound |",
        "|---" * (len(CONTROLLERS) + 2) + "|",
    ]
    for name, d in results.items():
        c = d["controllers"]
        trocar = any(m.get("rcm_max_lateral_error_m") is not None for m in c.values())
        cells = [_cell(c.get(label), trocar) for label in CONTROLLERS]
        lb = d.get("lower_bound_s")
        lines.append(f"| `{name}` | " + " | ".join(cells) + f" | {_s(lb)} s |")
    return "\n".join(lines) + "\n"


def _cycle(d: dict[str, Any], label: str) -> float | None:
    m = d["controllers"].get(label)
    return None if m is None else m.get("cycle_time_s")


def _ratio(a: float | None, b: float | None, digits: int = 3) -> str:
    return "–" if (a is None or not b) else f"{a / b:.{digits}f}"


def _percent(a: float | None, b: float | None) -> str:
    """``a`` against ``b`` in percent, signed; – if either is missing."""
    return "–" if (a is None or not b) else f"{100 * (a / b - 1):+.2f} %"


def _violations(m: dict[str, Any] | None) -> str:
    if m is None:
        return "–"
    parts = [
        f"{kind} {b['samples']} (+{b['max_excess']:.2g} at {b['max_excess_joint']})"
        for kind, b in m["limit_violations"].items()
        if b and b["samples"]
    ]
    return ", ".join(parts) or "0"


def planner_table(results: dict[str, dict[str, Any]]) -> str:
    """The planner's numbers: plan cycle times and ratios, the bound's parts, the price of
    safety, the largest speed ratio, the tracked cycle against its plan, limit violations of
    plans and tracked logs, solve time, the default N's discretisation error."""
    head = (
        "| scenario | T_ocp / T_toppra | T_ocp / bound | bound: (a) kinematic, (b) no safety, "
        "(c) separated, (d) separated with safety [s] | price of safety | max speed ratio "
        "(ocp plan) | tracked / plan (ocp, toppra) | over limits: plans | over limits: "
        "tracked ocp+qp, toppra+qp | OCP solve [s] | discretisation: T_ocp(N) / T_ocp(2N) - 1 |"
    )
    lines = [head, "|---" * 11 + "|"]
    for name, d in results.items():
        c = d["controllers"]
        t_ocp, t_top = _cycle(d, "plan:ocp"), _cycle(d, "plan:toppra")
        t_free = _cycle(d, "plan:nosafety")
        lb = d.get("lower_bound") or {}
        parts = ", ".join(
            _s(lb.get(k))
            for k in ("a_kinematic_s", "b_nosafety_s", "c_separated_s", "d_separated_safe_s")
        )
        tracked = ", ".join(
            _percent(_cycle(d, run), _cycle(d, plan))
            for run, plan in (("ocp+qp", "plan:ocp"), ("toppra+qp", "plan:toppra"))
        )
        plans = "; ".join(
            f"{k.split(':')[1]} {_violations(c.get(k))}" for k in ("plan:ocp", "plan:toppra")
        )
        logs = "; ".join(_violations(c.get(k)) for k in ("ocp+qp", "toppra+qp"))
        ocp = c.get("plan:ocp") or {}
        solve = ocp.get("planner_solve_time_s")
        disc = d.get("discretisation") or {}
        err = disc.get("relative_error")
        disc_cell = "–" if err is None else f"{100 * err:+.2f} % (N = {disc['nodes_per_segment']})"
        lines.append(
            f"| `{name}` | {_ratio(t_ocp, t_top)} | {_ratio(t_ocp, d.get('lower_bound_s'))} | "
            f"{parts} | {_ratio(t_ocp, t_free, 2)} | {_s(ocp.get('max_speed_ratio'), 3)} | "
            f"{tracked} | {plans} | {logs} | {_s(solve, 0)} | {disc_cell} |"
        )
    return "\n".join(lines) + "\n"


SECTIONS = {"results-table": results_table, "planner-table": planner_table}


def render(readme: str, results: dict[str, dict[str, Any]]) -> str:
    """``readme`` with every generated section rewritten from ``results``."""

    def replace(match: re.Match[str]) -> str:
        name = match.group("name")
        if name not in SECTIONS:
            raise KeyError(f"README: unknown generated section {name!r}; known: {list(SECTIONS)}")
        return match.group(1) + SECTIONS[name](results) + match.group(4)

    return _SECTION.sub(replace, readme)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if the README is stale")
    parser.add_argument("--readme", type=Path, default=ROOT / "README.md")
    args = parser.parse_args(argv)
    text = args.readme.read_text()
    new = render(text, load_results())
    if args.check:
        if new != text:
            print(
                f"{args.readme}: generated sections are stale: run `make readme`", file=sys.stderr
            )
            return 1
        return 0
    if new != text:
        atomic_write_text(args.readme, new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
