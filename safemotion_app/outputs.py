"""Where commands write: output paths checked before any work, locks, complete folders.

* :func:`check_out_dir` / :func:`check_out_file`: an ``--out`` that cannot be written (under a
  regular file, a directory given where a file is expected, a file where a folder is
  expected, a read-only folder) is invalid input (exit 2), raised before any solve or
  simulation.
* :func:`locked_dir` / :func:`locked_file`: one writer per output. A folder's lock is
  ``<parent>/.<name>.lock``, a file's ``<folder>/.<file name>.lock``, both taken with
  ``fcntl.flock`` (released by the kernel when the process ends, however it ends). A file
  writer holds its folder's lock shared, so ``plan`` and ``compare`` on the same
  ``results/<scenario>`` exclude each other while two ``plan --method`` into the same folder
  do not. A second writer fails at once with :class:`OutputBusyError` (exit 2) naming the
  process that holds the lock. The last holder removes the lock file when it is done.
* :func:`staged_dir`: ``compare`` writes into ``<parent>/.<name>.partial-<pid>`` and moves it
  into place when the run is complete: an interrupted or killed run leaves the previous
  folder as it was (the hidden partial folder is removed by the next run on that target).
  Files of the previous folder that the new run does not write (other commands' Logs, Plans
  not solved again) are carried over, as when the run wrote in place.
* :func:`quiet_mujoco_log`: MuJoCo's warnings go to stderr only, never to a
  ``MUJOCO_LOG.TXT`` in the user's working directory.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import sys
from collections.abc import Iterator
from pathlib import Path

from safemotion.exceptions import SafemotionError

LOCK_SUFFIX = ".lock"


class OutputBusyError(SafemotionError):
    """Another command is writing the same output (exit 2)."""


def _blocking_ancestor(path: Path) -> Path | None:
    """The first existing ancestor of ``path`` that is not a directory, if any."""
    for parent in [path, *path.parents]:
        if parent.exists():
            return None if parent.is_dir() else parent
    return None


def _writable_parent(path: Path, flag: str) -> None:
    for parent in path.parents:
        if parent.exists():
            if not os.access(parent, os.W_OK | os.X_OK):
                raise SafemotionError(f"{flag}: {path}: folder {parent} is not writable")
            return


def check_out_dir(path: str | Path, flag: str = "--out") -> Path:
    """``path`` as an output folder: absent (created later) or an existing folder."""
    p = Path(path)
    block = _blocking_ancestor(p)
    if block == p:
        raise SafemotionError(f"{flag}: {p} is a file (expected a folder to write into)")
    if block is not None:
        raise SafemotionError(
            f"{flag}: {p}: {block} is a file, not a folder (expected a folder to write into)"
        )
    _writable_parent(p / "x", flag)
    return p


def check_out_file(path: str | Path, flag: str = "--out", suffix: str = ".npz") -> Path:
    """``path`` as an output file (``suffix`` appended as the artifact writers do): not a
    folder, not under a file. Returns the path that will be written."""
    p = Path(path)
    if p.is_dir():
        raise SafemotionError(f"{flag}: {p} is a folder (expected a file name, e.g. {p}/x{suffix})")
    if suffix and p.suffix != suffix:
        p = p.with_name(p.name + suffix)
        if p.is_dir():
            raise SafemotionError(f"{flag}: {p} is a folder (expected a file name)")
    block = _blocking_ancestor(p.parent)
    if block is not None:
        raise SafemotionError(
            f"{flag}: {path}: {block} is a file, not a folder (expected a path in a folder)"
        )
    _writable_parent(p, flag)
    return p


def _lock_path(target: Path) -> Path:
    # absolute first: the folder lock of a bare file name ("x.csv", parent ".") is then named
    # after the folder, not "..lock"
    target = Path(os.path.abspath(target))
    return target.parent / f".{target.name}{LOCK_SUFFIX}"


@contextlib.contextmanager
def _flock(target: Path, exclusive: bool, what: str) -> Iterator[None]:
    lock = _lock_path(target)
    lock.parent.mkdir(parents=True, exist_ok=True)
    fd = _take(lock, exclusive, f"{what} {target}")
    try:
        if exclusive:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        _release(lock, fd)


def _take(lock: Path, exclusive: bool, what: str) -> int:
    """The open, locked descriptor of ``lock`` (created if absent). A lock file its last
    holder removed between our open and our lock is not the lock any more: open again."""
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, (fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH) | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise OutputBusyError(
                f"{what} is being written by another safemotion command (pid {holder}, lock "
                f"{lock}): wait for it to finish or choose another --out"
            ) from None
        try:
            st = os.stat(lock)
            mine = os.fstat(fd)
            if (st.st_dev, st.st_ino) == (mine.st_dev, mine.st_ino):
                return fd
        except FileNotFoundError:
            pass
        os.close(fd)


def _release(lock: Path, fd: int) -> None:
    """Release the lock; remove its file first when no other command holds it (so no empty
    ``.lock`` file is left behind), which needs the lock exclusively: a shared holder whose
    upgrade fails leaves the file to the others."""
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        pass
    else:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(lock)
    finally:
        os.close(fd)  # releases the lock


@contextlib.contextmanager
def locked_dir(out_dir: Path) -> Iterator[None]:
    """Hold ``out_dir``'s lock exclusively (:class:`OutputBusyError` if held)."""
    with _flock(Path(out_dir), True, "output folder"):
        yield


