"""``compare``'s certificate: left out with ``--no-certificate``, cached by fingerprint in the
output folder, and its phases announced on stderr with the problem they belong to.

One short segment at 6 nodes (the planner tests' small task): real OCP solves and tracking.
"""

from __future__ import annotations

import copy
import json
from importlib import resources
from pathlib import Path
from typing import Any

import jsonschema
import pytest
import yaml

from safemotion.scenario import Scenario, load_scenario_dict
from safemotion_app.compare import run_comparison
from safemotion_app.report.artifacts import save_artifacts
from safemotion_app.report.comparison import write_report

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "pick_place_iiwa.yaml"


def _small_task() -> Scenario:
    data = copy.deepcopy(yaml.safe_load(SCENARIO.read_text()))
    data["name"] = "small_certificate"
    data["task"]["waypoints"][2]["position"] = [0.55, -0.25, 0.33]  # 0.12 m below 1
    data["task"]["sequence"] = [1, 2]
    data["planner"] = {"nodes_per_segment": 6, "multistart": 1, "max_iter": 300}
    return load_scenario_dict(data, "small_certificate.yaml")


@pytest.fixture(scope="module")
def small() -> Scenario:
    return _small_task()


def _schema() -> dict[str, Any]:
    text = resources.files("safemotion.data").joinpath("comparison.schema.json").read_text()
    return json.loads(text)


def _never(*_: Any, **__: Any) -> Any:
    raise AssertionError("the cached certificate must be reused, not solved again")


def test_no_certificate_plans_and_tracks_only(small: Scenario, tmp_path: Path) -> None:
    from safemotion_app.readme import planner_table, results_table

    comp = run_comparison(small, quiet=True, controllers=("ocp+qp",), certificate=False)
    assert comp.certificate == "not computed" and not comp.failures
    assert "ocp+qp" in comp.runs and set(comp.plans) == {"ocp"}  # no no-safety plan
    assert comp.lower_bound is None and comp.lower_bound_s is None
    assert comp.discretisation is None
    assert any("--no-certificate" in n for n in comp.notes)
    paths = write_report(comp, tmp_path, [])
    data = json.loads(paths["json"].read_text())
    jsonschema.validate(data, _schema())
    assert data["certificate"] == "not computed"
    assert data["lower_bound_s"] is None and data["discretisation"] is None
    assert data["controllers"]["ocp+qp"]["ratio_to_lower_bound"] is None
    assert "Lower bound of the cycle time: not computed" in paths["md"].read_text()
    # the README's generated tables read such a metrics.json: the bound's cells stay empty
    row = planner_table({small.name: data}).splitlines()[-1]
    assert row.startswith(f"| `{small.name}` |") and "–, –, –, –" in row
    assert results_table({small.name: data}).splitlines()[-1].endswith("| – s |")


def test_certificate_is_cached_by_fingerprint(
    small: Scenario,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    import planner.api
    import safemotion_app.codecache
    from safemotion_app.certificate import FILE, certificate_key, load_certificate

    out = tmp_path / "cmp"
    out.mkdir()
    first = run_comparison(small, quiet=False, controllers=("ocp+qp",), plan_dir=out)
    err = capsys.readouterr().err
    assert first.certificate == "computed" and not first.failures, first.notes
    assert first.lower_bound is not None and first.discretisation is not None
    # every phase says what it is doing, the OCP's lines which problem they belong to
    for line in (
        "[bound (a)] kinematic safety bound",
        "[bound (c)] segment 1->2 without safety",
        "[bound (c)] segment 1->2: ",
        "[bound (d)] segment 1->2 with safety",
        "[ocp] bound (d) segment 1->2: start",
        "[discretisation] the OCP at N = 12",
        "discretisation N=12: T = ",
    ):
        assert line in err, (line, err)
    assert "[ocp] start" not in err  # no line without its problem
    save_artifacts(first, out)
    cached = json.loads((out / FILE).read_text())
    assert cached["key"]["scenario_sha256"] == small.hash

    # the second run solves neither the bound nor the cycle at 2N again
    monkeypatch.setattr(planner.api, "lower_bound", _never)
    monkeypatch.setattr(planner.api, "discretisation_error", _never)
    monkeypatch.setattr(planner.api, "make_plan", _never)  # the plans are reused too
    monkeypatch.setattr(safemotion_app.codecache, "compile_ahead", _never)  # nothing to compile
    second = run_comparison(small, quiet=True, controllers=("ocp+qp",), plan_dir=out)
    assert second.certificate == "reused" and not second.failures, second.notes
    assert second.lower_bound is not None and first.lower_bound is not None
    # read back from JSON: the same numbers (a float's JSON text round-trips; 1e-12 relative)
    b1, b2 = first.lower_bound.to_json(), second.lower_bound.to_json()
    for part in ("a_kinematic_s", "b_nosafety_s", "c_separated_s", "d_separated_safe_s"):
        assert b2[part] == pytest.approx(b1[part], rel=1e-12), part
    assert b2["s_segments_s"] == pytest.approx(b1["s_segments_s"], rel=1e-12)
    assert second.lower_bound_s == pytest.approx(first.lower_bound_s, rel=1e-12)
    assert second.discretisation is not None and first.discretisation is not None
    T2 = first.discretisation["T_refined_s"]
    assert second.discretisation["T_refined_s"] == pytest.approx(T2, rel=1e-12)
    assert any("reused from" in n for n in second.notes)
    jsonschema.validate(json.loads(json.dumps(second.as_json())), _schema())

    # another plan, other planner options or another scenario file: not reused
    key = certificate_key(small, first.plans["ocp"].artifact)  # type: ignore[arg-type]
    assert load_certificate(out / FILE, key) is not None
    for field, value in (
        ("ocp_plan_sha256", "0" * 64),
        ("scenario_sha256", "1" * 64),
        ("planner_fingerprint", "2" * 64),
    ):
        assert load_certificate(out / FILE, {**key, field: value}) is None
    other = small.with_planner(nodes_per_segment=7)
    other_key = certificate_key(other, first.plans["ocp"].artifact)  # type: ignore[arg-type]
    assert load_certificate(out / FILE, other_key) is None
    (out / FILE).write_text("{ not json")
    assert load_certificate(out / FILE, key) is None


def test_the_command_line_flag_reaches_the_comparison(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import safemotion_app.compare
    from safemotion_app.cli import main

    seen: list[bool] = []

    def run_comparison(scenario: Any, **kw: Any) -> Any:
        seen.append(kw["certificate"])
        raise KeyboardInterrupt  # stop there: nothing else runs, nothing is written

    monkeypatch.setattr(safemotion_app.compare, "run_comparison", run_comparison)
    for extra, expected in (([], True), (["--no-certificate"], False)):
        out = tmp_path / f"cmp{len(seen)}"
        assert main(["compare", str(SCENARIO), "--out", str(out), *extra]) == 130
        assert seen[-1] is expected
    capsys.readouterr()
