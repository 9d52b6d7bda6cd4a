"""Run a study on Dask distributed: one task per (point, method), records as results arrive.

:func:`run_study` expands the study, reuses every record already in ``<out>/points/`` under the
same key (resume), submits the rest to a Dask cluster (an in-process ``LocalCluster`` of
worker processes, or a running scheduler by address), writes each record atomically as its
task completes (``as_completed``), then the table, the figures and ``report.md``.

Nothing lost, nothing twice: a task is a pure function of its inputs (the record is written by
the client, atomically, under a key of the scenario, the method and the code), submitted with
``retries=2``; a worker that dies mid-task has its task rescheduled on another worker by the
scheduler; a task that never returns (its workers died more often than the scheduler allows,
``distributed.scheduler.allowed-failures``) is recorded ``lost`` and submitted again by the
next run, like a solve stopped by its time limit
(:func:`~safemotion_app.sweep.records.reusable`). A point's own failure is its record
(:mod:`safemotion_app.sweep.tasks`), never an exception of the study.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, TextIO

from distributed import WorkerPlugin

from safemotion.exceptions import SafemotionError
from safemotion_app.sweep import records as rec
from safemotion_app.sweep.study import Point, Study, expand
from safemotion_app.sweep.tasks import TRACKED, TaskResult, TaskSpec, code_fingerprint, run_task

Work = Callable[..., TaskResult]


class WarmUp(WorkerPlugin):  # type: ignore[misc]
    """A Dask worker plugin: :func:`~safemotion_app.sweep.tasks.warm_up` on every worker,
    those that join or restart later included."""

    name = "safemotion-sweep-warm-up"

    def __init__(self, methods: tuple[str, ...]) -> None:
        self.methods = methods

    def setup(self, worker: Any) -> None:
        from safemotion_app.sweep.tasks import warm_up

        warm_up(self.methods)


@dataclass(frozen=True)
class Job:
    """One (point, method) of a study and its record key."""

    point: Point
    method: str
    key: str


@dataclass
class SweepSummary:
    """What a run did (``--json`` prints :meth:`to_json`)."""

    study: str
    out_dir: Path
    points: int
    jobs: int
    reused: int = 0
    submitted: int = 0
    cluster: str | None = None
    counts: dict[str, int] = field(default_factory=dict)
    wall_time_s: float = 0.0
    files: dict[str, Any] = field(default_factory=dict)
    code_fingerprint: str = ""

    def to_json(self) -> dict[str, Any]:
        return {
            "study": self.study,
            "out_dir": str(self.out_dir),
            "points": self.points,
            "tasks": self.jobs,
            "reused": self.reused,
            "submitted": self.submitted,
            "cluster": self.cluster,
            "status_counts": self.counts,
            "wall_time_s": self.wall_time_s,
            "code_fingerprint": self.code_fingerprint,
            "files": self.files,
        }


def jobs_of(study: Study, fingerprint: str | None = None) -> list[Job]:
    """Every (point, method) of ``study`` with its record key, points first."""
    fp = fingerprint or code_fingerprint()
    return [
        Job(p, m, rec.record_key(p.digest, m, fp))
        for p in expand(study)
        for m in study.spec.methods
    ]


class Progress:
    """One ``\r`` line on stderr: done / failed / total and the ETA of the tasks left (each
    left task at the mean wall time of its method's finished ones, else of all finished ones,
    over the workers)."""

    def __init__(
        self, label: str, methods: list[str], workers: int, stream: TextIO | None = None
    ) -> None:
        self.label, self.stream = label, stream or sys.stderr
        self.left = Counter(methods)
        self.total, self.workers = len(methods), max(1, workers)
        self.done = self.failed = 0
        self.times: dict[str, list[float]] = {}
        self.t0 = time.perf_counter()

    def update(self, method: str, failed: bool, wall_time_s: float | None) -> None:
        self.done += 1
        self.failed += int(failed)
        self.left[method] -= 1
        if wall_time_s is not None:
            self.times.setdefault(method, []).append(wall_time_s)
        elapsed = time.perf_counter() - self.t0
        every = [t for ts in self.times.values() for t in ts]
        mean_all = sum(every) / len(every) if every else elapsed / self.done
        work = sum(
            n * (sum(self.times[m]) / len(self.times[m]) if self.times.get(m) else mean_all)
            for m, n in self.left.items()
        )
        print(
            f"\r[sweep {self.label}] {self.done}/{self.total} done, {self.failed} failed, "
            f"elapsed {_duration(elapsed)}, ETA {_duration(work / self.workers)}   ",
            end="",
            file=self.stream,
            flush=True,
        )

    def close(self) -> None:
        if self.done:
            print(file=self.stream, flush=True)


def _duration(s: float) -> str:
    s = int(round(s))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{(s % 3600) // 60:02d}m"


def forks_starts(scheduler: str | None, workers: int | None) -> bool:
    """Whether the OCP tasks fork their starts: on this machine's ``LocalCluster``, when each
    worker has two cores or more (``--workers 2`` on 2 cores runs each point's starts one
    after another: two points at a time, one process per core, instead of four processes on
    two cores); on a scheduler's workers (their cores unknown here), yes."""
    if scheduler is not None:
        return True
    cores = os.cpu_count() or 1
    return cores // (workers or cores) >= 2