@contextlib.contextmanager
def locked_file(path: Path) -> Iterator[None]:
    """Hold ``path``'s lock exclusively and its folder's lock shared."""
    path = Path(path)
    with _flock(path.parent, False, "output folder"), _flock(path, True, "output file"):
        yield


@contextlib.contextmanager
def staged_dir(out_dir: Path) -> Iterator[Path]:
    """A fresh hidden folder next to ``out_dir``, moved into place when the block completes;
    removed (``out_dir`` untouched) when it raises or is interrupted. Hold
    :func:`locked_dir` around it."""
    out_dir = Path(out_dir)
    parent = out_dir.parent
    parent.mkdir(parents=True, exist_ok=True)
    for stale in parent.glob(f".{out_dir.name}.partial-*"):  # left by a killed run
        shutil.rmtree(stale, ignore_errors=True)
    for stale in parent.glob(f".{out_dir.name}.old-*"):
        shutil.rmtree(stale, ignore_errors=True)
    stage = parent / f".{out_dir.name}.partial-{os.getpid()}"
    stage.mkdir()
    try:
        yield stage
        _carry_over(out_dir, stage)
        if out_dir.exists():
            old = parent / f".{out_dir.name}.old-{os.getpid()}"
            os.rename(out_dir, old)
            os.rename(stage, out_dir)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(stage, out_dir)
    finally:
        if stage.exists():
            shutil.rmtree(stage, ignore_errors=True)


def _carry_over(old: Path, new: Path) -> None:
    """Hard-link (else copy) every entry of ``old`` that ``new`` lacks, except lock files."""
    if not old.is_dir():
        return
    for src in old.iterdir():
        dst = new / src.name
        if dst.exists() or (src.name.startswith(".") and src.name.endswith(LOCK_SUFFIX)):
            continue
        if src.is_dir():
            shutil.copytree(src, dst)
            continue
        try:
            os.link(src, dst)
        except OSError:
            shutil.copy2(src, dst)


def quiet_mujoco_log() -> None:
    """MuJoCo's log to the console (stderr) only: no ``MUJOCO_LOG.TXT`` in the working
    directory (MuJoCo's default writes one there on every warning or error)."""
    try:
        import mujoco
    except ImportError:  # pragma: no cover - mujoco is a dependency
        return
    config = getattr(mujoco, "MjLogConfig", None)
    if config is None:  # pragma: no cover - older MuJoCo: its warning hook instead
        mujoco.set_mju_user_warning(lambda msg: print(f"MuJoCo: {msg}", file=sys.stderr))
        return
    c = config.get()
    c.logto_file = False
    c.set()
