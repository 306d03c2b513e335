"""The one writer of every file the toolkit produces, and the output set of one command.

:func:`write_atomic` chooses by what the target is (:func:`target_kind`):

- a **regular file or a new path**: the data go to a temporary file in the
  target's own folder, written unbuffered (a full disk is an error of that
  write: the file systems reserve the space there), that is then renamed
  over the target. A reader, or a run that dies at any point, sees the old
  file or the new one, never a part; on any failure (a full disk included)
  the temporary file is removed and nothing of the new content is left. A
  file that is replaced keeps its permission bits; a new one gets ``mode``.
  There is no ``fsync``: the guarantee is against interrupted runs and
  readers, not power cuts (which would cost every write of the test suite
  and of ``generate`` a disk flush);
- a **character device** (``/dev/null``, ``/dev/stdout``, a terminal) is
  written in place, since renaming over it would replace the device with a
  regular file; a **FIFO** is written in place when a process reads it, and
  refused (:class:`OutputError`) when none does (opening it would block
  forever);
- a **block device, a socket or a folder** is refused: writing a report over
  a disk is never what a user means;
- a **symbolic link** is followed: the file it points to is written by the
  rules above (a link to nothing creates its target), and the link stays.

Inside :func:`output_set` (every command line run opens one), the writes of
regular files are *staged*: each temporary file is written and checked at
once (so a full disk is an error at the write), and the renames happen
together when the block ends without an error; the in-place writes of
devices and FIFOs happen then too, before the renames. An error, Ctrl-C
(SIGINT) or SIGTERM inside the block removes every staged file, so a command
leaves all of its files or none of them, and what it says of them
(:func:`when_landed`: "wrote PATH") is said after they have landed, never of
a set that failed. The folders the set created (an
output folder checked by :func:`prosthesis_sym.validate.output_dir` and
announced with :func:`will_create`, the folder of a new file, a folder
:func:`folder_lock` made with its ``.lock``) are removed too when it fails,
deepest first and only while empty: a failed command leaves the tree as it
found it, and never removes what was there before it or what another
process put there meanwhile. Writes that must be on disk at
once pass ``transactional=False`` (the build cache) or run in
:func:`immediate` (``generate``, whose staging folder is its own set).
"""

from __future__ import annotations

import contextlib
import contextvars
import errno
import os
import stat
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

__all__ = [
    "write_atomic",
    "output_set",
    "will_create",
    "immediate",
    "commit_pending",
    "folder_lock",
    "check_folder_free",
    "FolderBusy",
    "target_kind",
    "resolved_target",
    "OutputError",
    "KINDS",
    "committing",
    "when_landed",
    "LOCK_FILE",
]

KINDS = ("new", "file", "character device", "fifo", "block device", "socket", "folder", "unreachable", "other")
"""What :func:`target_kind` can answer."""

WRITTEN_IN_PLACE = ("character device", "fifo")
"""Target kinds written in place (never renamed over)."""
REFUSED = ("block device", "socket", "folder", "unreachable", "other")
"""Target kinds never written."""


class OutputError(OSError):
    """A target that cannot be written by the policy of this module (a block device, a FIFO nobody reads)."""


def resolved_target(path: str | Path) -> Path:
    """``path``, or the file a symbolic link at ``path`` points to (through every link), absolute if it was a link.

    A link to nothing resolves to the path it names, which the writer then creates.
    """
    path = Path(path)
    if os.path.islink(path):
        return Path(os.path.realpath(path))
    return path


def target_kind(path: str | Path) -> str:
    """What ``path`` (after its links) is: one of :data:`KINDS` (``"new"`` if nothing is there)."""
    try:
        st = os.stat(resolved_target(path))
    except FileNotFoundError:
        return "new"
    except NotADirectoryError:
        return "new"  # under a file: the write itself reports it
    except OSError:
        return "unreachable"  # a loop of links, a name too long, a folder that may not be searched
    mode = st.st_mode
    for test, kind in (
        (stat.S_ISREG, "file"),
        (stat.S_ISCHR, "character device"),
        (stat.S_ISFIFO, "fifo"),
        (stat.S_ISBLK, "block device"),
        (stat.S_ISSOCK, "socket"),
        (stat.S_ISDIR, "folder"),
    ):
        if test(mode):
            return kind
    return "other"