@contextlib.contextmanager
def open_client(scheduler: str | None, workers: int | None) -> Iterator[tuple[Any, str]]:
    """A Dask client: to ``scheduler`` if given, else to an in-process ``LocalCluster`` of
    ``workers`` (default: cores) single-threaded, non-daemonic worker processes (the OCP may
    fork its multistart pool in them)."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise SafemotionError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        with client:
            n = len(client.scheduler_info().get("workers", {}))
            yield client, f"scheduler {scheduler} ({n} workers at start)"
        return
    n = workers or os.cpu_count() or 1
    with (
        dask.config.set({"distributed.worker.daemon": False}),
        LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client, f"LocalCluster of {n} worker process{'es' if n > 1 else ''}"


def _final(result: TaskResult, fingerprint: str) -> dict[str, Any]:
    """The record of a returned task: schema fields added; a worker whose code differs from
    this client's makes it an ``error`` (its numbers belong to other code)."""
    r = dict(result.record)
    r["code_fingerprint"] = fingerprint
    r["finished_utc"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
    theirs = r.get("worker_code_fingerprint")
    if theirs != fingerprint:
        r["status"] = "error"
        r["diagnosis"] = {
            "type": "CodeMismatch",
            "message": f"the worker runs other code (fingerprint {str(theirs)[:12]}, this client "
            f"{fingerprint[:12]}): install the same safemotion on every worker",
        }
        r["metrics"], r["extra"] = None, {}
    return r


def _lost(job: Job, study: Study, exc: BaseException, fingerprint: str) -> dict[str, Any]:
    return {
        "key": job.key,
        "study": study.name,
        "point": job.point.index,
        "params": job.point.params,
        "method": job.method,
        "scenario_sha256": job.point.digest,
        "status": "lost",
        "metrics": None,
        "extra": {},
        "diagnosis": {"type": type(exc).__name__, "message": str(exc)},
        "wall_time_s": None,
        "worker": None,
        "code_fingerprint": fingerprint,
    }


def _invalid(job: Job, study: Study, fingerprint: str) -> dict[str, Any]:
    r = _lost(job, study, ValueError(job.point.error), fingerprint)
    r["status"], r["diagnosis"]["type"] = "invalid", "PathError"
    return r


def _spec(job: Job, study: Study, keep_plan: bool, parallel_starts: bool) -> TaskSpec:
    assert job.point.data is not None
    return TaskSpec(
        key=job.key,
        study=study.name,
        point=job.point.index,
        params=job.point.params,
        method=job.method,
        data=job.point.data,
        digest=job.point.digest,
        keep_plan=keep_plan,
        parallel_starts=parallel_starts,
    )


def _submit_all(
    client: Any,
    study: Study,
    jobs: list[Job],
    records: dict[str, dict[str, Any]],
    out_dir: Path,
    work: Work,
    retries: int,
    fingerprint: str,
    progress: Progress | None,
    parallel_starts: bool = True,
) -> None:
    """Submit ``jobs`` (a tracked method after the point's plan task, which hands it the
    Plan) and write each record as its task completes; ``parallel_starts``: the OCP tasks
    fork their starts (:class:`~safemotion_app.sweep.tasks.TaskSpec`)."""
    from distributed import as_completed

    by_point: dict[tuple[int, str], Job] = {(j.point.index, j.method): j for j in jobs}
    needed = {
        (j.point.index, TRACKED[j.method])
        for j in jobs
        if j.method in TRACKED and (j.point.index, TRACKED[j.method]) in by_point
    }
    futures: dict[Any, Job] = {}
    plan_futures: dict[tuple[int, str], Any] = {}
    ordered = sorted(jobs, key=lambda j: j.method in TRACKED)  # plans first
    for job in ordered:
        keep = (job.point.index, job.method) in needed
        args: list[Any] = [_spec(job, study, keep, parallel_starts)]
        if job.method in TRACKED and (job.point.index, TRACKED[job.method]) in plan_futures:
            args.append(plan_futures[(job.point.index, TRACKED[job.method])])
        fut = client.submit(
            work, *args, retries=retries, pure=False, key=f"sweep-{job.method}-{job.key}"
        )
        futures[fut] = job
        if keep:
            plan_futures[(job.point.index, job.method)] = fut
    for fut in as_completed(list(futures)):
        job = futures[fut]
        try:
            record = _final(fut.result(), fingerprint)
        except Exception as exc:  # noqa: BLE001 - a lost task is a record, not a crash
            record = _lost(job, study, exc, fingerprint)
        rec.write_record(out_dir, record)
        records[job.key] = record
        if progress is not None:
            progress.update(job.method, record["status"] != "ok", record.get("wall_time_s"))
        if (job.point.index, job.method) not in needed:
            fut.release()


def run_study(
    study: Study,
    out_dir: Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    quiet: bool = False,
    work: Work = run_task,
    retries: int = 2,
) -> SweepSummary:
    """Run ``study`` into ``out_dir`` (checked and locked by the caller) and write its
    records, table, figures and report.

    Args:
        scheduler: A Dask scheduler address (``tcp://host:port``); None: an in-process
            ``LocalCluster`` of ``workers`` processes (default: cores).
        quiet: No progress on stderr.
        work: The task function (default :func:`~safemotion_app.sweep.tasks.run_task`;
            benchmarks and tests pass a wrapper).
        retries: Dask retries per task.

    Returns:
        The summary; no cluster is started when every record already exists.
    """
    from safemotion_app.report.study import write_report
    from safemotion_app.report.study_figures import write_figures

    t0 = time.perf_counter()
    fingerprint = code_fingerprint()
    jobs = jobs_of(study, fingerprint)
    out_dir = Path(out_dir)
    summary = SweepSummary(
        study.name,
        out_dir,
        len({j.point.index for j in jobs}),
        len(jobs),
        code_fingerprint=fingerprint,
    )
    records: dict[str, dict[str, Any]] = {}
    pending: list[Job] = []
    for job in jobs:
        old = rec.read_record(out_dir, job.key)
        if old is not None and rec.reusable(old):
            records[job.key] = old
        elif job.point.data is None:  # the substitution itself failed: no task
            records[job.key] = _invalid(job, study, fingerprint)
            rec.write_record(out_dir, records[job.key])
        else:
            pending.append(job)
    summary.reused = sum(1 for j in jobs if j.key in records)
    summary.submitted = len(pending)
    if pending:
        with open_client(scheduler, workers) as (client, where):
            summary.cluster = where
            forks = forks_starts(scheduler, workers)
            client.register_plugin(WarmUp(tuple(study.spec.methods)))
            if not quiet:
                print(
                    f"[sweep {study.name}] {summary.points} points x {len(study.spec.methods)} "
                    f"methods = {len(jobs)} tasks: {summary.reused} reused, {len(pending)} to "
                    f"run on {where} (OCP starts "
                    f"{'forked' if forks else 'one after another in each worker'})",
                    file=sys.stderr,
                    flush=True,
                )
            n_workers = len(client.scheduler_info().get("workers", {}))
            methods = [j.method for j in pending]
            progress = None if quiet else Progress(study.name, methods, n_workers)
            try:
                _submit_all(
                    client,
                    study,
                    pending,
                    records,
                    out_dir,
                    work,
                    retries,
                    fingerprint,
                    progress,
                    forks,
                )
            finally:
                if progress is not None:
                    progress.close()
    ordered = [records[j.key] for j in jobs]
    for r in ordered:
        summary.counts[r["status"]] = summary.counts.get(r["status"], 0) + 1
    rows = rec.table_rows(ordered, study.columns, study.spec.metrics)
    parquet, csv_path = rec.write_table(out_dir, rows)
    figures = write_figures(study, rows, out_dir)
    summary.wall_time_s = time.perf_counter() - t0
    stale = rec.stale_records(out_dir, (j.key for j in jobs))
    report = write_report(study, ordered, rows, figures, out_dir, len(stale))
    summary.files = {
        "records": str(out_dir / "points"),
        "table_parquet": str(parquet),
        "table_csv": str(csv_path),
        "figures": [str(f) for f in figures],
        "report": str(report),
    }
    return summary
