"""A new user's first steps: ``safemotion init``, ``check``'s view of the nominal path, and
``robots`` listing the example-robot-data arms."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from cli_run import run_cli

from safemotion.scenario import load_scenario

#: Fields a user must adapt, each marked ``# CHANGE`` on its line or the comment above it.
MARKED = ("q_home:", "curves:", "- name:", "waypoints:", "sequence:", "nominal_speed:")


def _marked(text: str, key: str) -> bool:
    """The first line starting with ``key`` is marked: ``CHANGE`` on it, or in a comment of
    the block just above it or just below it (within its comment lines)."""
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line.strip().startswith(key):
            if "# CHANGE" in line:
                return True
            above = [x for x in lines[max(0, i - 6) : i] if x.strip().startswith("#")]
            below = lines[i + 1 : i + 2]
            return any("# CHANGE" in x for x in above[-5:] + below)
    raise AssertionError(f"{key} not in the written scenario")


def test_init_demo_arm_then_check(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The README's first scenario: ``safemotion init demo_arm --robot panda && safemotion
    check demo_arm.yaml``, in the user's folder."""
    monkeypatch.chdir(tmp_path)
    code, out, err, _ = run_cli(capsys, "init", "demo_arm", "--robot", "panda")
    assert code == 0, err
    assert "demo_arm.yaml" in out
    code, out, err, _ = run_cli(capsys, "check", "demo_arm.yaml")
    assert code == 0, err
    assert "every waypoint reachable" in out and "no branch switch" in out
    assert "warning" not in err
    for name in ("above_pick", "pick", "above_place", "place"):
        assert f"  {name} " in out  # each waypoint's IK solution shown
    text = (tmp_path / "demo_arm.yaml").read_text()
    for key in MARKED:
        assert _marked(text, key), key
    # nothing but the scenario is left in the user's folder (no lock, no temporary file)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo_arm.yaml"]


@pytest.mark.parametrize(
    ("robot", "task", "n_joints"),
    [
        ("iiwa14", "pick-place", 7),
        ("xarm7", "pick-place", 7),
        ("kinova", "pick-place", 6),
        ("ur5_rcm", "trocar", 8),
        ("ur5", "trocar", 8),  # example-robot-data's UR5 with the shaft and wrist mounted
    ],
)
def test_init_writes_a_scenario_check_passes_clean(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], robot: str, task: str, n_joints: int
) -> None:
    target = tmp_path / "cell" / "my_task"
    code, out, err, _ = run_cli(capsys, "init", str(target), "--robot", robot, "--task", task)
    assert code == 0, err
    path = target.with_suffix(".yaml")
    code, out, err, _ = run_cli(capsys, "check", str(path), "--json")
    assert code == 0, err
    report = json.loads(out)
    assert report["ok"] and report["warnings"] == []
    assert report["n_joints"] == n_joints and report["trocar"] == (task == "trocar")
    assert set(report["waypoint_q"]) == set(report["waypoints"])
    sc = load_scenario(path)
    assert sc.name == "my_task"
    # every waypoint's IK solution within the joint limits, the task frame on the waypoint
    for name, q in report["waypoint_q"].items():
        q = np.asarray(q)
        assert np.all(q >= sc.robot.limits.q_min - 1e-6) and np.all(
            q <= sc.robot.limits.q_max + 1e-6
        )
        p, _ = sc.robot.frame_pose(q, sc.task_frame)
        assert np.linalg.norm(p - sc.waypoints[name].translation) < 1e-4  # rounded to 1e-6 rad
    text = path.read_text()
    for key in MARKED:
        assert _marked(text, key), key
    if robot in ("xarm7", "kinova", "ur5"):  # a URDF has no acceleration limits
        assert "a URDF has no acceleration limits" in text


