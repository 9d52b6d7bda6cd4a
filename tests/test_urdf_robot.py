"""Robots described in the scenario file: ``robot: {urdf: ...}`` and
``robot: {example_robot_data: ...}``, built with no case of their own in the code.

The robots here are outside the catalogue: ``tests/data/arm7.urdf`` (a hand-written 7-joint
arm: a joint about a negative axis, a continuous joint, a rotated inertia, a massless flange)
and example-robot-data's UR10 with the trocar robots' shaft and wrist, its Kinova (continuous
joints), Z1 (a fixed joint named like a link, a gripper locked) and Panda (a mimic finger,
locked). The three backends agree on them, the command line runs them end to end, and
malformed URDFs exit 2 naming the element and writing nothing.
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest
import yaml
from cli_run import run_cli
from test_backends import test_rnea_matches_mass_matrix_and_bias, test_three_backends_agree

from safemotion.artifacts import load_artifact
from safemotion.exceptions import ScenarioError, UrdfError
from safemotion.mj import dof_indices, full_mass_matrix
from safemotion.model import RobotModel
from safemotion.reflected_mass import ReflectedMass, reflected_mass_expr
from safemotion.robots.urdf import (
    EXAMPLE_ROBOT_DATA,
    TcpMount,
    Tool,
    UrdfOptions,
    build_example_robot_data,
    build_urdf_robot,
)
from safemotion.scenario import load_scenario, load_scenario_dict
from safemotion_app.report.view import robot_visuals

ROOT = Path(__file__).resolve().parents[1]
ARM7 = ROOT / "tests" / "data" / "arm7.urdf"
EXAMPLE = ROOT / "docs" / "examples" / "urdf_arm.yaml"
A7 = [8.0, 8.0, 10.0, 10.0, 12.0, 12.0, 15.0]  # a_max of arm7 [rad/s²]
WRIST_A = [20.0, 20.0]

_ROBOTS: dict[str, RobotModel] = {}


def _arm7(**changes: Any) -> RobotModel:
    opts = dict(tcp=TcpMount(frame="flange"), tool=Tool(0.5, 0.1), a_max=A7)
    opts.update(changes)
    return build_urdf_robot(ARM7, UrdfOptions(**opts))  # type: ignore[arg-type]


def _robot(key: str) -> RobotModel:
    """The robots of the cross-backend test, built once."""
    if key not in _ROBOTS:
        builders: dict[str, Callable[[], RobotModel]] = {
            "arm7+tool": lambda: _arm7(),
            "arm7+offset_tcp+tool+shaft": lambda: _arm7(
                tcp=TcpMount(link="link7", offset=(0.0, 0.01, 0.05), rpy=(0.1, 0.0, 0.2), name="m"),
                tool=Tool(0.4, 0.08, com=(0.01, 0.0, 0.03), radius=0.03),
                shaft={"shaft_length": 0.3},
                a_max=A7 + WRIST_A,
            ),
            "ur10+shaft": lambda: build_example_robot_data(
                "ur10", UrdfOptions(shaft={}, a_max=[8.0] * 6 + WRIST_A)
            ),
            "kinova": lambda: build_example_robot_data("kinova", UrdfOptions(a_max=[5.0] * 6)),
            "z1": lambda: build_example_robot_data(
                "z1", UrdfOptions(lock_joints={"jointGripper": None}, a_max=[10.0] * 6)
            ),
            "panda": lambda: build_example_robot_data(
                "panda",
                UrdfOptions(
                    lock_joints={"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02},
                    a_max=[10.0] * 7,
                ),
            ),
        }
        _ROBOTS[key] = builders[key]()
    return _ROBOTS[key]


ROBOT_KEYS = ["arm7+tool", "arm7+offset_tcp+tool+shaft", "ur10+shaft", "kinova", "z1", "panda"]


# ------------------------------------------------------------------------------ backends


@pytest.mark.parametrize("key", ROBOT_KEYS)
def test_three_backends_agree_on_urdf_robots(key: str) -> None:
    """Frames, Jacobians, mass matrix and bias forces (the catalogue's test), RNEA."""
    robot = _robot(key)
    test_three_backends_agree(robot)
    test_rnea_matches_mass_matrix_and_bias(robot)


@pytest.mark.parametrize("key", ["arm7+tool", "arm7+offset_tcp+tool+shaft", "ur10+shaft"])
def test_reflected_mass_agrees_across_backends(key: str) -> None:
    """m_u = (uᵀ Jv M⁻¹ Jvᵀ u)⁻¹ at the TCP: pinocchio, CasADi and MuJoCo's M and site Jacobian."""
    robot = _robot(key)
    m = robot.mujoco_model()
    d = mujoco.MjData(m)
    qadr, dadr = dof_indices(m, robot.joint_names)
    rm = ReflectedMass(robot)
    sid = m.site(robot.tcp_frame).id
    rng = np.random.default_rng(17)
    for _ in range(10):
        q = robot.random_configuration(rng, margin=0.1)
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        d.qpos[qadr] = q
        mujoco.mj_forward(m, d)
        jp = np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jp, None, sid)
        Jv = jp[:, dadr]
        M = full_mass_matrix(m, d)[np.ix_(dadr, dadr)]
        m_mujoco = 1.0 / float(u @ Jv @ np.linalg.solve(M, Jv.T) @ u)
        m_pin = rm.mass(q, robot.tcp_frame, u)
        m_casadi = float(reflected_mass_expr(robot, q, robot.tcp_frame, u))
        assert m_pin == pytest.approx(m_mujoco, rel=1e-9)
        assert m_casadi == pytest.approx(m_pin, rel=1e-9)


