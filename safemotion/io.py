"""Atomic file writing: a file is either fully written or not there at all.

Every artifact safemotion writes (Plans, Logs, reports under ``results/``) goes through
this module. Data are first written to a hidden temporary file in the *same directory*
as the target (so the final rename never crosses a file system), flushed to disk, and
then renamed onto the target with :func:`os.replace`, which is atomic on POSIX and
Windows. A reader therefore sees either the old file or the complete new one, never a
half-written file. If writing fails, the temporary file is removed and the target is
left untouched.

Only a hard kill (SIGKILL, power loss) between creating and renaming the temporary file
can leave one behind; such files are hidden and named ``.<target name>.<random>.tmp<ext>``.

Reading: :func:`regular_file` is the gate every trajectory file passes before it is opened:
only a regular file (a symbolic link to one is followed) of at most :data:`MAX_FILE_BYTES`
is read; a FIFO, a device, a socket or a directory is refused at once (opening a FIFO would
block, a device like ``/dev/zero`` never ends).
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = [
    "MAX_FILE_BYTES",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "regular_file",
]

#: The largest trajectory file the readers open [bytes] (1 GiB): ``safemotion evaluate
#: --max-file-mb`` raises it.
MAX_FILE_BYTES: int = 1 << 30

# Read once at import (reading the umask means setting it, which is not thread-safe).
_UMASK = os.umask(0o022)
os.umask(_UMASK)


def _target_mode(path: Path) -> int:
    """Permission bits for the new file: those of the file it replaces, else the umask's."""
    try:
        return stat.S_IMODE(path.stat().st_mode)
    except OSError:
        return 0o666 & ~_UMASK


def _fsync_file(path: Path) -> None:
    """Flush a file's data to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(directory: Path) -> None:
    """Flush a directory entry (the rename) to disk; a no-op where unsupported."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # e.g. Windows cannot open directories
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], *, durable: bool = True) -> Iterator[Path]:
    """Yield a temporary path that replaces ``path`` only if the block succeeds.

    The temporary file is created (empty) in the same directory as ``path`` and keeps
    the target's extension, so libraries that look at the extension behave the same.
    Parent directories of ``path`` are created if missing.

    On normal exit of the ``with`` block the temporary file is renamed onto ``path``
    with :func:`os.replace`. If the block raises (any exception, including
    ``KeyboardInterrupt``) or the rename fails, the temporary file is removed, ``path``
    is left as it was, and the exception propagates.

    Example:
        >>> with atomic_path("results/run.npz") as tmp:  # doctest: +SKIP
        ...     with open(tmp, "wb") as f:
        ...         np.savez(f, x=x)

    Args:
        path: Final destination of the file.
        durable: If True, fsync the file before and its directory after the rename, so
            the new content survives a power loss. Set False for scratch files.

    Yields:
        The temporary path to write to. Write to it by *path*; do not move it.
    """
    target = Path(path)
    directory = target.parent
    directory.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(
        dir=directory, prefix=f".{target.name}.", suffix=f".tmp{target.suffix}"
    )
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        os.chmod(tmp, _target_mode(target))
        yield tmp
        if durable:
            _fsync_file(tmp)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    if durable:
        _fsync_dir(directory)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes, *, durable: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path`).

    Args:
        path: Destination file; parent directories are created.
        data: The complete file content.
        durable: fsync before and after the rename.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    target = Path(path)
    with atomic_path(target, durable=durable) as tmp, open(tmp, "wb") as f:
        f.write(data)
    return target


def atomic_write_text(
    path: str | os.PathLike[str], text: str, *, encoding: str = "utf-8", durable: bool = True
) -> Path:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_path`).

    The text is written as-is (no newline translation), encoded with ``encoding``.

    Args:
        path: Destination file; parent directories are created.
        text: The complete file content.
        encoding: Text encoding.
        durable: fsync before and after the rename.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    return atomic_write_bytes(path, text.encode(encoding), durable=durable)


def regular_file(path: str | os.PathLike[str], max_bytes: int = MAX_FILE_BYTES) -> Path:
    """``path`` if it is a regular file of at most ``max_bytes`` bytes, checked with one
    ``stat`` (nothing is opened).

    Raises:
        ArtifactError: The file does not exist, is not a regular file (a FIFO, a device, a
            socket, a directory), or is larger than ``max_bytes`` (the message names the
            limit and ``--max-file-mb``).
    """
    from safemotion.exceptions import ArtifactError

    p = Path(path)
    try:
        st = os.stat(p)
    except OSError as exc:
        raise ArtifactError(f"{p}: cannot read: {exc.strerror or exc}") from None
    mode = st.st_mode
    if not stat.S_ISREG(mode):
        kind = (
            "a directory"
            if stat.S_ISDIR(mode)
            else "a FIFO (named pipe)"
            if stat.S_ISFIFO(mode)
            else "a device"
            if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
            else "a socket"
            if stat.S_ISSOCK(mode)
            else "not a regular file"
        )
        raise ArtifactError(f"{p}: is {kind}; only regular files are read")
    if st.st_size > max_bytes:
        raise ArtifactError(
            f"{p}: {st.st_size / 2**20:.4g} MiB, more than the limit of {max_bytes / 2**20:.4g} "
            "MiB for a trajectory file (safemotion evaluate --max-file-mb N raises it)"
        )
    return p