def test_init_refuses_to_overwrite_and_names_the_valid_robots(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "first.yaml"
    target.write_text("mine\n")
    code, _, err, _ = run_cli(capsys, "init", str(target))
    assert code == 2 and "--force" in err
    assert target.read_text() == "mine\n"
    code, _, err, _ = run_cli(capsys, "init", str(tmp_path / "other"), "--robot", "kuka")
    assert code == 2 and "unknown robot 'kuka'" in err and "xarm7" in err and "iiwa14" in err
    code, _, err, _ = run_cli(capsys, "init", str(tmp_path / "Bad-Name"))
    assert code == 2 and "[a-z0-9_]+" in err
    code, _, err, _ = run_cli(capsys, "init", str(tmp_path / "t"), "--task", "trocar")
    assert code == 2 and "example_robot_data:panda" in err and "panda_rcm" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["first.yaml"]


KINOVA = """
name: kinova_branches
robot:
  example_robot_data: kinova
  q_home: [1.566236, 2.460495, 3.695667, 3.141593, 5.048013, -0.00459]
  limits: {{a_max: [10, 10, 10, 10, 10, 10]}}
curves:
  edge: {{type: energy_geometry, body: unconstrained_upper_arm_torso, geometry: edge}}
pois:
  - {{name: tip, frame: j2s6s200_end_effector, faces: [{{axis: [1, 0, 0], curve: edge}}]}}
task:
  frame: j2s6s200_end_effector
  waypoints:
    a: {{position: [0.55, -0.17, 0.43], rpy: [0, 1.570796, 0]}}
    b: {{position: {b}, rpy: [0, 1.570796, 0]}}
  sequence: [a, b, a]
  nominal_speed: 0.5
  nominal_acceleration: 2
"""


def test_check_warns_when_kinova_waypoints_lie_on_different_branches(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The Kinova j2s6s200 from its home seed: a waypoint behind the base is solved with the
    wrist flipped against the one in front; ``check`` passes (exit 0) but warns, naming the
    segment, the joints that jump and ``robot.q_home``. A waypoint beside the base, reached
    on the same branch, gives no warning."""
    flipped = tmp_path / "flipped.yaml"
    flipped.write_text(KINOVA.format(b="[-0.576, 0.0, 0.43]"))
    code, out, err, _ = run_cli(capsys, "check", str(flipped))
    assert code == 0
    warnings = [w for w in err.splitlines() if w.startswith("warning:")]
    assert len(warnings) == 1, err  # a -> b, and b -> a back along the same line
    w = warnings[0]
    assert "segment a->b (and back)" in w and "different branches" in w
    assert "j2s6s200_joint_5" in w and "robot.q_home" in w
    assert "  a  " in out and "  b  " in out  # both IK solutions shown
    code, out, _, _ = run_cli(capsys, "check", str(flipped), "--json")
    report = json.loads(out)
    assert code == 0 and report["ok"] and len(report["warnings"]) == 1
    qa, qb = (np.asarray(report["waypoint_q"][k]) for k in "ab")
    assert abs(qa[4] - qb[4]) > 1.0  # joint 5 on the other side: the wrist flipped

    beside = tmp_path / "beside.yaml"
    beside.write_text(KINOVA.format(b="[0.0, 0.576, 0.43]"))
    code, out, err, _ = run_cli(capsys, "check", str(beside), "--json")
    assert code == 0 and json.loads(out)["warnings"] == [], err


def test_robots_lists_the_example_robot_data_arms(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _, _ = run_cli(capsys, "robots", "--json")
    assert code == 0
    listing = json.loads(out)
    arms = {r["name"]: r for r in listing["example_robot_data_arms"]}
    assert set(arms) == set(listing["example_robot_data"])
    kinova, xarm = arms["kinova"], arms["xarm7"]
    assert kinova["n_joints"] == 6 and "j2s6s200" in kinova["description"]
    assert kinova["tcp_frame"] == "j2s6s200_end_effector" and kinova["tool_axis"] == "+x"
    assert xarm["n_joints"] == 7 and xarm["tcp_frame"] == "link_eef"
    assert xarm["tool_axis"] == "+z"
    assert np.allclose(xarm["gripper_down_rpy"], [math.pi, 0, 0], atol=1e-3)
    assert arms["panda"]["n_joints"] == 7  # fingers locked
    for r in arms.values():
        assert r["source"] == "example_robot_data" and r["limits"]["a_max"] is None
        assert len(r["limits"]["q_min"]) == r["n_joints"] == len(r["joints"])
    catalogue = {r["name"]: r for r in listing["robots"]}
    assert np.allclose(catalogue["iiwa14"]["gripper_down_rpy"], [math.pi, 0, math.pi], atol=1e-3)
    assert all(r["source"] == "catalogue" for r in catalogue.values())
    code, out, _, _ = run_cli(capsys, "robots")
    assert code == 0
    assert "example-robot-data arms" in out and "j2s6s200_end_effector" in out
    assert "safemotion init" in out


def test_plan_and_compare_warn_about_the_nominal_path_before_they_solve(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``plan`` and ``compare`` on the flipped Kinova task print check's warning before any
    solve (here the solves are replaced by ones that give up, so nothing is made)."""
    import planner.api
    import safemotion_app.compare
    from safemotion.exceptions import NoSolutionError

    def give_up(*_: object, **__: object) -> None:
        raise NoSolutionError("stopped by the test")

    monkeypatch.setattr(planner.api, "make_plan", give_up)
    monkeypatch.setattr(safemotion_app.compare, "run_comparison", give_up)
    flipped = tmp_path / "flipped.yaml"
    flipped.write_text(KINOVA.format(b="[-0.576, 0.0, 0.43]"))
    for argv in (
        ("plan", str(flipped), "--method", "toppra", "--out", str(tmp_path / "plan.npz")),
        ("compare", str(flipped), "--out", str(tmp_path / "results")),
    ):
        code, _, err, _ = run_cli(capsys, *argv)
        lines = err.splitlines()
        assert code == 1 and lines[0].startswith("warning: segment a->b (and back)"), err
        assert "robot.q_home" in lines[0] and "stopped by the test" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flipped.yaml"]  # nothing, no lock