# ----------------------------------------------------------------------------- building


def test_urdf_read_as_written() -> None:
    """Limits from the URDF (the continuous joint over its <limit> range), joint kinds, the
    unaligned axis, the tool's mass on the last link, TCP at the tool's tip."""
    robot = _robot("arm7+tool")
    assert robot.name == "urdf:arm7" and robot.n == 7 and robot.tcp_frame == "tcp"
    assert robot.joint_names == [f"joint{i}" for i in range(1, 8)]
    np.testing.assert_allclose(robot.limits.q_max, [2.9, 2.0, 2.9, 2.0, 2.9, 2.0, 3.05])
    np.testing.assert_allclose(robot.limits.v_max, [1.7, 1.7, 2.0, 2.0, 2.5, 2.5, 3.0])
    np.testing.assert_allclose(robot.limits.tau_max, [160, 160, 90, 90, 40, 40, 20])
    np.testing.assert_allclose(robot.limits.a_max, A7)
    assert robot.model.joints[4].shortname() == "JointModelRevoluteUnaligned"
    assert robot.model.inertias[7].mass == pytest.approx(0.3 + 0.5)
    assert robot.params == {"tool_mass": 0.5, "tool_length": 0.1, "tool_radius": 0.04}
    q = np.zeros(7)
    p_flange, R = robot.frame_pose(q, "flange")
    p_tcp, _ = robot.frame_pose(q, "tcp")
    np.testing.assert_allclose(p_flange, [0, 0, 1.305], atol=1e-12)
    np.testing.assert_allclose(p_tcp - p_flange, R @ [0, 0, 0.1], atol=1e-12)
    assert robot.source_sha256 == hashlib.sha256(ARM7.read_bytes()).hexdigest()
    assert robot.urdf_path == ARM7.resolve()


def test_new_tcp_frame_at_an_offset_from_a_link() -> None:
    robot = _arm7(
        tcp=TcpMount(link="link7", offset=(0.0, 0.0, 0.2), rpy=(np.pi, 0.0, 0.0)), tool=None
    )
    assert robot.tcp_frame == "tcp"
    p7, R7 = robot.frame_pose(robot.q_home, "link7")
    p, R = robot.frame_pose(robot.q_home, "tcp")
    np.testing.assert_allclose(p, p7 + R7 @ [0, 0, 0.2], atol=1e-12)
    np.testing.assert_allclose(R7.T @ R, np.diag([1.0, -1.0, -1.0]), atol=1e-12)


