"""One rule for every HDF5 file semiflex reads, and one way of writing them.

Reading (:func:`open_h5_readonly`): an HDF5 file handed to semiflex is untrusted, and HDF5
can make a file read *other* files. Before any attribute or dataset is read, the file must

* be a regular file (checked with ``os.stat`` before HDF5 opens it: a FIFO would block the
  open forever, a device such as ``/dev/zero`` is endless);
* be self-contained: every link is a hard link (no external links, which open another
  file, no soft links, which semiflex never writes, and no user-defined link types); no
  dataset stores its raw data in external files (``Dataset.external``, e.g. a dataset
  backed by ``/dev/zero`` or by a FIFO, which hangs the read); no dataset is virtual
  (``Dataset.is_virtual``: its data are mapped from other files).

A file breaking the rule raises :class:`~semiflex.errors.InputError` naming the file and the
first offending entries; nothing is read from it. The walk visits at most
``MAX_LINKS`` links, so a file declaring millions of objects is refused rather than walked.

Integrity (:func:`check_header`, after the open): every semiflex file carries the same header, and
one function checks it for all of them (network files and the network group inside a checkpoint,
study run files, kinetic results, checkpoints): the attribute ``format`` names the file's kind,
``format_version`` is a version this code reads, ``complete`` (written last) is a true boolean, and
every non-scalar dataset carries a Fletcher-32 checksum, which HDF5 verifies on every read (a
flipped byte is then an error, not a wrong number). Only what follows the header is each reader's.

Writing (:func:`write_h5`): the file is built in memory with HDF5's ``core`` driver (no
backing store) and its bytes are then written with plain Python I/O through
:func:`semiflex.atomic.atomic_write_bytes`. HDF5 itself never writes to the disk: when the
HDF5 library hits ENOSPC while writing or closing a file on disk, h5py reports errors from
object destructors and then crashes the interpreter (segmentation fault), leaving its
temporary file behind. Python's own ``write`` raises ``OSError(ENOSPC)`` instead, which
:func:`semiflex.atomic.atomic_path` turns into :class:`~semiflex.errors.OutputError` after
removing the temporary file (the previous file at the target stays as it was). The cost is
memory: the whole file is held in memory once (plus one copy while it is written out) —
the same order as the arrays being saved.
"""

from __future__ import annotations

import contextlib
import os
import stat
import uuid
from typing import Any, Callable, Iterator

from semiflex.errors import InputError

__all__ = ["check_regular_file", "check_self_contained", "check_header", "attr_text", "open_h5_readonly", "write_h5",
           "MAX_LINKS"]

MAX_LINKS = 1_000_000  # far above any file semiflex writes (a checkpoint has ~100 links)