@dataclass
class _Pending:
    """The output set being written: staged renames and deferred in-place writes, in the order they were asked."""

    renames: list[tuple[str, Path]] = field(default_factory=list)
    in_place: list[tuple[Path, bytes, str]] = field(default_factory=list)
    before_commit: Callable[[], object] | None = None
    folders: list[Path] = field(default_factory=list)
    """Folders that did not exist when the set began to write into them: removed (if empty) when it fails."""
    paths: dict[str, tuple[str, str]] = field(default_factory=dict)
    """Every path the command declared (:func:`declare_path`), resolved: ``(option, role)``."""
    landed: list[Callable[[], object]] = field(default_factory=list)
    """What to do once the set has landed (:func:`when_landed`), in the order asked; dropped when it fails."""


_PENDING: contextvars.ContextVar[_Pending | None] = contextvars.ContextVar("prosthesis_sym_output_set", default=None)
_COMMIT_DEPTH = [0]


def committing() -> bool:
    """Whether an output set is being renamed into place now (a signal handler waits until it is done)."""
    return _COMMIT_DEPTH[0] > 0


def _discard(pending: _Pending) -> None:
    for tmp, _ in pending.renames:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
    pending.renames.clear()
    pending.in_place.clear()
    pending.landed.clear()
    # Deepest first; rmdir removes only an empty folder, so whatever else is there (put there meanwhile) stays.
    for folder in sorted(set(pending.folders), key=lambda f: len(f.parts), reverse=True):
        with contextlib.suppress(OSError):
            os.rmdir(folder)
    pending.folders.clear()


PATH_ROLES = {"file": "output file", "folder": "output folder", "input": "input"}
"""What a declared path is to the command (:func:`declare_path`), as its messages name it."""


def declare_path(option: str, path: str | os.PathLike, role: str) -> tuple[str, str] | None:
    """Note that the current command reads or writes ``path`` as ``role`` (:data:`PATH_ROLES`); returns the earlier
    declaration ``(option, role)`` the path conflicts with, or None (the path noted).

    ``option`` names an output's option (``--json``) or an input as messages say it (``the parameter file``). A
    conflict: an output file that is another output (file or folder) or an input of the same command. Two
    options that name one output folder, one input read twice, or one option checked twice are not. Paths are
    compared resolved (symbolic links followed). Outside an output set (a library call) nothing is noted and
    nothing conflicts. :func:`prosthesis_sym.validate.claim_path` turns a conflict into the user's error.
    """
    pending = _PENDING.get()
    if pending is None:
        return None
    if role not in PATH_ROLES:
        raise ValueError(f"unknown path role {role!r}")
    key = os.path.realpath(os.fspath(path))
    earlier = pending.paths.get(key)
    if earlier is None:
        pending.paths[key] = (option, role)
        return None
    other, other_role = earlier
    if role == other_role and (role != "file" or other == option):
        return None
    return earlier


def will_create(folder: str | Path) -> None:
    """Note that the current output set may create ``folder``: the parts of it missing now are removed if it fails.

    Called before the work (:func:`prosthesis_sym.validate.output_dir` does for every output folder it
    checks), so that a folder a figure writer or a C writer makes with ``mkdir`` is known to be the set's.
    Outside an output set it does nothing.
    """
    pending = _PENDING.get()
    if pending is not None:
        pending.folders.extend(_missing_parts(Path(folder)))


def _missing_parts(folder: Path) -> list[Path]:
    """``folder`` and its parents that do not exist now, absolute (a later ``chdir`` does not move them)."""
    folder = Path(os.path.abspath(folder))
    return [part for part in (folder, *folder.parents) if not os.path.lexists(part)]


