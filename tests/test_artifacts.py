"""Tests of safemotion.artifacts (Plan, Log, file format) and safemotion.io (atomic writes)."""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest

from safemotion import artifacts
from safemotion.artifacts import (
    FORMAT_VERSION,
    Log,
    Plan,
    Segment,
    load_artifact,
    read_header,
    sha256_file,
    standard_meta,
)
from safemotion.exceptions import ArtifactError, SafemotionError
from safemotion.io import atomic_path, atomic_write_bytes, atomic_write_text

JOINTS = ["j1", "j2", "j3"]


def const_acc_plan(interpolation: str = "piecewise_constant_acceleration") -> Plan:
    """A C¹ plan: q̈ piecewise constant (a different value per interval), knots consistent."""
    t = np.array([0.0, 0.3, 0.5, 1.2, 2.0])
    n = len(JOINTS)
    rng = np.random.default_rng(0)
    acc = rng.normal(size=(len(t), n))
    q = np.zeros((len(t), n))
    qd = np.zeros((len(t), n))
    q[0] = [0.1, -0.2, 0.3]
    qd[0] = [0.0, 0.5, -1.0]
    for k in range(len(t) - 1):
        h = t[k + 1] - t[k]
        q[k + 1] = q[k] + qd[k] * h + 0.5 * acc[k] * h**2
        qd[k + 1] = qd[k] + acc[k] * h
    segments = [Segment.between("A", "B", 0.0, 0.5), Segment.between("B", "C", 0.5, 2.0)]
    return Plan(
        t=t,
        q=q,
        qd=qd,
        qdd=acc,
        tau=2.0 * acc,
        joint_names=JOINTS,
        segments=segments,
        interpolation=interpolation,
        meta={"scenario": "demo", "solver_stats": {"iterations": 12, "wall_s": 0.25}},
    )


def make_log(T: int = 50, full: bool = True) -> Log:
    """A Log at 1 kHz with (optionally) every optional field filled."""
    rng = np.random.default_rng(1)
    t = np.arange(T) * 1e-3
    n = len(JOINTS)
    kwargs = {}
    if full:
        kwargs = dict(
            poi={
                "tool": {
                    "v": rng.normal(size=(T, 3)),
                    "m_u": rng.uniform(1, 5, size=T),
                    "v_safe": rng.uniform(0.1, 0.5, size=T),
                },
                "elbow": {
                    "v": rng.normal(size=(T, 3)),
                    "m_u": np.full(T, np.nan),
                    "v_safe": rng.uniform(0.1, 0.5, size=T),
                    "p": rng.normal(size=(T, 3)),
                },
            },
            rcm_error=rng.normal(size=(T, 2)) * 1e-4,
            controller_step_us=rng.uniform(50, 200, size=T),
            qp_status=rng.integers(0, 3, size=T),
            qp_status_names={0: "solved", 1: "max_iter", 2: "infeasible"},
            events=[{"time": 0.01, "kind": "contact", "message": "tool touched", "force": 3.5}],
        )
    return Log(
        t=t,
        q=rng.normal(size=(T, n)),
        qd=rng.normal(size=(T, n)),
        tau=rng.normal(size=(T, n)),
        joint_names=JOINTS,
        segments=[Segment.between("A", "B", 0.0, 0.049)],
        meta={"controller": "qp", "tuple": (1, 2), "np": np.float64(2.5)},
        **kwargs,
    )


def no_temp_files(directory: Path) -> bool:
    """True if ``directory`` holds no leftover temporary files."""
    return not [p for p in directory.iterdir() if ".tmp" in p.name]


def write_raw(path: Path, header: dict, arrays: dict) -> None:
    """Write a .npz with an arbitrary header (to fake other versions/kinds)."""
    np.savez(path, __meta__=np.array(json.dumps(header)), **arrays)


# --------------------------------------------------------------------------------------
# Round trips
# --------------------------------------------------------------------------------------


