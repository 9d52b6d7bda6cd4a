"""The documentation site: it builds with ``mkdocs build --strict`` (no broken link or
reference), and its generated pages follow the code: every command and option of the parsers,
every field of the scenario schema (with a description, and a range for every number), the
committed results and the benchmark JSON."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from safemotion_app import docsite

ROOT = Path(__file__).resolve().parents[1]


def test_the_site_builds_strictly(tmp_path: Path) -> None:
    pytest.importorskip("mkdocs", reason="the docs extra is not installed (make venv has it)")
    pytest.importorskip("mkdocstrings")
    site = tmp_path / "site"
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    run = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-4000:]
    cli = (site / "reference" / "cli" / "index.html").read_text()
    assert "safemotion plan" in cli and "--control-margin" in cli
    ref = (site / "reference" / "scenario" / "index.html").read_text()
    assert "task.nominal_speed" in ref and "robot.q_home" in ref
    assert (site / "results" / "index.html").is_file()
    assert (site / "api" / "kernel" / "index.html").is_file()
    assert list((site / "studies").rglob("*.png")), "the studies' figures are not in the site"


def test_every_scenario_field_is_documented() -> None:
    missing, stale = docsite.undocumented_fields()
    assert not missing, f"add these fields to safemotion/scenario/fields.py: {missing}"
    assert not stale, f"safemotion/scenario/fields.py names fields the schema has not: {stale}"


#: Numbers whose range is not the schema's to state: per-name or per-joint ranges checked
#: against the robot (params, shaft, locked joints, q_home within the joint limits) and a
#: rotation's entries (checked as a matrix).
RANGE_ELSEWHERE = {
    "robot.shaft",
    "robot.lock_joints",
    "robot.params",
    "robot.q_home",
    "task.waypoints.rotation",
}


def test_every_number_of_the_reference_has_its_range() -> None:
    fields = {f["path"]: f for f in docsite.schema_fields()}
    numeric = {p for p, f in fields.items() if "number" in f["type"] or "integer" in f["type"]}
    without = {p for p in numeric if not fields[p]["range"]}
    assert without == RANGE_ELSEWHERE
    assert fields["task.nominal_speed"]["range"] == "[0.0001, 10]"
    assert fields["task.nominal_speed"]["unit"] == "m/s"
    assert fields["planner.control_margin"]["range"] == "[0, 1)"
    assert fields["controller.rcm.ee_gain"]["range"] == "(0, 10000]"
    assert fields["planner.nodes_per_segment"]["default"] == 20


def test_the_scenario_reference_says_what_q_home_and_nominal_speed_do() -> None:
    ref = docsite.scenario_reference()
    row = next(line for line in ref.splitlines() if line.startswith("| `robot.q_home` |"))
    assert "seed" in row and "inverse kinematics" in row
    row = next(line for line in ref.splitlines() if line.startswith("| `task.nominal_speed` |"))
    assert "local scheme" in row and "not limit the planners" in row
    assert "undocumented" not in ref


def test_the_cli_reference_lists_every_command_and_option() -> None:
    from safemotion_app.cli import build_parser

    page = docsite.cli_reference()
    subs = docsite._subcommands(build_parser())
    assert len(subs) >= 10
    for name, _, sub in subs:
        assert f"\n## {name}\n" in page, name
        for action in sub._actions:
            for option in action.option_strings:
                if option not in ("-h", "--help"):
                    assert f"`{option}`" in page, (name, option)


def test_a_new_option_appears_without_editing_a_page(monkeypatch: pytest.MonkeyPatch) -> None:
    from safemotion_app import cli

    real = cli.build_parser

    def with_an_option() -> argparse.ArgumentParser:
        parser = real()
        for name, _, sub in docsite._subcommands(parser):
            if name == "check":
                sub.add_argument("--strictness", type=float, default=0.5, help="a new option")
        return parser

    monkeypatch.setattr(cli, "build_parser", with_an_option)
    page = docsite.cli_reference()
    assert "| `--strictness` `STRICTNESS` | a new option; default `0.5` |" in page


def test_the_benchmark_page_says_when_there_is_none(tmp_path: Path) -> None:
    assert "No benchmark results" in docsite.benchmarks_page(tmp_path)
    out = tmp_path / "bench" / "out"
    out.mkdir(parents=True)
    record = {"median_us": 51.25, "p95_us": 60.0, "p99_us": 70.0, "repeats": 1000}
    payload = {"benchmark": "wbc", "machine": {"cpus": 2}, "results": {"iiwa": {"step": record}}}
    (out / "wbc.json").write_text(json.dumps(payload))
    page = docsite.benchmarks_page(tmp_path)
    assert "No benchmark results" not in page
    assert "| iiwa.step | 51.2 | 60.0 | 70.0 | 1000 |" in page
    runs = [{"scenario": "pick_place_iiwa", "T_s": 4.5, "iterations": [90, 100]}, {"T_s": 3.9}]
    (out / "planner.json").write_text(json.dumps({"benchmark": "planner", "results": runs}))
    page = docsite.benchmarks_page(tmp_path)
    assert "| `[pick_place_iiwa].T_s` | 4.5 |" in page
    assert "| `[pick_place_iiwa].iterations` | [90, 100] |" in page
    assert "| `[1].T_s` | 3.9 |" in page


def test_the_results_page_is_the_committed_results() -> None:
    from safemotion_app import readme

    page = docsite.results_page()
    results = readme.load_results()
    assert readme.results_table(results) in page
    assert readme.planner_table(results) in page
    assert "## The papers' claims" in page


@pytest.mark.parametrize("package", ["safemotion", "planner", "qpctrl", "safemotion_app"])
def test_every_module_is_in_the_api_reference(package: str) -> None:
    """The API pages list every public module found by importing the package's tree, so a new
    module is documented without editing a page."""
    import importlib
    import pkgutil

    pkg = importlib.import_module(package)
    walked = {package} | {
        name
        for _, name, _ in pkgutil.walk_packages(pkg.__path__, package + ".")
        if not any(part.startswith("_") for part in name.split("."))
    }
    (page,) = [docsite.api_page(p, t, i) for _, p, t, i in docsite.API_PAGES if p == package]
    listed = {line.removeprefix("::: ") for line in page.splitlines() if line.startswith(":::")}
    assert listed == walked


def test_every_field_of_the_reference_has_an_example() -> None:
    """Every leaf field shows an example: from a shipped scenario, its description or its
    default (a waypoint's position comes from a scenario's waypoint, under its own name)."""
    fields = {f["path"] for f in docsite.schema_fields()}
    blocks = {p for p in fields if any(q.startswith(p + ".") for q in fields)}
    rows = {
        line.split("`")[1]: line
        for line in docsite.scenario_reference().splitlines()
        if line.startswith("| `")
    }
    assert set(rows) == fields
    without = {p for p, row in rows.items() if p not in blocks and row.endswith("| – |")}
    assert not without
    import yaml

    example = rows["task.waypoints.position"].rsplit("|", 2)[1].strip().strip("`")
    position = yaml.safe_load(example)
    assert len(position) == 3 and all(isinstance(x, float | int) for x in position)


def test_the_readme_is_short_and_its_links_resolve() -> None:
    """The README is the front door (at most 400 lines); every relative link or picture in it
    names a file of the checkout (the site's pages are checked by the strict build)."""
    import re

    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 400
    targets = re.findall(r"\]\(([^)#\s]+)", text)
    assert targets
    local = [t for t in targets if "://" not in t]
    assert [t for t in local if not (ROOT / t).exists()] == []


def test_the_claims_page_gives_the_committed_verdicts() -> None:
    """docs/claims.md summarises each claim in words; its verdict is the committed one."""
    import re

    records = json.loads((ROOT / "results" / "claims" / "claims.json").read_text())["claims"]
    text = (ROOT / "docs" / "claims.md").read_text()
    items = dict(re.findall(r"^(\d+)\. (.*?)(?=^\d+\. |\Z)", text, re.M | re.S))
    assert sorted(map(int, items)) == sorted(r["id"] for r in records)
    for r in records:
        said = re.findall(
            r"\*\*(reproduced|not reproduced|not checked here)\*\*", items[str(r["id"])]
        )
        assert said == [r["verdict"]], (r["id"], said, r["verdict"])