def test_shaft_adds_the_trocar_robots_wrist_on_any_arm() -> None:
    robot = _robot("ur10+shaft")
    assert robot.n == 8 and robot.joint_names[-2:] == ["wrist_q7", "wrist_q8"]
    assert robot.tcp_frame == "ee" and {"shaft", "wrist", "ee"} <= set(robot.extra_frames)
    q = robot.q_home
    shaft = robot.frame_pose(q, "shaft")[0]
    wrist = robot.frame_pose(q, "wrist")[0]
    assert np.linalg.norm(wrist - shaft) == pytest.approx(0.40)  # SHAFT_AND_WRIST default
    np.testing.assert_allclose(robot.limits.q_max[-2:], [1.5708, 1.5708])
    # the UR10's own limits, from its URDF
    np.testing.assert_allclose(robot.limits.v_max[:6], [2.16, 2.16, 3.15, 3.2, 3.2, 3.2])
    np.testing.assert_allclose(robot.limits.tau_max[:6], [330, 330, 150, 54, 54, 54])


def test_lock_joints_list_and_mapping() -> None:
    z1 = _robot("z1")
    assert "jointGripper" not in z1.joint_names and z1.n == 6
    panda = _robot("panda")
    assert panda.n == 7 and not any("finger" in j for j in panda.joint_names)
    # the SRDF reference posture of the arm
    np.testing.assert_allclose(panda.q_home[[1, 3]], [-0.785398, -2.35619])


def test_every_example_robot_data_arm_builds() -> None:
    for name, arm in EXAMPLE_ROBOT_DATA.items():
        lock = {f: None for f in arm.fingers}
        try:
            build_example_robot_data(name, UrdfOptions(lock_joints=lock, a_max=[1.0] * 20))
        except UrdfError as exc:  # the one expected complaint: the a_max count
            n = int(re.search(r"expected (\d+)", str(exc)).group(1))  # type: ignore[union-attr]
            robot = build_example_robot_data(name, UrdfOptions(lock_joints=lock, a_max=[1.0] * n))
            assert np.all(robot.q_home >= robot.limits.q_min)
            assert np.all(robot.q_home <= robot.limits.q_max)


def test_view_draws_the_urdf_geometry_and_the_added_parts() -> None:
    arm7 = robot_visuals(_robot("arm7+tool"))  # the URDF's collision cylinders + the tool
    assert [v.joint for v in arm7 if v.shape == "cylinder"] == [0, 1, 2, 3, 4, 5, 6, 7, 7]
    ur10 = robot_visuals(_robot("ur10+shaft"))  # the package's STL meshes + the shaft
    meshes = [v for v in ur10 if v.shape == "mesh"]
    assert len(meshes) == 7 and all(v.mesh is not None and v.mesh.is_file() for v in meshes)
    assert any(v.shape == "cylinder" and v.size[0] > 0.35 for v in ur10)


# ------------------------------------------------------------------------------ scenarios


def _scenario(urdf: str = "arm7.urdf", **robot: Any) -> dict[str, Any]:
    """The docs example cut to one segment, its URDF next to it."""
    d = yaml.safe_load(EXAMPLE.read_text())
    d["name"] = "urdf_arm_test"
    d["robot"]["urdf"] = urdf
    d["robot"].update(robot)
    d["task"]["sequence"] = ["above", "pick"]
    return d