def test_plan_round_trip(tmp_path: Path) -> None:
    plan = const_acc_plan()
    written = plan.save(tmp_path / "sub" / "plan")  # parent created, .npz appended
    assert written == tmp_path / "sub" / "plan.npz"
    assert written.exists()
    loaded = Plan.load(written)
    assert loaded == plan
    for name in ("t", "q", "qd", "qdd", "tau"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(plan, name))
    assert loaded.meta == plan.meta
    assert loaded.segments == plan.segments
    assert loaded.joint_names == JOINTS
    assert loaded.interpolation == plan.interpolation
    assert isinstance(load_artifact(written), Plan)
    assert Plan.load(tmp_path / "sub" / "plan") == plan  # .npz may be omitted on load
    header = read_header(written)
    assert header["format"] == "safemotion.plan"
    assert header["format_version"] == FORMAT_VERSION == 1
    assert header["joint_names"] == JOINTS
    assert no_temp_files(written.parent)


@pytest.mark.parametrize("full", [True, False])
@pytest.mark.parametrize("compress", [True, False])
def test_log_round_trip(tmp_path: Path, full: bool, compress: bool) -> None:
    log = make_log(full=full)
    written = log.save(tmp_path / "run.npz", compress=compress)
    assert written == tmp_path / "run.npz"
    loaded = Log.load(written)
    assert loaded == log
    for name in ("t", "q", "qd", "tau", "rcm_error", "controller_step_us", "qp_status"):
        a, b = getattr(loaded, name), getattr(log, name)
        if a is None or b is None:
            assert a is None and b is None
        else:
            np.testing.assert_array_equal(a, b)
    assert loaded.poi.keys() == log.poi.keys()
    for name, series in log.poi.items():
        assert loaded.poi[name].keys() == series.keys()
        for key, arr in series.items():
            np.testing.assert_array_equal(loaded.poi[name][key], arr)
    assert loaded.meta == log.meta
    assert loaded.segments == log.segments
    assert loaded.qp_status_names == log.qp_status_names
    assert loaded.events == log.events
    assert isinstance(load_artifact(written), Log)
    if full:
        assert loaded.qp_status is not None and loaded.qp_status.dtype == np.int64
        assert all(isinstance(k, int) for k in loaded.qp_status_names)
    assert no_temp_files(tmp_path)


def test_meta_normalised_to_json_form() -> None:
    log = make_log(full=False)
    assert log.meta == {"controller": "qp", "tuple": [1, 2], "np": 2.5}
    with pytest.raises(ArtifactError, match="Plan.meta"):
        Plan(**{**_plan_kwargs(), "meta": {"bad": object()}})


def test_log_properties_and_repr() -> None:
    log = make_log(T=1001)
    assert log.dt == pytest.approx(1e-3)
    assert log.duration == pytest.approx(1.0)
    assert log.n_joints == 3
    text = repr(log)
    assert "3 joints" in text and "1000 Hz" in text and "A->B" in text and "tool" in text
    plan = const_acc_plan()
    assert plan.duration == 2.0 and plan.n_joints == 3
    assert repr(plan).startswith("Plan(3 joints, 5 knots, 2.000 s") and "B->C" in repr(plan)


def test_arrays_are_read_only_copies() -> None:
    q = np.zeros((2, 3))
    plan = Plan(t=[0.0, 1.0], q=q, qd=q, qdd=q, tau=q, joint_names=JOINTS)
    q[0, 0] = 5.0
    assert plan.q[0, 0] == 0.0
    with pytest.raises(ValueError):
        plan.q[0, 0] = 1.0


def test_standard_meta(tmp_path: Path) -> None:
    scenario = tmp_path / "s.yaml"
    scenario.write_bytes(b"name: demo\n")
    meta = standard_meta(scenario="demo", scenario_path=scenario, controller="qp")
    assert meta["scenario_sha256"] == sha256_file(scenario)
    assert len(meta["scenario_sha256"]) == 64
    assert meta["created_utc"].endswith("+00:00")
    assert "python" in meta["software_versions"] and "numpy" in meta["software_versions"]
    assert Plan(**{**_plan_kwargs(), "meta": meta}).meta == meta