def check_regular_file(path: str | os.PathLike, what: str = "file") -> str:
    """``path`` as a string if it names an existing regular file (symbolic links to one are
    fine); otherwise InputError. Never opens the file, so a FIFO cannot block."""
    p = os.fspath(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise InputError(f"{p}: no such file ({what})") from None
    except OSError as exc:
        raise InputError(f"{p}: cannot read the {what}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        kind = ("a folder" if stat.S_ISDIR(st.st_mode) else "a FIFO (named pipe)" if stat.S_ISFIFO(st.st_mode)
                else "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode)
                else "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
        raise InputError(f"{p}: is {kind}; a {what} must be a regular file")
    return p


def check_self_contained(f, where: str) -> None:
    """Refuse (InputError) an open h5py File whose links are not all hard links, or that has
    a dataset with external raw storage or a virtual dataset (module docstring)."""
    import h5py

    bad: list[str] = []
    n = [0]

    def link(name: bytes, info) -> Any:
        n[0] += 1
        if n[0] > MAX_LINKS:
            return True  # stop the walk
        if info.type == h5py.h5l.TYPE_HARD:
            return None
        label = name.decode("utf-8", "replace")
        if info.type == h5py.h5l.TYPE_EXTERNAL:
            bad.append(f"external link {label!r}")
        elif info.type == h5py.h5l.TYPE_SOFT:
            bad.append(f"soft link {label!r}")
        else:
            bad.append(f"link {label!r} of user-defined type {info.type}")
        return True if len(bad) >= 3 else None

    def _fail(reason: str) -> None:
        raise InputError(f"{where}: {reason}; semiflex reads only self-contained HDF5 files "
                         f"(hard links only, no external or virtual datasets)")

    try:
        f.id.links.visit(link, info=True)
    except (RuntimeError, ValueError, OSError, KeyError) as exc:
        _fail(f"its links cannot be listed ({exc})")
    if n[0] > MAX_LINKS:
        _fail(f"holds more than {MAX_LINKS} links")
    if bad:
        _fail("holds " + ", ".join(bad))

    def obj(name: str, o) -> Any:
        if isinstance(o, h5py.Dataset):
            if o.is_virtual:
                bad.append(f"virtual dataset {name!r}")
            elif o.external:
                bad.append(f"dataset {name!r} with raw data in external file(s) "
                           f"{[e[0].decode('utf-8', 'replace') if isinstance(e[0], bytes) else e[0] for e in o.external][:2]}")
        return True if len(bad) >= 3 else None

    try:
        f.visititems(obj)
    except (RuntimeError, ValueError, OSError, KeyError) as exc:
        _fail(f"its objects cannot be listed ({exc})")
    if bad:
        _fail("holds " + ", ".join(bad))


def attr_text(v) -> str:
    """An HDF5 string attribute as str (h5py gives str, bytes or a 0-d array); ValueError saying
    what it is otherwise (every reader's string attributes go through this)."""
    import numpy as np

    if isinstance(v, np.ndarray) and v.shape == () and v.dtype.kind in "SUO":
        v = v[()]
    if isinstance(v, (bytes, np.bytes_)):
        try:
            v = bytes(v).decode("utf-8")
        except UnicodeDecodeError:
            raise ValueError("is not valid UTF-8 text") from None
    if not isinstance(v, str):
        raise ValueError(f"must be a string, got {type(v).__name__}")
    return v


def check_header(g, where: str, *, fmt: str, versions, what: str, complete: bool = True,
                 unversioned: int | None = None, checksums_from: int | None = 0) -> int:
    """The integrity check of every semiflex HDF5 file (module docstring), on the File or group
    ``g`` opened by :func:`open_h5_readonly`; returns the file's format version.

    ``fmt`` : the required ``format`` attribute; ``versions`` : the versions this code reads;
    ``what`` : the kind of file, for messages ("network file"); ``complete`` : require the
    ``complete`` flag (False for a group inside a file, whose file has the flag);
    ``unversioned`` : the version of a file without ``format_version`` (None: refused);
    ``checksums_from`` : the first version whose non-scalar datasets must all carry a
    Fletcher-32 checksum (None: never). InputError naming the attribute or dataset otherwise."""
    import h5py
    import numpy as np

    def fail(entry, msg):
        raise InputError(f"{where}: {entry}: {msg}")

    a = g.attrs
    if "format" not in a:
        fail("attribute 'format'", f"missing (not a {what})")
    try:
        got = attr_text(a["format"])
    except ValueError as exc:
        fail("attribute 'format'", f"{exc} (not a {what})")
    if got != fmt:
        fail("attribute 'format'", f"is {got!r}, expected {fmt!r} (not a {what})")
    if "format_version" in a:
        ver = a["format_version"]
        if not (np.ndim(ver) == 0 and isinstance(ver, (int, np.integer)) and not isinstance(ver, (bool, np.bool_))):
            fail("attribute 'format_version'", f"is {ver!r}, not an integer")
        ver = int(ver)
    elif unversioned is not None:
        ver = unversioned
    else:
        fail("attribute 'format_version'", "missing")
    if ver not in tuple(versions):
        fail(f"format_version {ver}", f"this semiflex reads {what}s of versions "
                                      f"{', '.join(map(str, sorted(versions)))}")
    if complete:
        c = a.get("complete", None)
        if c is None:
            fail("attribute 'complete'", f"missing: an incomplete {what} (interrupted write?)")
        if not (np.ndim(c) == 0 and isinstance(c, (bool, np.bool_)) and bool(c)):
            fail("attribute 'complete'", f"not set: an incomplete {what} (interrupted write?)")
    if checksums_from is not None and ver >= checksums_from:
        bare = []

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and obj.shape != () and not obj.fletcher32:
                bare.append(name)
        g.visititems(visit)
        if bare:
            fail(f"dataset {bare[0]!r}", f"has no Fletcher-32 checksum ({len(bare)} such datasets): not "
                                         f"written by semiflex, refused")
    return ver


@contextlib.contextmanager
def open_h5_readonly(path: str | os.PathLike, what: str = "HDF5 file") -> Iterator[Any]:
    """Open an untrusted HDF5 file read-only under the shared rule (module docstring);
    yields the h5py File and closes it. Every refusal is an InputError naming the file."""
    import h5py

    p = check_regular_file(path, what)
    try:
        f = h5py.File(p, "r")
    except (OSError, ValueError) as exc:
        raise InputError(f"{p}: not a readable HDF5 file (truncated or corrupt?): {exc}") from None
    try:
        check_self_contained(f, p)
        yield f
    finally:
        f.close()


def write_h5(path: str | os.PathLike, fill: Callable[[Any], Any], *, libver=("v110", "latest"),
             durable: bool = True) -> str:
    """Write an HDF5 file atomically: ``fill(f)`` populates an in-memory h5py File, whose
    bytes then replace ``path`` (:func:`semiflex.atomic.atomic_write_bytes`). If ``fill``
    raises, nothing is written. Disk full or any other write failure raises
    :class:`~semiflex.errors.OutputError`, with no temporary file left and any previous file
    at ``path`` unchanged. Returns ``path`` as a string."""
    import h5py

    from semiflex.atomic import atomic_write_bytes

    # a name that is never created: with backing_store=False the core driver keeps the file in memory
    name = f"semiflex-in-memory-{uuid.uuid4().hex}.h5"
    f = h5py.File(name, "w", driver="core", backing_store=False, libver=libver)
    try:
        fill(f)
        f.flush()
        image = f.id.get_file_image()
    finally:
        f.close()
    return atomic_write_bytes(path, image, durable=durable)
