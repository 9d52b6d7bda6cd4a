"""Studies on Dask distributed, with real clusters (no mock): a 4-point toppra study
end to end and again without work, a worker killed mid-task, infeasible and invalid points, a
bad study file, and a scheduler started separately (``dask scheduler`` + ``dask worker``)."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import cloudpickle
import pytest

from safemotion.exceptions import ScenarioError
from safemotion_app.cli import main
from safemotion_app.sweep import load_study, run_study
from safemotion_app.sweep.engine import jobs_of, open_client
from safemotion_app.sweep.study import expand
from safemotion_app.sweep.tasks import TaskResult, TaskSpec, run_task

pytest.importorskip("distributed")
pyarrow_parquet = pytest.importorskip("pyarrow.parquet")

BIN = Path(sys.executable).parent
DOWN = "[3.14159265358979, 0, 3.14159265358979]"
# a one-segment pick (10 cm down) of pick_place_iiwa's robot, POI and curve: toppra ~0.3 s
BASE = f"""
name: sweep_small
robot:
  name: iiwa14
  params: {{tool_mass: 0.9, tool_length: 0.15}}
  q_home: [0.0, 0.7, 0.0, -1.5, 0.0, 0.94, 0.0]
curves:
  edge_upper_arm: {{type: energy_geometry, body: unconstrained_upper_arm_torso, geometry: edge}}
pois:
  - name: gripper_tip
    frame: tcp
    faces: [{{axis: [0, 0, 1], curve: edge_upper_arm}}]
task:
  frame: tcp
  waypoints:
    1: {{position: [0.55, -0.25, 0.25], rpy: {DOWN}}}
    2: {{position: [0.55, -0.25, 0.15], rpy: {DOWN}}}
  sequence: [1, 2]
  nominal_speed: 0.5
  nominal_acceleration: 2.0
"""
GRID = """
name: {name}
base: base.yaml
axes:
  - name: x
    path: [task.waypoints.1.position.0, task.waypoints.2.position.0]
    values: [0.5, 0.6]
  - {{name: z, path: task.waypoints.2.position.2, values: [0.12, 0.15]}}
methods: [toppra]
"""


def _study(folder: Path, text: str, name: str = "study.yaml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "base.yaml").write_text(BASE)
    (folder / name).write_text(text)
    return folder / name


def _records(out: Path) -> list[dict[str, Any]]:
    return [json.loads(p.read_text()) for p in sorted((out / "points").glob("*.json"))]


@pytest.fixture(scope="module")
def cluster() -> Any:
    """The in-process cluster ``safemotion sweep`` starts without ``--scheduler``
    (:func:`~safemotion_app.sweep.engine.open_client`): a ``LocalCluster`` of two
    single-threaded, non-daemonic worker processes; the tests pass its address, so that one
    cluster (and one warm-up of its workers) serves them all."""
    with open_client(None, 2) as (client, where):
        assert where == "LocalCluster of 2 worker processes"
        daemonic = client.run(lambda: __import__("multiprocessing").current_process().daemon)
        assert list(daemonic.values()) == [False, False]  # the OCP may fork its starts
        yield client.scheduler.address


def test_expansion_wildcards_relative_and_random(tmp_path: Path) -> None:
    path = _study(
        tmp_path,
        """
name: expand
base: base.yaml
axes:
  - name: dz
    path: "task.waypoints.*.position.2"
    linspace: {start: 0, stop: 0.02, num: 3}
    relative: true
  - {path: simulation.payload_kg, values: [0, 1]}