# --------------------------------------------------------------------------------------
# Plan.sample / resample
# --------------------------------------------------------------------------------------


def test_sample_single_interval_matches_closed_form() -> None:
    q0, v0, a = np.array([0.2, -1.0]), np.array([0.5, 2.0]), np.array([-3.0, 1.5])
    T = 0.8
    tq = np.linspace(-0.1, 0.9, 41)  # includes clamped times on both sides
    tc = np.clip(tq, 0.0, T)

    def closed(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = s[:, None]
        return q0 + v0 * s + 0.5 * a * s**2, v0 + a * s

    qT, vT = closed(np.array([T]))
    plan = Plan(
        t=[0.0, T],
        q=np.vstack([q0, qT]),
        qd=np.vstack([v0, vT]),
        qdd=np.vstack([a, a]),
        tau=np.zeros((2, 2)),
        joint_names=["x", "y"],
    )
    q, qd, qdd = plan.sample(tq)
    q_ref, qd_ref = closed(tc)
    assert q.shape == (41, 2) and qd.shape == (41, 2) and qdd.shape == (41, 2)
    np.testing.assert_allclose(q, q_ref, rtol=0, atol=1e-14)
    np.testing.assert_allclose(qd, qd_ref, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(qdd, np.broadcast_to(a, (41, 2)))
    assert plan.knot_defect()[0] < 1e-15 and plan.knot_defect()[1] < 1e-15


def test_sample_multi_interval_exact_and_continuous() -> None:
    plan = const_acc_plan()
    t = plan.t
    # exact at the knots
    q, qd, qdd = plan.sample(t)
    np.testing.assert_array_equal(q, plan.q)
    np.testing.assert_array_equal(qd, plan.qd)
    np.testing.assert_array_equal(qdd, plan.qdd)
    # closed form inside each interval
    for k in range(len(t) - 1):
        s = np.linspace(t[k], t[k + 1], 7)[:-1]
        dt = (s - t[k])[:, None]
        q, qd, qdd = plan.sample(s)
        np.testing.assert_allclose(q, plan.q[k] + plan.qd[k] * dt + 0.5 * plan.qdd[k] * dt**2)
        np.testing.assert_allclose(qd, plan.qd[k] + plan.qdd[k] * dt)
        np.testing.assert_array_equal(qdd, np.broadcast_to(plan.qdd[k], qdd.shape))
    # continuity of q and qd at the interior knots; qdd jumps
    eps = 1e-9
    for k in range(1, len(t) - 1):
        ql, qdl, _ = plan.sample([t[k] - eps])
        qr, qdr, _ = plan.sample([t[k] + eps])
        np.testing.assert_allclose(ql, qr, atol=1e-8)
        np.testing.assert_allclose(qdl, qdr, atol=1e-8)
    dq, dqd = plan.knot_defect()
    assert dq < 1e-12 and dqd < 1e-12
    # scalar query
    q, qd, qdd = plan.sample(0.3)
    assert q.shape == (3,)
    np.testing.assert_array_equal(q, plan.q[1])


def test_sample_linear_interpolation() -> None:
    plan = const_acc_plan("linear")
    tm = 0.5 * (plan.t[:-1] + plan.t[1:])
    q, qd, qdd = plan.sample(tm)
    np.testing.assert_allclose(q, 0.5 * (plan.q[:-1] + plan.q[1:]))
    np.testing.assert_allclose(qd, 0.5 * (plan.qd[:-1] + plan.qd[1:]))
    np.testing.assert_array_equal(qdd, plan.qdd[:-1])
    np.testing.assert_array_equal(plan.sample(plan.t)[0], plan.q)


def test_sample_single_knot_plan() -> None:
    z = np.ones((1, 3))
    plan = Plan(t=[1.0], q=z, qd=0 * z, qdd=0 * z, tau=0 * z, joint_names=JOINTS)
    q, _, _ = plan.sample([0.0, 1.0, 5.0])
    np.testing.assert_array_equal(q, np.ones((3, 3)))
    assert plan.duration == 0.0


def test_resample_uniform_grid_includes_final_time() -> None:
    plan = const_acc_plan()
    fine = plan.resample(1e-3)
    assert isinstance(fine, Plan)
    assert fine.t[0] == 0.0 and fine.t[-1] == plan.t[-1]
    assert len(fine.t) == 2001
    np.testing.assert_allclose(np.diff(fine.t), 1e-3, rtol=1e-9)
    q, qd, _ = plan.sample(fine.t)
    np.testing.assert_array_equal(fine.q, q)
    np.testing.assert_array_equal(fine.qd, qd)
    assert fine.meta["resample_dt"] == 1e-3
    odd = plan.resample(0.3)  # 2.0 is not a multiple of 0.3: short last step
    np.testing.assert_allclose(odd.t, [0, 0.3, 0.6, 0.9, 1.2, 1.5, 1.8, 2.0])
    with pytest.raises(ArtifactError, match="dt"):
        plan.resample(0.0)


# --------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------


def _plan_kwargs() -> dict:
    N, n = 4, 3
    return dict(
        t=np.linspace(0, 1, N),
        q=np.zeros((N, n)),
        qd=np.zeros((N, n)),
        qdd=np.zeros((N, n)),
        tau=np.zeros((N, n)),
        joint_names=list(JOINTS),
    )


@pytest.mark.parametrize("field", ["q", "qd", "qdd", "tau"])
def test_plan_bad_shape_names_field(field: str) -> None:
    kwargs = _plan_kwargs()
    kwargs[field] = np.zeros((4, 2))
    with pytest.raises(ArtifactError) as err:
        Plan(**kwargs)
    msg = str(err.value)
    assert f"Plan.{field}" in msg and "(4, 3)" in msg and "(4, 2)" in msg


def test_plan_other_validation() -> None:
    with pytest.raises(ArtifactError, match=r"Plan\.t.*strictly increasing"):
        Plan(**{**_plan_kwargs(), "t": [0.0, 0.5, 0.5, 1.0]})
    with pytest.raises(ArtifactError, match=r"Plan\.t"):
        Plan(**{**_plan_kwargs(), "t": np.zeros((4, 1))})
    with pytest.raises(ArtifactError, match="duplicate"):
        Plan(**{**_plan_kwargs(), "joint_names": ["a", "a", "b"]})
    with pytest.raises(ArtifactError, match="valid choices"):
        Plan(**{**_plan_kwargs(), "interpolation": "cubic"})
    bad = np.zeros((4, 3))
    bad[2, 1] = np.nan
    with pytest.raises(ArtifactError, match=r"Plan\.q.*non-finite"):
        Plan(**{**_plan_kwargs(), "q": bad})
    with pytest.raises(ArtifactError, match="outside"):
        Plan(**{**_plan_kwargs(), "segments": [Segment.between("A", "B", 0.0, 2.0)]})
    with pytest.raises(ArtifactError, match="t1"):
        Segment.between("A", "B", 1.0, 0.5)
    assert Segment.between("A", "B", 0.0, 1.0).name == "A->B"


def test_log_bad_shapes_name_field() -> None:
    good = make_log(T=10, full=False)
    base = dict(t=good.t, q=good.q, qd=good.qd, tau=good.tau, joint_names=JOINTS)
    cases = {
        "Log.qd": dict(qd=np.zeros((9, 3))),
        "Log.rcm_error": dict(rcm_error=np.zeros((10, 3))),
        "Log.controller_step_us": dict(controller_step_us=np.zeros(11)),
        "Log.qp_status": dict(qp_status=np.zeros((10, 1), dtype=int)),
        "Log.poi['tool']['v']": dict(
            poi={"tool": {"v": np.zeros((10, 2)), "m_u": np.zeros(10), "v_safe": np.zeros(10)}}
        ),
        "Log.poi['tool']['m_u']": dict(
            poi={"tool": {"v": np.zeros((10, 3)), "m_u": np.zeros(9), "v_safe": np.zeros(10)}}
        ),
    }
    for field, change in cases.items():
        with pytest.raises(ArtifactError) as err:
            Log(**{**base, **change})
        assert field in str(err.value) and "expected shape" in str(err.value), str(err.value)
    with pytest.raises(ArtifactError, match="v_safe"):
        Log(**{**base, "poi": {"tool": {"v": np.zeros((10, 3)), "m_u": np.zeros(10)}}})
    with pytest.raises(ArtifactError, match="integer"):
        Log(**{**base, "qp_status": np.full(10, 0.5)})
    with pytest.raises(ArtifactError, match="message"):
        Log(**{**base, "events": [{"time": 0.0, "kind": "x"}]})


# --------------------------------------------------------------------------------------
# Loader refusals
# --------------------------------------------------------------------------------------


def test_unknown_version_refused(tmp_path: Path) -> None:
    path = const_acc_plan().save(tmp_path / "plan.npz")
    with np.load(path) as npz:
        arrays = {k: npz[k] for k in npz.files}
    header = json.loads(str(arrays.pop("__meta__")[()]))
    header["format_version"] = 99
    write_raw(path, header, arrays)
    for loader in (Plan.load, load_artifact, read_header):
        with pytest.raises(ArtifactError) as err:
            loader(path)
        msg = str(err.value)
        assert "99" in msg and str(path) in msg and "supported versions: 1" in msg


def test_unknown_format_refused(tmp_path: Path) -> None:
    path = tmp_path / "x.npz"
    write_raw(path, {"format": "other.thing", "format_version": 1}, {"t": np.zeros(2)})
    with pytest.raises(ArtifactError, match="unknown artifact format 'other.thing'"):
        load_artifact(path)


def test_wrong_kind_refused(tmp_path: Path) -> None:
    plan_path = const_acc_plan().save(tmp_path / "plan")
    log_path = make_log().save(tmp_path / "log")
    with pytest.raises(ArtifactError, match=r"safemotion\.plan file, not a safemotion\.log"):
        Log.load(plan_path)
    with pytest.raises(ArtifactError, match=r"safemotion\.log file, not a safemotion\.plan"):
        Plan.load(log_path)


def test_missing_arrays_named(tmp_path: Path) -> None:
    plan = const_acc_plan()
    path = tmp_path / "plan.npz"
    write_raw(path, plan._header(), {"t": plan.t, "q": plan.q, "qdd": plan.qdd})
    with pytest.raises(ArtifactError) as err:
        Plan.load(path)
    assert "missing required arrays: qd, tau" in str(err.value)


def test_bad_content_names_file(tmp_path: Path) -> None:
    plan = const_acc_plan()
    path = tmp_path / "plan.npz"
    arrays = {k: getattr(plan, k) for k in ("t", "q", "qd", "qdd")}
    write_raw(path, plan._header(), {**arrays, "tau": np.zeros((5, 2))})
    with pytest.raises(ArtifactError) as err:
        Plan.load(path)
    assert str(path) in str(err.value) and "Plan.tau" in str(err.value)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ArtifactError, match="no such file"):
        Plan.load(tmp_path / "nope.npz")
    with pytest.raises(ArtifactError, match="no such file"):
        load_artifact(tmp_path / "nope")
    with pytest.raises(ArtifactError, match="directory"):
        load_artifact(tmp_path)


@pytest.mark.parametrize(
    "content",
    [b"", b"not a zip file at all", b"PK\x03\x04garbage" + b"\x00" * 50],
    ids=["empty", "text", "bad-zip"],
)
def test_corrupt_file(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "bad.npz"
    path.write_bytes(content)
    with pytest.raises(ArtifactError) as err:
        load_artifact(path)
    assert str(path) in str(err.value)


def test_truncated_and_foreign_files(tmp_path: Path) -> None:
    good = make_log(T=2000).save(tmp_path / "good.npz")
    data = good.read_bytes()
    truncated = tmp_path / "trunc.npz"
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(ArtifactError):
        Log.load(truncated)
    plain = tmp_path / "plain.npz"
    np.savez(plain, x=np.zeros(3))  # a valid npz, but not ours
    with pytest.raises(ArtifactError, match="not a safemotion artifact"):
        load_artifact(plain)
    npy = tmp_path / "arr.npy"
    np.save(npy, np.zeros(3))
    with pytest.raises(ArtifactError, match="not a safemotion artifact"):
        load_artifact(npy)
    badjson = tmp_path / "badjson.npz"
    np.savez(badjson, __meta__=np.array("{not json"))
    with pytest.raises(ArtifactError, match="corrupt"):
        load_artifact(badjson)
    assert issubclass(ArtifactError, SafemotionError)
    assert zipfile.is_zipfile(good)


# --------------------------------------------------------------------------------------
# Atomic writes
# --------------------------------------------------------------------------------------


def test_atomic_path_success(tmp_path: Path) -> None:
    target = tmp_path / "a" / "b" / "out.txt"
    with atomic_path(target) as tmp:
        assert tmp.parent == target.parent
        assert tmp != target
        tmp.write_text("hello")
        assert not target.exists()
    assert target.read_text() == "hello"
    assert no_temp_files(target.parent)


def test_atomic_path_exception_leaves_nothing(tmp_path: Path) -> None:
    target = tmp_path / "out.txt"
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("boom")
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []


def test_atomic_path_exception_keeps_old_content(tmp_path: Path) -> None:
    target = atomic_write_text(tmp_path / "out.txt", "old")
    os.chmod(target, 0o640)
    with pytest.raises(KeyboardInterrupt), atomic_path(target) as tmp:
        tmp.write_text("new but broken")
        raise KeyboardInterrupt
    assert target.read_text() == "old"
    assert no_temp_files(tmp_path)
    atomic_write_text(target, "new")
    assert target.read_text() == "new"
    assert (target.stat().st_mode & 0o777) == 0o640  # permissions of the replaced file kept


def test_atomic_write_bytes_and_text(tmp_path: Path) -> None:
    p = atomic_write_bytes(tmp_path / "d" / "x.bin", b"\x00\x01")
    assert p.read_bytes() == b"\x00\x01"
    t = atomic_write_text(tmp_path / "y.txt", "µ\n", durable=False)
    assert t.read_bytes() == "µ\n".encode()
    assert no_temp_files(tmp_path) and no_temp_files(tmp_path / "d")


def test_failed_save_leaves_no_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    plan = const_acc_plan()

    def broken_savez(*args: object, **kwargs: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", broken_savez)
    with pytest.raises(OSError, match="disk full"):
        plan.save(tmp_path / "plan")
    assert list(tmp_path.iterdir()) == []


def test_save_with_unserialisable_meta_leaves_no_file(tmp_path: Path) -> None:
    plan = const_acc_plan()
    plan.meta["later"] = object()  # meta is a plain dict: mutated after construction
    with pytest.raises(ArtifactError, match="JSON"):
        plan.save(tmp_path / "plan")
    assert list(tmp_path.iterdir()) == []


def test_module_constants() -> None:
    assert artifacts.FORMAT_VERSION == 1
    assert artifacts.SUPPORTED_VERSIONS == (1,)


def test_log_series_round_trip(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import numpy as np

    from safemotion.artifacts import ArtifactError, Log

    T = 5
    log = Log(
        t=np.arange(T) * 1e-3,
        q=np.zeros((T, 2)),
        qd=np.zeros((T, 2)),
        tau=np.zeros((T, 2)),
        joint_names=["a", "b"],
        series={"path_s": np.linspace(0, 1, T), "x_ref": np.ones((T, 3))},
    )
    back = Log.load(log.save(tmp_path / "log"))
    assert back == log
    np.testing.assert_array_equal(back.series["x_ref"], np.ones((T, 3)))
    import pytest

    with pytest.raises(ArtifactError, match="series.bad"):
        Log(
            t=np.arange(T) * 1e-3,
            q=np.zeros((T, 2)),
            qd=np.zeros((T, 2)),
            tau=np.zeros((T, 2)),
            joint_names=["a", "b"],
            series={"bad": np.ones(3)},
        )
