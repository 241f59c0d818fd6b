"""Atomic writing of result files: a crash never leaves a half-written file under its name.

A temporary file in the target's directory is written completely, flushed to disk and then
renamed onto the target; a failed write (disk full, …) removes the temporary file and raises
:class:`~semiflex.errors.OutputError`. Used by every writer of semiflex (networks, figures,
reports, checkpoints); :mod:`semiflex.store` re-exports these names.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from typing import Any, Callable, Iterator

from semiflex.errors import InputError, OutputError, SemiflexError

__all__ = ["atomic_path", "atomic_write", "atomic_write_text", "atomic_write_bytes"]


def _default_file_mode() -> int:
    """Permissions a plainly created file would get (0o666 minus the umask)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return 0o666 & ~int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    old = os.umask(0o022)
    os.umask(old)
    return 0o666 & ~old


def _fsync_path(path: str, directory: bool = False) -> None:
    """fsync a file (errors raise: a file that may not be on disk must not replace the target)
    or a folder (best effort: some file systems cannot open or fsync folders)."""
    try:
        fd = os.open(path, os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0))
    except OSError:
        if directory:
            return
        raise
    try:
        os.fsync(fd)
    except OSError as exc:
        # EINVAL/ENOTSUP: this file system has no fsync (nothing more durable is possible)
        if not directory and exc.errno not in (errno.EINVAL, getattr(errno, "ENOTSUP", errno.EINVAL)):
            raise
    finally:
        os.close(fd)


def _output_error(path, exc: OSError) -> OutputError:
    """The OutputError for a failed write of ``path`` (the temporary file is already gone)."""
    why = exc.strerror or str(exc) or type(exc).__name__
    hint = {errno.ENOSPC: " (the disk is full)", getattr(errno, "EDQUOT", -1): " (disk quota exceeded)",
            errno.EROFS: " (read-only file system)"}.get(exc.errno, "")
    return OutputError(f"cannot write {os.fspath(path)}: {why}{hint}; nothing was written "
                       f"(an earlier file of that name is unchanged)")


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, durable: bool = True) -> Iterator[str]:
    """Context manager yielding a temporary path to write in place of ``path``.

    The temporary file lives in the target's directory and keeps its extension (so
    tools that infer the format from the name, e.g. ``savefig``, work). When the block
    ends normally the file is flushed to disk (``durable``), given ordinary permissions
    and renamed onto ``path`` with :func:`os.replace` (atomic on POSIX and Windows); if
    the block raises (including KeyboardInterrupt) the temporary file is removed, any
    existing file at ``path`` is left untouched, and the exception propagates — except
    an OSError (disk full, quota, read-only, I/O error), which becomes
    :class:`~semiflex.errors.OutputError` (also an OSError) naming ``path``::

        with atomic_path("fig.png") as tmp:
            fig.savefig(tmp)
    """
    target = os.path.abspath(os.fspath(path))
    directory, name = os.path.split(target)
    if not os.path.isdir(directory):
        raise InputError(f"cannot write {path}: the folder {directory} does not exist")
    if os.path.isdir(target):
        raise InputError(f"cannot write {path}: it is a folder")
    suffix = os.path.splitext(name)[1]
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{name}.tmp-", suffix=suffix, dir=directory)
    except OSError as exc:
        raise _output_error(path, exc) from None
    os.close(fd)
    try:
        yield tmp
        try:
            mode = os.stat(target).st_mode & 0o7777
        except OSError:
            mode = _default_file_mode()
        os.chmod(tmp, mode)
        if durable:
            _fsync_path(tmp)
        os.replace(tmp, target)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and not isinstance(exc, SemiflexError):
            raise _output_error(path, exc) from None
        raise
    if durable:
        _fsync_path(directory, directory=True)


def atomic_write(path: str | os.PathLike, writer_fn: Callable[[str], Any], *,
                 durable: bool = True) -> str:
    """Write a file atomically: ``writer_fn(tmp_path)`` writes the complete file at the
    temporary path it is given, which then replaces ``path`` (see :func:`atomic_path`).

    Works for any file type (HDF5, JSON, CSV, PNG, ...). Returns ``path`` as a string.
    """
    with atomic_path(path, durable=durable) as tmp:
        writer_fn(tmp)
    return os.fspath(path)


def atomic_write_text(path: str | os.PathLike, text: str, *, encoding: str = "utf-8",
                      durable: bool = True) -> str:
    """Write ``text`` to ``path`` atomically."""
    def writer(tmp: str) -> None:
        with open(tmp, "w", encoding=encoding, newline="") as fh:
            fh.write(text)
    return atomic_write(path, writer, durable=durable)


def atomic_write_bytes(path: str | os.PathLike, data: bytes, *, durable: bool = True) -> str:
    """Write ``data`` to ``path`` atomically."""
    def writer(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            fh.write(data)
    return atomic_write(path, writer, durable=durable)