methods: [toppra]
""",
    )
    points = expand(load_study(path))
    assert len(points) == 6 and points[1].params == {"dz": 0.0, "simulation.payload_kg": 1}
    data = points[4].data  # dz = 0.02, payload 0: both waypoints 2 cm up
    assert data is not None and data["simulation"]["payload_kg"] == 0
    assert data["task"]["waypoints"]["1"]["position"][2] == pytest.approx(0.27)
    assert data["task"]["waypoints"]["2"]["position"][2] == pytest.approx(0.17)
    assert len({p.digest for p in points}) == 6  # every point its own scenario
    rnd = path.with_name("rnd.yaml")
    rnd.write_text(
        "name: rnd\nbase: base.yaml\nmethods: [toppra]\n"
        "random: {samples: 5, seed: 3, ranges: {simulation.payload_kg: [0, 2]}}\n"
    )
    a, b = expand(load_study(rnd)), expand(load_study(rnd))
    assert [p.params for p in a] == [p.params for p in b]  # seeded
    assert all(0 <= p.params["simulation.payload_kg"] <= 2 for p in a)


def test_a_bad_study_exits_2_with_the_field_path_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    bad = _study(
        tmp_path / "in",
        GRID.format(name="bad").replace("task.waypoints.2.position.2", "robot.parms.tool_mass"),
    )
    out = tmp_path / "out"
    assert main(["sweep", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "axes[1].path" in err and "robot.parms" in err
    assert not out.exists() and sorted(os.listdir(tmp_path)) == ["in"]  # no lock file either
    with pytest.raises(ScenarioError, match=r"methods\[0\]: unknown method 'warp'"):
        load_study(_study(tmp_path / "in", GRID.format(name="b").replace("[toppra]", "[warp]")))


def test_a_four_point_study_end_to_end_then_again_without_work(
    tmp_path: Path, capsys: pytest.CaptureFixture, cluster: str
) -> None:
    study = _study(tmp_path, GRID.format(name="four"))
    out = tmp_path / "out"
    assert main(["sweep", str(study), "--out", str(out), "--scheduler", cluster, "--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert first["submitted"] == 4 and first["status_counts"] == {"ok": 4}
    assert first["cluster"] == f"scheduler {cluster} (2 workers at start)"
    records = _records(out)
    assert len(records) == 4 and {r["point"] for r in records} == {0, 1, 2, 3}
    assert len({r["worker"]["pid"] for r in records} - {os.getpid()}) >= 1
    r = records[0]
    assert r["metrics"]["verdict"] == "safe" and r["extra"]["planner_status"] == "ok"
    assert r["code_fingerprint"] == r["worker_code_fingerprint"]
    table = pyarrow_parquet.read_table(out / "table.parquet").to_pylist()
    assert [(row["point"], row["method"]) for row in table] == [(i, "toppra") for i in range(4)]
    assert all(row["cycle_time_s"] > 0.3 and row["unsafe_samples"] == 0 for row in table)
    assert {"x", "z", "max_speed_ratio", "limit_violations_total", "solve_time_s"} <= set(table[0])
    assert "| 0 | 0.5 | 0.12 | 0.572 s |" in (out / "report.md").read_text()
    assert (out / "fig_cycle_time_s_toppra.png").stat().st_size > 1000
    csv_before = (out / "table.csv").read_bytes()
    report_before = (out / "report.md").read_text()
    # the same study again: every record reused, no task submitted, no cluster started
    assert main(["sweep", str(study), "--out", str(out), "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["submitted"] == 0 and again["reused"] == 4 and again["cluster"] is None
    assert (out / "table.csv").read_bytes() == csv_before
    assert pyarrow_parquet.read_table(out / "table.parquet").to_pylist() == table
    assert (out / "report.md").read_text() == report_before


def _slow(spec: TaskSpec, upstream: TaskResult | None = None) -> TaskResult:
    """The real task after 1.5 s, so that a worker can be killed while it runs one."""
    time.sleep(1.5)
    return run_task(spec, upstream)


cloudpickle.register_pickle_by_value(sys.modules[__name__])  # _slow runs on the workers


def test_a_worker_killed_mid_task_loses_no_point_and_repeats_none(
    tmp_path: Path, cluster: str
) -> None:
    from distributed import Client

    study = load_study(_study(tmp_path, GRID.format(name="killed")))
    out = tmp_path / "out"
    killed: list[tuple[int, list[str]]] = []

    def kill_one() -> None:
        with Client(cluster, timeout="20s") as client:
            deadline = time.time() + 60
            while time.time() < deadline and not killed:
                running = client.run(
                    lambda dask_worker: (os.getpid(), [t.key for t in dask_worker.state.executing])
                )
                for pid, keys in running.values():
                    if any(str(k).startswith("sweep-") for k in keys):
                        time.sleep(0.5)  # well inside the task's 1.5 s
                        os.kill(pid, signal.SIGKILL)
                        killed.append((pid, [str(k) for k in keys]))
                        return
                time.sleep(0.1)

    killer = threading.Thread(target=kill_one, daemon=True)
    killer.start()
    summary = run_study(study, out, scheduler=cluster, quiet=True, work=_slow)
    killer.join(timeout=5)
    assert killed, "no worker was running a task"
    pid, keys = killed[0]
    records = _records(out)
    assert summary.counts == {"ok": 4} and len(records) == 4
    assert sorted(r["point"] for r in records) == [0, 1, 2, 3]  # every point exactly once
    rerun = {r["key"]: r for r in records}
    for key in keys:  # the killed task ran again, elsewhere
        assert rerun[key.removeprefix("sweep-toppra-")]["worker"]["pid"] != pid
    table = pyarrow_parquet.read_table(out / "table.parquet").to_pylist()
    assert sorted(row["point"] for row in table) == [0, 1, 2, 3]


def test_infeasible_and_invalid_points_are_recorded_with_their_diagnosis(
    tmp_path: Path, cluster: str
) -> None:
    path = _study(
        tmp_path,
        "name: limits\nbase: base.yaml\nmethods: [toppra]\n"
        "axes: [{path: robot.limits.tau_scale, values: [1.0, 0.01, -1.0]}]\n",
    )
    out = tmp_path / "out"
    summary = run_study(load_study(path), out, scheduler=cluster, quiet=True)
    assert summary.counts == {"ok": 1, "infeasible": 1, "invalid": 1}
    by_point = {r["point"]: r for r in _records(out)}
    assert by_point[1]["status"] == "infeasible"
    assert by_point[1]["diagnosis"]["type"] == "PlannerError"
    assert "no feasible retiming" in by_point[1]["diagnosis"]["message"]
    assert by_point[1]["diagnosis"]["failing_groups"] == ["toppra path constraints"]
    assert by_point[2]["status"] == "invalid"
    assert "robot.limits.tau_scale: got -1" in by_point[2]["diagnosis"]["message"]
    rows = pyarrow_parquet.read_table(out / "table.parquet").to_pylist()
    assert [row["status"] for row in rows] == ["ok", "infeasible", "invalid"]
    assert rows[1]["cycle_time_s"] is None and "PlannerError" in rows[1]["diagnosis"]
    assert "**infeasible**" in (out / "report.md").read_text()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def scheduler(tmp_path: Path) -> Any:
    """``dask scheduler`` and one ``dask worker`` (non-daemonic, as the studies page says),
    started as separate processes from the venv's bin and torn down after the test."""
    from distributed import Client

    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    logs = [open(tmp_path / f"{n}.log", "w") for n in ("scheduler", "worker")]  # noqa: SIM115
    procs = [
        subprocess.Popen(
            [
                str(BIN / "dask"),
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                str(port),
                "--no-dashboard",
            ],
            stdout=logs[0],
            stderr=subprocess.STDOUT,
            env=env,
        )
    ]
    try:
        procs.append(
            subprocess.Popen(
                [str(BIN / "dask"), "worker", address, "--nthreads", "1", "--no-dashboard"],
                stdout=logs[1],
                stderr=subprocess.STDOUT,
                env=env,
            )
        )
        deadline = time.time() + 60
        while True:
            try:
                with Client(address, timeout="2s") as c:
                    if c.scheduler_info()["workers"]:
                        break
            except (OSError, TimeoutError):
                pass
            assert time.time() < deadline, "the scheduler and worker did not come up"
            time.sleep(0.3)
        yield address
    finally:
        for p in reversed(procs):
            p.send_signal(signal.SIGTERM)
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
        for f in logs:
            f.close()


