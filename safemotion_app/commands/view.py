"""``safemotion view RESULTS_DIR_OR_ARTIFACT... [--scenario FILE] [--out HTML] [--only LABEL ...]
[--layout side|overlay] [--fps F] [--force]``: the 3D view of runs, one self-contained HTML
file (:mod:`safemotion_app.report.view`: the robot animated by every Plan or Log on one time axis,
POI trails coloured by the checker's ‖v‖/v_safe, the current m_u and v_safe, the trocar).

A folder stands for its Logs (``compare``'s ``nominal.npz``, ``smu.npz``, ...,
``ocp_qp.npz``, and any other Log in it), or for its Plans when it holds no Log; files are
shown as given. Labels are the controllers' (``ocp_qp.npz`` -> ``ocp+qp``, ``plan_ocp.npz``
-> ``plan:ocp``) or the file names. The scenario is ``--scenario``, else the file the
artifacts record (``scenario_file``), else ``scenarios/<scenario>.yaml``; an artifact made
for another version of the scenario is refused (exit 2) unless ``--force``, as in
``evaluate``. The page goes to ``--out``, default ``view.html`` in the (first) folder.

Exit codes: 0 written; 2 invalid input (no artifact, unreadable file, no scenario found,
an artifact of another scenario without ``--force``, a busy or unusable output path).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from safemotion.exceptions import SafemotionError


def register(subparsers: Any) -> None:
    from safemotion_app.report.view import DEFAULT_FPS, LAYOUTS

    s = subparsers.add_parser(
        "view", help="3D view of Plans and Logs: one self-contained HTML file"
    )
    s.add_argument(
        "paths", nargs="+", metavar="RESULTS_DIR_OR_ARTIFACT", help="results folder or .npz"
    )
    s.add_argument("--scenario", help="scenario YAML (default: the one the artifacts record)")
    s.add_argument("--out", help="HTML file (default: view.html in the first folder)")
    s.add_argument("--only", nargs="+", metavar="LABEL", help="show only these runs (labels)")
    s.add_argument(
        "--layout",
        choices=LAYOUTS,
        default="side",
        help="side: one robot per run along y (default); overlay: ghosts at one place",
    )
    s.add_argument(
        "--fps", type=float, default=DEFAULT_FPS, help=f"animation frames per s ({DEFAULT_FPS:g})"
    )
    s.add_argument(
        "--force", action="store_true", help="show artifacts made for another scenario version"
    )
    s.set_defaults(func=cmd_view)


def label_of(path: Path) -> str:
    """``ocp_qp.npz`` -> ``ocp+qp``, ``smu_massmin.npz`` -> ``smu+massmin``,
    ``plan_ocp.npz`` -> ``plan:ocp``, anything else its stem."""
    from safemotion_app.compare import CONTROLLERS

    stem = path.stem
    for label in CONTROLLERS:
        if stem == label.replace("+", "_"):
            return label
    if stem.startswith("plan_"):
        return f"plan:{stem[5:]}"
    return stem


def collect(paths: list[Path]) -> dict[str, Any]:
    """The artifacts the command line names, by label (see the module docstring)."""
    from safemotion.artifacts import LOG_FORMAT, read_header
    from safemotion.exceptions import ArtifactError
    from safemotion_app.compare import CONTROLLERS

    order = {label: k for k, label in enumerate(CONTROLLERS)}
    files: list[Path] = []
    for p in paths:
        if p.is_dir():
            found = sorted(p.glob("*.npz"))
            logs = [f for f in found if read_header(f).get("format") == LOG_FORMAT]
            chosen = logs or found
            if not chosen:
                raise SafemotionError(f"{p}: no Plan or Log (.npz) in this folder")
            files += sorted(chosen, key=lambda f: (order.get(label_of(f), len(order)), f.name))
        elif p.is_file():
            files.append(p)
        else:
            raise ArtifactError(f"{p}: no such file or folder")
    out: dict[str, Any] = {}
    for f in files:
        label = label_of(f)
        while label in out:
            label += "'"
        out[label] = f
    return out


def _scenario_path(artifact: Any) -> Path:
    meta = artifact.meta
    recorded = meta.get("scenario_file")
    if recorded and Path(recorded).is_file():
        return Path(recorded)
    name = meta.get("scenario")
    if name and (Path("scenarios") / f"{name}.yaml").is_file():
        return Path("scenarios") / f"{name}.yaml"
    raise SafemotionError(
        "the artifacts record no scenario file that exists here "
        f"(scenario {name!r}, file {recorded!r}): give --scenario FILE"
    )


def _load(scenario: Any, path: Path, force: bool) -> Any:
    """The artifact at ``path``, refused when made for another version of ``scenario``
    (the checker's colours would be another scenario's) unless ``force``."""
    from safemotion.artifacts import load_artifact
    from safemotion.exceptions import ArtifactError

    artifact = load_artifact(path)
    mismatch = scenario.mismatch(artifact.meta)
    if mismatch and not force:
        raise ArtifactError(
            f"{path} was not made for {scenario.path} (--force to show it anyway):\n  "
            + "\n  ".join(mismatch)
        )
    return artifact


def cmd_view(args: argparse.Namespace) -> int:
    from safemotion.artifacts import load_artifact
    from safemotion.scenario import load_scenario
    from safemotion_app.outputs import check_out_file, locked_file
    from safemotion_app.report.view import write_view

    paths = [Path(p) for p in args.paths]
    files = collect(paths)
    if args.only:
        missing = [x for x in args.only if x not in files]
        if missing:
            raise SafemotionError(
                f"--only: no run {', '.join(map(repr, missing))}; runs: {', '.join(files)}"
            )
        files = {k: v for k, v in files.items() if k in args.only}
    first = next(iter(files.values()))
    scenario_file = Path(args.scenario) if args.scenario else _scenario_path(load_artifact(first))
    scenario = load_scenario(scenario_file)
    folder = paths[0] if paths[0].is_dir() else paths[0].parent
    out = check_out_file(Path(args.out) if args.out else folder / "view.html", suffix=".html")
    runs = {label: _load(scenario, f, args.force) for label, f in files.items()}
    with locked_file(out):
        path = write_view(scenario, runs, out, fps=args.fps, layout=args.layout)
    size = path.stat().st_size
    print(
        f"view: {path} ({size / 1e6:.2f} MB; {len(runs)} run(s): {', '.join(runs)}; "
        f"scenario {scenario_file})"
    )
    if size > 20e6:
        print(f"safemotion view: {path} is large ({size / 1e6:.0f} MB)", file=sys.stderr)
    return 0
