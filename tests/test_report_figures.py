"""Reports and figures: the report's violation columns (every kind, per controller),
Fig. 5's segment boundaries from each run's own segments, deadline misses of the controller
step, and no RuntimeWarning from the safety curves at m = 0. Small fake Logs or committed
data; each test well under 5 s."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from safemotion.artifacts import Log, Plan, Segment
from safemotion.scenario import load_scenario
from safemotion_app.compare import _controller_timing
from safemotion_app.report.comparison import _violation_table, violation_cell
from safemotion_app.report.console import console_table

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "pick_place_iiwa.yaml"


def _block(samples: int, joint: str | None = None, excess: float = 0.0) -> dict[str, Any]:
    return {
        "samples": samples,
        "max_excess": excess,
        "max_excess_joint": joint,
        "max_excess_time_s": 1.0 if samples else None,
        "first_time_s": 0.5 if samples else None,
        "joints": [joint] if joint else [],
    }


def _data() -> dict[str, Any]:
    log_like = {
        "verdict": "limit violations",
        "cycle_time_s": 5.0,
        "unsafe_samples": 0,
        "max_speed_ratio": 0.95,
        "limit_violations": {
            "position": _block(3, "joint2", 0.01),
            "velocity": _block(87, "joint7", 0.12),
            "acceleration": None,
            "torque": _block(5, "joint4", 2.5),
        },
        "deadline_misses": {"count": 4, "steps": 5000, "period_us": 1000.0},
    }
    plan_like = {
        "verdict": "safe",
        "cycle_time_s": 4.9,
        "unsafe_samples": 0,
        "max_speed_ratio": 0.931,
        "limit_violations": {k: _block(0) for k in ("position", "velocity", "acceleration")}
        | {"torque": _block(2, "joint1", 0.3)},
    }
    return {
        "lower_bound_s": 4.0,
        "controllers": {"ocp+qp": log_like, "plan:ocp": plan_like},
    }


def test_report_has_every_violation_kind_per_controller() -> None:
    lines = _violation_table(_data())
    header = next(line for line in lines if line.startswith("| controller |"))
    for kind in ("position", "velocity", "acceleration", "torque", "deadline misses"):
        assert kind in header
    row = next(line for line in lines if line.startswith("| ocp+qp |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells == [
        "ocp+qp",
        "limit violations",
        "3 (joint2 +0.01)",
        "87 (joint7 +0.12)",
        "n/a",
        "5 (joint4 +2.5)",
        "4 / 5000 (> 1000 µs)",
    ]
    plan_row = next(line for line in lines if line.startswith("| plan:ocp |"))
    assert [c.strip() for c in plan_row.strip("|").split("|")][2:] == [
        "0",
        "0",
        "0",
        "2 (joint1 +0.3)",
        "–",
    ]


def test_console_table_has_every_violation_kind() -> None:
    from types import SimpleNamespace

    data = _data()
    comp = SimpleNamespace(
        lower_bound_s=data["lower_bound_s"], controllers_json=lambda: data["controllers"]
    )
    text = console_table(comp)  # type: ignore[arg-type]
    head, ocp, plan = text.splitlines()[:3]
    assert head.split()[-5:] == ["pos", "vel", "acc", "tau", "deadline"]
    assert ocp.split()[-5:] == ["3@joint2", "87@joint7", "n/a", "5@joint4", "4"]
    assert plan.split()[-5:] == ["0", "0", "0", "2@joint1", "-"]
    assert violation_cell(None) == "n/a" and violation_cell(_block(0)) == "0"


def test_report_md_from_committed_data_has_the_violation_section(tmp_path: Path) -> None:
    from safemotion_app.compare import Comparison, Run
    from safemotion_app.report.comparison import write_report

    sc = load_scenario(ROOT / "scenarios" / "linear_axis_iiwa.yaml")
    res = ROOT / "results" / "linear_axis_iiwa"
    plan = Plan.load(res / "plan_toppra.npz")
    comp = Comparison(sc)
    comp.plans["toppra"] = Run.judge(sc, "plan:toppra", plan)
    md = write_report(comp, tmp_path, [])["md"].read_text()
    section = md.split("## Violations", 1)[1].split("\n## ", 1)[0]
    assert "| position | velocity | acceleration | torque | deadline misses |" in section
    assert "| plan:toppra | safe | 0 | 0 | 0 | 0 | – |" in section


def _fake_log(sc: Any, times: list[float], step_us: np.ndarray | None = None) -> Log:
    """A robot resting at the first waypoint's configuration, with the scenario's first
    two segments at the given boundaries [s]."""
    q0 = sc.waypoint_configuration(sc.sequence[0])
    t = np.arange(0.0, times[-1] + 1e-9, 1e-3)
    n = sc.robot.n
    segs = [
        Segment.between(sc.sequence[i], sc.sequence[i + 1], times[i], times[i + 1])
        for i in range(len(times) - 1)
    ]
    return Log(
        t=t,
        q=np.tile(q0, (len(t), 1)),
        qd=np.zeros((len(t), n)),
        tau=np.zeros((len(t), n)),
        joint_names=list(sc.robot.joint_names),
        segments=segs,
        meta={"sim_options": {"dt": 1e-3}},
        controller_step_us=step_us,
    )


def test_fig5_segment_boundaries_come_from_each_runs_own_segments(tmp_path: Path) -> None:
    from safemotion_app.report.local_figures import fig5_figure, segment_marks
    from safemotion_app.report.style import save_png

    sc = load_scenario(SCENARIO)
    logs = {"nominal": _fake_log(sc, [0.0, 0.2, 0.3]), "ocp+qp": _fake_log(sc, [0.0, 0.1, 0.25])}
    marks = segment_marks(logs)
    assert [m[1] for m in marks["nominal"]] == [0.0, 0.2]
    assert [m[1] for m in marks["ocp+qp"]] == [0.0, 0.1]
    fig = fig5_figure(sc, logs)
    drawn: dict[str, dict[str, float]] = {}
    for ax in fig.axes:
        for line in ax.get_lines():
            gid = line.get_gid() or ""
            if gid.startswith("segment|"):
                _, label, name = gid.split("|")
                drawn.setdefault(label, {})[name] = float(line.get_xdata()[0])
    out = save_png(fig, tmp_path / "fig5.png")  # what plot_fig5 writes
    for label, log in logs.items():
        assert drawn[label] == {seg.name: seg.t0 for seg in log.segments}
    assert drawn["nominal"] != drawn["ocp+qp"]
    assert out.stat().st_size > 5000


def test_deadline_misses_are_counted_against_the_control_period() -> None:
    sc = load_scenario(SCENARIO)
    us = np.full(301, 200.0)
    us[[3, 50, 51]] = [1000.5, 4276.0, 1500.0]
    us[100] = 1000.0  # exactly the period: not a miss
    timing = _controller_timing(_fake_log(sc, [0.0, 0.2, 0.3], step_us=us))
    assert timing["deadline_misses"] == {"count": 3, "steps": 301, "period_us": 1000.0}
    assert timing["controller_step_us"]["max"] == 4276.0


def test_format_step_time_reports_deadline_misses() -> None:
    from safemotion_app.report.console import format_step_time

    text = format_step_time(
        {
            "controller_step_us": {"median": 215.0, "p99": 396.0},
            "deadline_misses": {"count": 3, "steps": 5012, "period_us": 1000.0},
        }
    )
    assert "3 of 5012 steps over the 1000 us period" in text


def test_curves_do_not_warn_at_zero_mass_and_keep_their_values() -> None:
    from safemotion.safety.curves import builtin_curve, builtin_curve_names

    for name in builtin_curve_names():
        curve = builtin_curve(name)
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            at_zero = curve(0.0)
            arr = curve(np.array([0.0, 1.0, 5.0]))
            res = curve.speed_residual(np.array([0.0, 0.01]), np.array([0.0, 0.002]))
        assert at_zero == np.inf or np.isfinite(at_zero)
        assert arr[0] == at_zero
        assert arr[1:] == pytest.approx([curve(1.0), curve(5.0)])
        assert np.all(np.isfinite(res))


def test_mass_axis_is_clipped_only_for_a_spike() -> None:
    from safemotion_app.report.compare_figures import MASS_CLIP_FACTOR, mass_axis_top

    rng = np.random.default_rng(0)
    useful = rng.uniform(5.0, 15.0, 2000)
    assert mass_axis_top(useful) is None
    spiked = np.concatenate([useful, [730.0, np.nan]])
    top = mass_axis_top(spiked)
    assert top is not None
    assert top == pytest.approx(MASS_CLIP_FACTOR * np.percentile(spiked[:-1], 99))
    assert 15.0 < top < 730.0


def test_fig2b_is_drawn_at_the_pick_pose() -> None:
    from safemotion.selfmotion import pick_pose

    sc = load_scenario(SCENARIO)
    wp, seg = pick_pose(sc)
    # the README's pick pose: the low end of the first downward segment (1->2, z = 0.15 m)
    assert sc.segment_names()[seg] == f"{sc.sequence[seg]}->{wp}"
    assert sc.segment_direction(seg)[2] < -0.5
    assert sc.waypoints[wp].translation[2] == pytest.approx(0.15)


def test_cycle_time_bars_carry_their_values(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from types import SimpleNamespace

    import safemotion_app.report.compare_figures as report

    sc = load_scenario(SCENARIO)
    runs = {
        "smu": SimpleNamespace(metrics=SimpleNamespace(cycle_time_s=8.088, unsafe_samples=0)),
        "ocp+qp": SimpleNamespace(metrics=SimpleNamespace(cycle_time_s=5.012, unsafe_samples=0)),
    }
    comp = SimpleNamespace(scenario=sc, runs=runs, lower_bound_s=4.38)
    texts: list[str] = []
    save = report.save_png

    def keep(fig: Any, out: Path) -> Path:
        texts.extend(t.get_text() for ax in fig.axes for t in ax.texts)
        return save(fig, out)

    monkeypatch.setattr(report, "save_png", keep)
    report.plot_cycle_times(comp, tmp_path)  # type: ignore[arg-type]
    assert texts == ["8.088 s", "5.012 s"]


def test_active_limits_say_which_poi_binds_with_several_pois() -> None:
    """rcm_panda has two POIs: the table gives S per POI, and their maximum is the checker's
    segment safety utilisation (the old single "S", committed metrics.json of the same plan)."""
    import json
    from types import SimpleNamespace

    from safemotion.metrics import series
    from safemotion_app.compare import Comparison
    from safemotion_app.report.comparison import _utilisation_table, poi_segment_ratios

    sc = load_scenario(ROOT / "scenarios" / "rcm_panda.yaml")
    res = ROOT / "results" / "rcm_panda"
    plan = Plan.load(res / "plan_ocp.npz")
    m = json.loads((res / "metrics.json").read_text())["controllers"]["plan:ocp"]
    comp = Comparison(sc)
    s = series(sc, plan)
    comp.plans["ocp"] = SimpleNamespace(artifact=plan, series=s)  # type: ignore[assignment]
    per_poi = poi_segment_ratios(s, m["segments"])
    for seg in m["segments"]:
        assert set(per_poi[seg["name"]]) == {p.name for p in sc.pois}
        # the committed utilisation is one machine's checker run: the same plan judged here
        # differs at rounding level (about 1e-15 relative); 1e-6 is far above that
        committed = seg["utilisation"]["safety"]
        assert max(per_poi[seg["name"]].values()) == pytest.approx(committed, rel=1e-6)
    lines = _utilisation_table({"controllers": {"plan:ocp": m}}, sc.segment_names(), comp)
    row = next(line for line in lines if line.startswith("| plan:ocp |"))
    cells = [c.strip() for c in row.strip("|").split("|")][1:]
    assert len(cells) == len(sc.segments)
    for cell in cells:
        assert "S[tool_tip]" in cell and "S[elbow]" in cell and "S " not in cell