def test_a_scheduler_started_separately(
    tmp_path: Path, scheduler: str, capsys: pytest.CaptureFixture
) -> None:
    study = _study(tmp_path, GRID.format(name="remote").replace("[0.12, 0.15]", "[0.15]"))
    out = tmp_path / "out"
    assert main(["sweep", str(study), "--scheduler", scheduler, "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["cluster"].startswith(f"scheduler {scheduler}")
    assert summary["submitted"] == 2 and summary["status_counts"] == {"ok": 2}
    records = _records(out)
    assert {r["worker"]["pid"] for r in records}.isdisjoint({os.getpid()})
    assert all(r["worker"]["address"].startswith("tcp://127.0.0.1:") for r in records)
    assert len(jobs_of(load_study(study))) == 2


def test_a_worker_with_one_core_runs_the_starts_one_after_another(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The engine forks an OCP's starts only where a worker has two cores or more (its own
    LocalCluster; a scheduler's workers always); an OCP task without forked starts runs in a
    daemonic process (nothing to fork), passes ``parallel=False`` to the planner and records
    it."""
    import planner.api
    from safemotion_app.sweep.engine import forks_starts

    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    assert [forks_starts(None, w) for w in (None, 1, 2)] == [False, True, False]
    assert forks_starts("tcp://127.0.0.1:8786", 2)
    monkeypatch.setattr(os, "cpu_count", lambda: 8)
    assert forks_starts(None, 4) and not forks_starts(None, 5)

    make_plan, seen = planner.api.make_plan, []

    def planned(sc: Any, method: str, quiet: bool = False, parallel: bool = True) -> Any:
        seen.append((method, parallel))
        return make_plan(sc, "toppra", quiet=quiet)  # a real plan, cheaply

    monkeypatch.setattr(planner.api, "make_plan", planned)
    monkeypatch.setattr(
        __import__("multiprocessing").current_process(), "daemon", True, raising=False
    )
    study = load_study(_study(tmp_path, GRID.format(name="serial")))
    point = expand(study)[0]
    spec = TaskSpec("k", "serial", 0, point.params, "ocp", point.data, point.digest)
    refused = run_task(spec).record
    assert refused["status"] == "error" and "daemonic" in refused["diagnosis"]["message"]
    serial = TaskSpec("k", "serial", 0, point.params, "ocp", point.data, point.digest, False, False)
    # the lower bound forks its relaxations' starts even without parallel_starts
    oracle = dataclasses.replace(serial, method="oracle")
    assert "daemonic" in run_task(oracle).record["diagnosis"]["message"]
    record = run_task(serial).record
    assert record["status"] == "ok", record["diagnosis"]
    assert record["extra"]["parallel_starts"] is False
    assert seen == [("ocp", False)]