@contextlib.contextmanager
def output_set(before_commit: Callable[[], object] | None = None) -> Iterator[None]:
    """Collect the writes of the block into one set: all of them land when it ends well, none otherwise.

    Nested blocks join the outer one. ``before_commit()``, if given, runs just
    before the set lands; an exception it raises discards the set (a program
    asked to stop meanwhile). See the module docstring.
    """
    if _PENDING.get() is not None:
        yield
        return
    pending = _Pending(before_commit=before_commit)
    token = _PENDING.set(pending)
    try:
        try:
            yield
        except BaseException:
            _discard(pending)
            raise
        _commit(pending)
        pending.folders.clear()
    finally:
        _PENDING.reset(token)


def when_landed(action: Callable[[], object]) -> None:
    """Run ``action()`` once the current output set has landed, and never if it fails; at once outside a set.

    What a command says of its files ("wrote PATH") is said this way, so that it is true: a set discarded after
    its files were staged (an error, SIGTERM just before the renames) says nothing of them. The actions run after
    the renames, in the order asked.
    """
    pending = _PENDING.get()
    if pending is None:
        action()
    else:
        pending.landed.append(action)


LOCK_FILE = ".lock"
"""The lock file :func:`folder_lock` keeps in a folder."""


def commit_pending() -> None:
    """Land the writes staged so far in the current output set now (a command that holds a lock until they have)."""
    pending = _PENDING.get()
    if pending is not None:
        _commit(pending)


@contextlib.contextmanager
def folder_lock(folder: str | Path, what: str) -> Iterator[None]:
    """Hold an exclusive lock on ``folder`` (its file ``.lock``) for the block, or raise :class:`FolderBusy` at once.

    Two runs that write the same folder (two sweeps into one ``--out``) would
    otherwise mix their files. The lock is ``flock`` on ``folder/.lock``
    (created with the folder if needed, kept after a run that succeeded:
    removing a lock file races with the next run), released when the block
    ends or the process dies; ``what`` names the holder in its file, for the
    message of the next run. A block that fails removes a ``.lock`` it created
    (while it still holds the lock), and its output set the folder if the set
    made it (:func:`will_create`): a failed run into a new folder leaves nothing.
    """
    import fcntl

    folder = Path(folder)
    will_create(folder)
    folder.mkdir(parents=True, exist_ok=True)
    lock = folder / LOCK_FILE
    created = not os.path.lexists(lock)
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip() or "another process"
            raise FolderBusy(errno.EBUSY, f"{holder} is writing there", str(folder)) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{what} (pid {os.getpid()})\n".encode(), 0)
        try:
            yield
        except BaseException:
            if created:
                with contextlib.suppress(OSError):
                    os.unlink(lock)
            raise
    finally:
        os.close(fd)


def check_folder_free(folder: str | Path) -> None:
    """Raise :class:`FolderBusy` if another run holds ``folder``'s lock now (creates nothing; a quick early check)."""
    import fcntl

    try:
        fd = os.open(Path(folder) / LOCK_FILE, os.O_RDWR)
    except OSError:
        return  # no folder or no lock file: nobody holds it
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip() or "another process"
            raise FolderBusy(errno.EBUSY, f"{holder} is writing there", str(folder)) from None
        fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


class FolderBusy(OSError):
    """Another run holds the folder's lock (:func:`folder_lock`)."""


@contextlib.contextmanager
def immediate() -> Iterator[None]:
    """Inside an output set, a block whose writes land at once (a program that stages its own set, ``generate``)."""
    token = _PENDING.set(None)
    try:
        yield
    finally:
        _PENDING.reset(token)


def _commit(pending: _Pending) -> None:
    """In-place writes first (they can fail: ``/dev/full``), then the renames (which do not, short of a crash)."""
    try:
        if pending.before_commit is not None:
            pending.before_commit()
    except BaseException:
        _discard(pending)
        raise
    _COMMIT_DEPTH[0] += 1
    try:
        try:
            for path, data, kind in pending.in_place:
                _write_in_place(path, data, kind)
            pending.in_place.clear()
        except BaseException:
            _discard(pending)
            raise
        for tmp, target in pending.renames:
            os.replace(tmp, target)
        pending.renames.clear()
        # still inside the commit: a signal that arrives while the set says what it wrote waits until it has said it
        actions = list(pending.landed)
        pending.landed.clear()
        for action in actions:
            action()
    finally:
        _COMMIT_DEPTH[0] -= 1


