"""The comparison report's files: metrics.json against its schema, tidy metrics.csv,
report.md with every controller and figure (short real runs, no planner needed)."""

from __future__ import annotations

import csv
import json
from importlib import resources
from pathlib import Path

import jsonschema
import numpy as np
import pytest
import yaml

from safemotion.scenario import load_scenario_dict
from safemotion_app.compare import Comparison, Run
from safemotion_app.report.compare_figures import plot_cycle_times, plot_speed_and_mass
from safemotion_app.report.comparison import write_report

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "pick_place_iiwa.yaml"


@pytest.fixture(scope="module")
def short_comparison() -> Comparison:
    from qpctrl.local.scheme import run_local

    spec = yaml.safe_load(SCENARIO.read_text())
    spec["name"] = "short_pick"
    first = spec["task"]["sequence"][0]
    wp = spec["task"]["waypoints"]
    low = dict(wp[first])
    low["position"] = list(np.add(wp[first]["position"], [0.0, 0.0, -0.06]))
    wp["low"] = low
    spec["task"]["sequence"] = [first, "low"]
    sc = load_scenario_dict(spec, "short_pick.yaml")
    comp = Comparison(sc)
    for c in ("nominal", "smu"):
        log = run_local(sc, c)
        comp.runs[c] = Run.judge(sc, c, log)
    comp.lower_bound_s = 0.1
    return comp


def test_files_are_complete_and_valid(short_comparison: Comparison, tmp_path: Path) -> None:
    comp = short_comparison
    figs = [plot_cycle_times(comp, tmp_path), *plot_speed_and_mass(comp, tmp_path)]
    paths = write_report(comp, tmp_path, figs)
    data = json.loads(paths["json"].read_text())
    schema = json.loads(
        resources.files("safemotion.data").joinpath("comparison.schema.json").read_text()
    )
    jsonschema.validate(data, schema)
    assert set(data["controllers"]) == {"nominal", "smu"}
    assert data["controllers"]["smu"]["ratio_to_lower_bound"] == pytest.approx(
        data["controllers"]["smu"]["cycle_time_s"] / 0.1
    )
    rows = list(csv.DictReader(paths["csv"].open()))
    assert rows and set(rows[0]) == {"scenario", "controller", "metric", "value"}
    keys = {(r["controller"], r["metric"]) for r in rows}
    assert len(keys) == len(rows)  # tidy: one row per (controller, metric)
    assert ("smu", "cycle_time_s") in keys
    for r in rows:
        float(r["value"])
    md = paths["md"].read_text()
    for label in ("nominal", "smu"):
        assert f"| {label} |" in md
    for f in figs:
        assert f.name in md and f.stat().st_size > 5000
    assert sorted(p.suffix for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_csv_loads_in_pandas(short_comparison: Comparison, tmp_path: Path) -> None:
    pd = pytest.importorskip("pandas")
    paths = write_report(short_comparison, tmp_path, [])
    df = pd.read_csv(paths["csv"])
    assert list(df.columns) == ["scenario", "controller", "metric", "value"]
    assert df["value"].dtype.kind == "f"
    assert not df.duplicated(["controller", "metric"]).any()


def test_metrics_json_never_meets_a_non_finite_number() -> None:
    """A kinematic bound whose self-motion could not be traced records an unbounded safe speed
    (inf); metrics.json writes it as null instead of failing the whole comparison (seen on a
    new user's Panda task: compare ran for minutes, then json.dumps raised)."""
    import json

    import numpy as np

    from safemotion_app.report.comparison import finite_json

    data = {"lower_bound": {"v_safe_max_m_s": [[0.3, float("inf")], []]}, "x": np.float64("nan")}
    out = json.loads(json.dumps(finite_json(data), allow_nan=False))
    assert out == {"lower_bound": {"v_safe_max_m_s": [[0.3, None], []]}, "x": None}


def test_each_cycle_time_over_the_toppra_plans(
    short_comparison: Comparison, tmp_path: Path
) -> None:
    """``/ T_toppra``: every run's cycle time over the toppra plan's (here the nominal run
    stands in for the plan), '–' where there is none."""
    import dataclasses

    def column(md: str) -> dict[str, str]:
        rows = [r.strip("|").split(" | ") for r in md.splitlines() if r.startswith("| ")]
        head = [c.strip() for c in rows[0]]
        i = head.index("/ T_toppra")
        return {r[0].strip(): r[i].strip() for r in rows[1:] if len(r) == len(head)}

    runs = short_comparison.runs
    with_plan = dataclasses.replace(short_comparison, plans={"toppra": runs["nominal"]})
    cells = column(write_report(with_plan, tmp_path / "a", [])["md"].read_text())
    t_smu, t_nom = runs["smu"].metrics.cycle_time_s, runs["nominal"].metrics.cycle_time_s
    assert t_smu is not None and t_nom is not None
    assert float(cells["smu"]) == pytest.approx(t_smu / t_nom, abs=6e-4)  # 3 decimals shown
    assert float(cells["plan:toppra"]) == pytest.approx(1.0, abs=6e-4)
    cells = column(write_report(short_comparison, tmp_path / "b", [])["md"].read_text())
    assert cells["smu"] == "–"