def _write(tmp_path: Path, data: dict[str, Any], urdf_text: str | None = None) -> Path:
    (tmp_path / "arm7.urdf").write_text(ARM7.read_text() if urdf_text is None else urdf_text)
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_robots_command_lists_the_example_robot_data_arms(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, out, _, _ = run_cli(capsys, "robots", "--json")
    assert code == 0
    assert json.loads(out)["example_robot_data"] == sorted(EXAMPLE_ROBOT_DATA)


def test_docs_example_checks(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err, _ = run_cli(capsys, "check", str(EXAMPLE))
    assert code == 0, err
    assert "robot urdf:arm7 (7 joints)" in out and "every waypoint reachable" in out


def test_urdf_path_is_relative_to_the_scenario_and_hashed(tmp_path: Path) -> None:
    path = _write(tmp_path, _scenario())
    sc = load_scenario(path)
    assert sc.robot.urdf_path == (tmp_path / "arm7.urdf").resolve()
    file_sha = hashlib.sha256(path.read_bytes()).hexdigest()
    assert sc.hash != file_sha  # the URDF's content is in it
    spec = sc.plan_relevant_spec()
    assert spec["robot"]["urdf_sha256"] == sc.robot.source_sha256
    assert "name" not in spec["robot"] and "package_dirs" not in spec["robot"]
    # editing the URDF (a heavier link 7) makes another scenario: plans are made again
    (tmp_path / "arm7.urdf").write_text(
        ARM7.read_text().replace('<mass value="0.3"/>', '<mass value="0.4"/>')
    )
    edited = load_scenario(path)
    assert edited.hash != sc.hash
    (line,) = edited.mismatch({"scenario_spec": spec})
    assert line.startswith("robot.urdf_sha256: plan ")
    assert edited.mismatch({"scenario_sha256": sc.hash})  # the digest alone differs too


def test_catalogue_scenario_hash_and_record_unchanged() -> None:
    """A catalogue robot's scenario hash is its file's sha256 and its recorded robot block has
    the keys it had before robots could be described in the file (committed plans stay
    valid)."""
    path = ROOT / "scenarios" / "pick_place_iiwa.yaml"
    sc = load_scenario(path)
    assert sc.hash == hashlib.sha256(path.read_bytes()).hexdigest()
    assert set(sc.plan_relevant_spec()["robot"]) == {
        "name",
        "params",
        "q_home",
        "with_armature",
        "limits",
    }


def test_example_robot_data_scenario_with_scale_override() -> None:
    d = _scenario()
    del d["robot"]["urdf"], d["robot"]["tcp"], d["robot"]["tool"]
    d["robot"].update(
        example_robot_data="ur10",
        shaft={"shaft_length": 0.35},
        q_home=[0, -1.5708, 1.5708, -1.5708, -1.5708, 0, 0, 0],
        limits={"a_max": [8.0] * 6 + WRIST_A, "v_scale": 0.5},
    )
    d["pois"][0]["frame"] = "ee"
    d["task"]["frame"] = "ee"
    sc = load_scenario_dict(d)
    assert sc.robot.name == "example_robot_data:ur10" and sc.robot.n == 8
    np.testing.assert_allclose(sc.robot.limits.v_max[:3], [1.08, 1.08, 1.575])
    assert sc.robot.params["shaft_length"] == 0.35


def _problems(data: dict[str, Any], base_dir: Path | None = None) -> list[str]:
    with pytest.raises(ScenarioError) as err:
        load_scenario_dict(data, "s.yaml", base_dir=base_dir or ARM7.parent)
    return err.value.problems


@pytest.mark.parametrize(
    ("change", "path", "words"),
    [
        ({"name": "iiwa14"}, "robot.name:", ("name and urdf given", "exactly one of")),
        ({"urdf": None}, "robot.name:", ("missing required field",)),
        ({"params": {"tool_mass": 1.0}}, "robot.params:", ("robot.tool",)),
        ({"limits": {"v_scale": 0.5}}, "robot.limits.a_max:", ("no acceleration limits",)),
        ({"limits": {"a_max": [1.0] * 6}}, "robot.limits.a_max:", ("expected 7", "joint7")),
        ({"tcp": {"frame": "flang"}}, "robot.tcp.frame:", ("unknown frame 'flang'", "flange")),
        ({"tcp": {"link": "link9"}}, "robot.tcp.link:", ("unknown link 'link9'",)),
        ({"tcp": {"frame": "flange", "offset": [0, 0, 1]}}, "robot.tcp:", ("offset",)),
        ({"tcp": None}, "robot.tcp:", ("no TCP given",)),
        ({"lock_joints": ["joint8"]}, "robot.lock_joints:", ("unknown joint 'joint8'",)),
        ({"lock_joints": {"joint2": 3.0}}, "robot.lock_joints.joint2:", ("outside its range",)),
        ({"shaft": {"shaft_lenght": 0.3}}, "robot.shaft.shaft_lenght:", ("shaft_length",)),
        ({"shaft": "yes"}, "robot.shaft:", ("true, false or a mapping",)),
        ({"tool": {"mass": 0.5, "length": 0.1, "frame": "link3"}}, "robot.tool.frame:", ()),
        ({"package_dirs": 3}, "robot.package_dirs:", ()),
    ],
)
def test_robot_block_problems_name_the_field(
    change: dict[str, Any], path: str, words: tuple[str, ...]
) -> None:
    d = _scenario(urdf="arm7.urdf")
    for k, v in change.items():
        if v is None:
            d["robot"].pop(k, None)
        else:
            d["robot"][k] = v
    problems = _problems(d)
    assert any(line.startswith(f"s.yaml: {path}") for line in problems), problems
    line = next(p for p in problems if p.startswith(f"s.yaml: {path}"))
    for w in words:
        assert w in line, line


def test_catalogue_robot_refuses_urdf_fields() -> None:
    d = yaml.safe_load((ROOT / "scenarios" / "pick_place_iiwa.yaml").read_text())
    d["robot"]["tool"] = {"mass": 1.0, "length": 0.1}
    (line,) = _problems(d)
    assert "robot.tool:" in line and "catalogue robot iiwa14" in line


def test_unknown_example_robot_data_arm_lists_the_valid_ones() -> None:
    d = _scenario()
    del d["robot"]["urdf"]
    d["robot"]["example_robot_data"] = "ur11"
    (line,) = _problems(d)
    assert "robot.example_robot_data:" in line and "ur10" in line and "kinova" in line


# ------------------------------------------------------------------- malformed URDF files


def _edit(old: str, new: str, count: int = 1) -> Callable[[str], str]:
    def edit(text: str) -> str:
        assert text.count(old) >= count, old
        return text.replace(old, new, count)

    return edit


_J3_TYPE = '<joint name="joint3" type="revolute">'
_LINK7_INERTIAL = re.compile(r'(<link name="link7">)\s*<inertial>.*?</inertial>', re.S)
_J7_MIMIC = '<joint name="joint7" type="continuous">'
_FLANGE_JOINT = '<joint name="flange_joint" type="fixed">'

MALFORMED: list[tuple[str, Callable[[str], str], tuple[str, ...]]] = [
    (
        "floating_joint",
        _edit(_J3_TYPE, '<joint name="joint3" type="floating">'),
        ("joint 'joint3'", "type 'floating'", "not supported"),
    ),
    (
        "planar_joint",
        _edit(_J3_TYPE, '<joint name="joint3" type="planar">'),
        ("joint 'joint3'", "type 'planar'"),
    ),
    (
        "missing_mesh",
        _edit(
            '<geometry><cylinder length="0.22" radius="0.06"/></geometry>',
            '<geometry><mesh filename="package://arm7_description/meshes/link3.stl"/></geometry>',
        ),
        ("link 'link3'", "visual mesh 'package://arm7_description/meshes/link3.stl' not found"),
    ),
    (
        "missing_relative_mesh",
        _edit(
            '<geometry><cylinder length="0.22" radius="0.06"/></geometry>',
            '<geometry><mesh filename="meshes/link3.stl"/></geometry>',
        ),
        ("link 'link3'", "mesh 'meshes/link3.stl' not found"),
    ),
    (
        "no_inertia",
        lambda t: _LINK7_INERTIAL.sub(r"\1", t),
        ("link 'link7'", "moved by joint 'joint7'", "no mass"),
    ),
    (
        "zero_mass",
        _edit('<mass value="1.2"/>', '<mass value="0"/>'),
        ("link 'link6'", "no mass"),
    ),
    (
        "zero_rotational_inertia",
        _edit(
            'ixx="0.0025" iyy="0.0025" izz="0.002"',
            'ixx="0" iyy="0" izz="0"',
        ),
        ("link 'link6'", "no rotational inertia"),
    ),
    (
        "closed_chain",
        _edit(
            _FLANGE_JOINT,
            '<joint name="loop" type="revolute"><parent link="link5"/><child link="link3"/>'
            '<limit lower="-1" upper="1" velocity="1" effort="1"/></joint>\n  ' + _FLANGE_JOINT,
        ),
        ("link 'link3'", "child of two joints", "'joint3' and 'loop'", "closed kinematic chain"),
    ),
    (
        "two_roots",
        _edit('<link name="flange"/>', '<link name="flange"/>\n  <link name="stray"/>'),
        ("2 root links", "'base_link', 'stray'"),
    ),
    (
        "mimic_joint",
        _edit(
            _J7_MIMIC,
            _J7_MIMIC + '\n    <mimic joint="joint5" multiplier="1"/>',
        ),
        ("joint 'joint7' mimics joint 'joint5'", "lock_joints"),
    ),
    (
        "continuous_without_range",
        _edit(
            '<limit lower="-3.05" upper="3.05" velocity="3.0" effort="20"/>',
            '<limit velocity="3.0" effort="20"/>',
        ),
        ("joint 'joint7' (continuous)", "lower and upper", "position limits"),
    ),
    (
        "no_effort",
        _edit('velocity="2.5" effort="40"', 'velocity="2.5"'),
        ("joint 'joint5' has no effort limit", "robot.limits.tau_max"),
    ),
    ("xml_syntax", _edit("</robot>", "</robt>"), ("does not parse as XML", "mismatched tag")),
    ("not_a_robot", lambda t: "<sdf version='1.6'/>", ("root element <sdf>", "<robot>")),
]


@pytest.mark.parametrize(("kind", "edit", "words"), MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_urdf_exits_2_naming_the_element(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    kind: str,
    edit: Callable[[str], str],
    words: tuple[str, ...],
) -> None:
    path = _write(tmp_path, _scenario(), edit(ARM7.read_text()))
    before = sorted(p.name for p in tmp_path.iterdir())
    for argv in (
        ["check", str(path)],
        ["plan", str(path), "--method", "toppra", "--out", str(tmp_path / "out" / "p.npz")],
    ):
        code, out, err, _ = run_cli(capsys, *argv)
        assert code == 2, (kind, err)
        assert "Traceback" not in err
        line = next((x for x in err.splitlines() if "robot." in x), "")
        assert str(path) in line and str(tmp_path / "arm7.urdf") in line, err
        for w in words:
            assert w in line, (kind, line)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


def test_a_study_of_a_urdf_scenario_finds_the_urdf_next_to_its_base(tmp_path: Path) -> None:
    """A study's points are loaded as mappings (elsewhere: a Dask worker): the base's relative
    ``robot.urdf`` is made absolute against the base scenario's folder."""
    from safemotion_app.sweep import load_study
    from safemotion_app.sweep.study import expand

    (tmp_path / "scenarios").mkdir()
    _write(tmp_path / "scenarios", _scenario())
    study = tmp_path / "study.yaml"
    study.write_text(
        "name: urdf_study\nbase: scenarios/s.yaml\nmethods: [toppra]\n"
        "axes:\n  - {path: task.nominal_speed, values: [0.3, 0.5]}\n"
    )
    points = expand(load_study(study))
    assert len(points) == 2
    assert points[0].data["robot"]["urdf"] == str(tmp_path / "scenarios" / "arm7.urdf")
    sc = load_scenario_dict(points[1].data, "point")  # from any working directory
    assert sc.robot.name == "urdf:arm7" and sc.nominal_speed == 0.5


def test_missing_urdf_file(tmp_path: Path) -> None:
    (line,) = _problems(_scenario(urdf="no_such.urdf"), tmp_path)
    assert "robot.urdf:" in line and "no_such.urdf: no such URDF file" in line


def test_package_dirs_find_meshes(tmp_path: Path) -> None:
    """``package://P/f`` is ``D/P/f`` for a package directory ``D`` given relative to the
    scenario; the same URDF without it is refused at ``robot.package_dirs``."""
    mesh_dir = tmp_path / "share" / "arm7_description" / "meshes"
    mesh_dir.mkdir(parents=True)
    (mesh_dir / "link3.stl").write_bytes(b"solid link3\nendsolid link3\n")
    edit = MALFORMED[2][1]
    _write(tmp_path, _scenario(), edit(ARM7.read_text()))
    d = _scenario()
    (line,) = _problems(d, tmp_path)
    assert "robot.package_dirs:" in line and "no robot.package_dirs given" in line
    d["robot"]["package_dirs"] = ["share"]
    sc = load_scenario_dict(d, "s.yaml", base_dir=tmp_path)
    assert sc.robot.package_dirs == (tmp_path / "share",)


# --------------------------------------------------------------------------- end to end


def _metrics(text: str) -> dict[str, Any]:
    out = json.loads(text)
    assert isinstance(out, dict)
    return out


def _plan_and_track(capsys: pytest.CaptureFixture[str], path: Path, tmp: Path) -> dict[str, Any]:
    """``plan --method toppra`` then ``track`` on scenario ``path``: both exit 0, the plan has
    no unsafe sample; the tracked run's metrics."""
    plan = tmp / "plan_toppra.npz"
    code, out, err, _ = run_cli(
        capsys, "plan", str(path), "--method", "toppra", "--out", str(plan), "--json"
    )
    assert code == 0, err
    assert _metrics(out)["unsafe_samples"] == 0
    code, out, err, _ = run_cli(
        capsys, "track", str(path), "--plan", str(plan), "--out", str(tmp / "t.npz"), "--json"
    )
    assert code == 0, err
    return _metrics(out)


def test_urdf_arm_check_plan_track_compare(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """check, plan (toppra), track, compare on a one-segment task of the URDF arm: 0 unsafe
    samples in the safe controllers. ``compare`` runs without ocp+qp here: the OCP's per-point
    derivatives are compiled to C for each new robot, minutes on 2 cores (cached afterwards);
    the full comparison is the example's (``docs/examples/urdf_arm.yaml``)."""
    path = _write(tmp_path, _scenario())
    code, out, err, _ = run_cli(capsys, "check", str(path), "--json")
    assert code == 0, err
    assert _metrics(out)["robot"] == "urdf:arm7"
    tracked = _plan_and_track(capsys, path, tmp_path)
    assert tracked["unsafe_samples"] == 0 and tracked["finished"]
    code, out, err, elapsed = run_cli(
        capsys,
        "compare",
        str(path),
        "--out",
        str(tmp_path / "cmp"),
        "--only",
        "nominal",
        "smu",
        "smu+massmin",
        "toppra+qp",
        "--json",
    )
    assert code == 0, err
    report = _metrics(out)
    assert report["robot"] == "urdf:arm7"
    runs = report["controllers"]
    for label in ("smu", "smu+massmin", "toppra+qp", "plan:toppra"):
        assert runs[label]["unsafe_samples"] == 0, label
        assert runs[label]["finished"], label
    assert runs["nominal"]["unsafe_samples"] > 0  # the task is one where safety binds
    assert (tmp_path / "cmp" / "report.md").is_file()
    assert (tmp_path / "cmp" / "view.html").is_file()
    assert elapsed < 120
    sc = load_scenario(path)  # every artifact records the hash that covers the URDF
    for name in ("smu.npz", "toppra_qp.npz", "plan_toppra.npz"):
        meta = load_artifact(tmp_path / "cmp" / name).meta
        assert meta["scenario_sha256"] == sc.hash and sc.mismatch(meta) == [], name


def test_example_robot_data_ur10_with_shaft_through_a_trocar(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """example-robot-data's UR10 with the trocar robots' shaft and wrist (no builder of its
    own): check, plan (toppra) and track through a trocar, 0 unsafe samples, the shaft kept
    in the trocar."""
    data = {
        "name": "ur10_trocar",
        "robot": {
            "example_robot_data": "ur10",
            "shaft": True,
            "q_home": [0, -1.5708, 1.5708, -1.5708, -1.5708, 0, 0, 0],
            "limits": {"a_max": [8.0] * 6 + WRIST_A},
        },
        "curves": {
            "edge_hand": {
                "type": "energy_geometry",
                "body": "unconstrained_hand_forearm",
                "geometry": "edge",
            }
        },
        "pois": [{"name": "tool_tip", "frame": "ee", "faces": [{"curve": "edge_hand"}]}],
        "task": {
            "frame": "ee",
            "waypoints": {
                "entry": {
                    "position": [0.69, 0.16, 0.24],
                    "rotation": [[0, -1, 0], [-1, 0, 0], [0, 0, -1]],
                },
                "deep": {
                    "position": [0.70, 0.16, 0.19],
                    "rotation": [[0, -1, 0], [-1, 0, 0], [0, 0, -1]],
                },
            },
            "sequence": ["entry", "deep"],
            "nominal_speed": 0.04,
            "nominal_acceleration": 0.4,
        },
        "trocar": {
            "position": [0.69, 0.16, 0.33],
            "shaft_frame": "wrist",
            "shaft_axis": [0, 0, -1],
            "insertion_depth": {"min": 0.02, "max": 0.25},
        },
        "simulation": {"duration_margin": 0.3},
    }
    path = tmp_path / "ur10.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    code, out, err, _ = run_cli(capsys, "check", str(path))
    assert code == 0, err
    assert "example_robot_data:ur10 (8 joints)" in out and "trocar" in out
    m = _plan_and_track(capsys, path, tmp_path)
    assert m["unsafe_samples"] == 0 and m["finished"]
    assert m["rcm_max_lateral_error_m"] < 1e-4  # 0.1 mm


def test_copied_urdf_needs_no_code_change(tmp_path: Path) -> None:
    """The UR10's URDF copied out of the package, its meshes found through package_dirs: the
    same robot as ``example_robot_data: ur10``."""
    from safemotion.robots.build import example_robot_data_dir

    robots = example_robot_data_dir()
    shutil.copy(robots / "ur_description/urdf/ur10_robot.urdf", tmp_path / "ur10.urdf")
    opts = UrdfOptions(
        package_dirs=(robots.parent.parent,), tcp=TcpMount(frame="tool0"), a_max=[8.0] * 6
    )
    copied = build_urdf_robot(tmp_path / "ur10.urdf", opts)
    erd = build_example_robot_data("ur10", UrdfOptions(a_max=[8.0] * 6))
    q = np.array([0.1, -1.2, 1.3, -1.0, -1.4, 0.3])
    np.testing.assert_allclose(copied.mass_matrix(q), erd.mass_matrix(q), atol=1e-12)
    np.testing.assert_allclose(
        copied.frame_pose(q, "tool0")[0], erd.frame_pose(q, "tool0")[0], atol=1e-12
    )
    with pytest.raises(UrdfError, match="package_dirs|mesh"):
        build_urdf_robot(tmp_path / "ur10.urdf", UrdfOptions(tcp=opts.tcp, a_max=[8.0] * 6))