def _open_fifo(path: Path) -> int:
    """A write descriptor on the FIFO ``path``, or :class:`OutputError` if no process has it open for reading."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK | os.O_NOCTTY)
    except OSError as exc:
        if exc.errno == errno.ENXIO:
            raise OutputError(
                errno.ENXIO, "a FIFO that no process reads (refused: writing would block)", str(path)
            ) from None
        raise
    os.set_blocking(fd, True)
    return fd


def _write_in_place(path: Path, data: bytes, kind: str) -> None:
    fd = _open_fifo(path) if kind == "fifo" else os.open(path, os.O_WRONLY | os.O_NOCTTY)
    try:
        _write_all(fd, data)
    except OSError as exc:
        if exc.filename is None:  # /dev/full: the message names the file
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
        raise
    finally:
        os.close(fd)


def _write_all(fd: int, data: bytes) -> None:
    """Write all of ``data`` to ``fd`` (every byte of every file the module writes goes through here)."""
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view) :]


def _staged_copy(path: Path, payload: bytes, mode: int) -> str:
    """A complete temporary copy of ``payload`` beside ``path``; its name. Nothing is left on failure."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        try:
            _write_all(fd, payload)
        finally:
            os.close(fd)
        try:
            keep = stat.S_IMODE(os.stat(path).st_mode)
        except OSError:
            keep = mode
        os.chmod(tmp, keep)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if exc.filename is None:  # a write's error (a full disk) names no file: the message should
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
        raise
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return tmp


def write_atomic(path: str | Path, data: bytes | str, mode: int = 0o644, *, transactional: bool = True) -> Path:
    """Write ``data`` (text is UTF-8 encoded) to ``path`` by the policy of the module docstring; returns ``path``.

    Parameters
    ----------
    path : path
        Target. A new regular file's folder is created if needed.
    data : bytes or str
    mode : int
        Permission bits of a new file (a replaced file keeps its own).
    transactional : bool
        Inside :func:`output_set`, stage the write until the set is committed
        (default); False writes at once (caches, staging folders of their own).

    Raises
    ------
    OutputError
        For a block device, socket or folder at ``path``, or a FIFO no process reads.
    OSError
        What the file system says (a full disk, a read-only folder); nothing of ``data`` is left then.
    """
    given = Path(path)
    target = resolved_target(given)
    payload = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    kind = target_kind(target)
    if kind == "unreachable":
        os.stat(target)  # the file system's own reason (ELOOP, ENAMETOOLONG, EACCES)
    if kind in REFUSED:
        raise OutputError(
            errno.EISDIR if kind == "folder" else errno.EINVAL,
            f"a {kind}, not a file (refused: never written over)",
            str(given),
        )
    pending = _PENDING.get() if transactional else None
    if kind in WRITTEN_IN_PLACE:
        # A FIFO is not opened to probe it: a reader such as cat would see the probe's close as the end.
        if pending is None:
            _write_in_place(target, payload, kind)
        else:
            pending.in_place.append((target, payload, kind))
        return given
    if pending is not None:
        if any(staged == target for _, staged in pending.renames):
            # two outputs of one command that name one file, which the claims before the work (validate.claim_path,
            # claim_files) did not catch: the second would replace the first unseen; the set fails and neither lands
            raise OutputError(errno.EEXIST, "written twice by this command (two of its outputs name it)", str(given))
        pending.folders.extend(_missing_parts(target.parent))
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = _staged_copy(target, payload, mode)
    if pending is None:
        try:
            os.replace(tmp, target)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise
    else:
        pending.renames.append((tmp, target))
    return given
