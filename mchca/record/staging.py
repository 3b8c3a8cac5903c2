"""Staged output directories: nothing half-written is ever left in place.

A producer writes into a staging directory beside its target; on success the staging
directory becomes the target whole, on failure it is removed. Staging directories left by
killed runs are removed before the next run of the same target. One writer at a time: a
lock file ``.NAME.lock`` beside the target (``fcntl.flock``) is held while it is written, and
a second writer is refused. Names built from the target's fit the file system's 255 bytes.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import glob
import os
import shutil
import socket
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

from mchca.errors import OutputError, OutputExistsError
from mchca.files import NAME_MAX_BYTES, fit_name, name_fits

if TYPE_CHECKING:
    from collections.abc import Iterable, Iterator


PARTIAL_MARK = ".partial-"
"""Staging directories are named ``.NAME.partial-HOST-PID-RANDOM`` beside their target.

A NAME too long for that to fit in 255 bytes is shortened to its start and a digest.
"""

LOCK_SUFFIX = ".lock"
"""The lock of a target is ``.NAME.lock`` beside it, present while a writer holds it."""

_PID_DIGITS = 7  # Linux pids stay below 2**22
_RANDOM_CHARS = 8  # what tempfile.mkdtemp adds


def _check_target(out_dir: str | Path) -> Path:
    """Refuse output paths that cannot mean one new directory."""
    if not str(out_dir).strip():
        msg = "output directory: the path is empty; name a directory, e.g. results/run1"
        raise OutputError(msg)
    target = Path(out_dir)
    for part in target.parts:
        if not name_fits(part):
            size = len(
                os.fsencode(
                    part,
                )
            )
            msg = (
                f"{target}: a name in the path is {size} bytes long, over the file system's "
                f"{NAME_MAX_BYTES}; choose a shorter one"
            )
            raise OutputError(msg)
    resolved = target.resolve()
    if resolved.parent == resolved:
        msg = f"{target}: is the file-system root; name a directory below it"
        raise OutputError(msg)
    cwd = Path.cwd().resolve()
    if resolved == cwd or resolved in cwd.parents:
        msg = f"{target}: is the working directory or above it; name a new directory"
        raise OutputError(msg)
    if target.exists() and not target.is_dir():
        msg = f"{target}: names a file, not a directory; choose a directory path"
        raise OutputError(msg)
    return target


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_leftovers(parent: Path, name: str) -> list[Path]:
    """Remove staging directories of ``name`` left in ``parent`` by killed runs on this host.

    Only those whose process is gone; a run still in progress keeps its own.
    """
    removed: list[Path] = []
    stem = _staged_stem(name)
    prefix = f"{stem}{PARTIAL_MARK}{socket.gethostname()}-"
    for entry in parent.glob(f"{glob.escape(stem)}{PARTIAL_MARK}*"):
        rest = entry.name.removeprefix(prefix)
        pid_text = rest.split("-", 1)[0] if rest != entry.name else ""
        if pid_text.isdigit() and not _pid_alive(int(pid_text)) and entry.is_dir():
            shutil.rmtree(entry, ignore_errors=True)
            removed.append(entry)
    return removed


def _staged_stem(name: str) -> str:
    """``.NAME``, shortened (start and digest) where a staging name built on it would not fit."""
    tail = f"{PARTIAL_MARK}{socket.gethostname()}-{'0' * _PID_DIGITS}-{'x' * _RANDOM_CHARS}"
    return fit_name(".", name, tail).removesuffix(tail)


def _overlap(target: Path, source: Path) -> str | None:
    """How output ``target`` and input ``source`` overlap (both resolved), or None."""
    if target == source:
        return "is the input"
    if target in source.parents:
        return "holds the input"
    if source in target.parents:
        return "lies inside the input"
    return None


def check_output_dir(
    out_dir: str | Path, *, replace: bool = False, inputs: Iterable[str | Path] = ()
) -> Path:
    """Refuse ``out_dir`` before a long run if publishing into it would fail at the end.

    ``inputs``: the files and directories the producer reads; an output equal to, above or
    inside one of them is refused even with ``replace``, which would replace what it reads.
    """
    target = _check_target(out_dir)
    resolved = target.resolve()
    for given in inputs:
        how = _overlap(resolved, Path(given).resolve())
        if how is not None:
            msg = (
                f"{target}: the output directory {how} {given}; writing it would replace "
                "what is read; choose another directory"
            )
            raise OutputError(msg)
    if not replace and target.is_dir() and any(target.iterdir()):
        raise OutputExistsError(target)
    return target


_WRITERS = (
    ("ensemble.csv", "ensemble"),
    ("sweep.csv", "sweep"),
    ("summary.json", "report"),
    ("capacity.csv", "capacity measurement"),
    ("run.json", "run"),
    ("fd.csv", "fundamental diagram"),
)
"""What wrote a directory, told by the first of these files it holds (its own record)."""


def written_by(directory: str | Path) -> str | None:
    """What wrote ``directory``, told by its own record files; None if empty or absent.

    ``run`` (``run.json``: a CA or SUMO run), ``report`` (``summary.json`` alone: a report
    or a pair), ``ensemble``, ``sweep``, ``capacity measurement``, ``fundamental diagram``;
    ``other`` for a directory holding none of them.
    """
    folder = Path(directory)
    if not folder.is_dir() or not any(folder.iterdir()):
        return None
    return next((who for name, who in _WRITERS if (folder / name).exists()), "other")


_HELD: dict[Path, int] = {}
"""Locks this process holds: the lock file's path -> how many holders (re-entrant)."""


def _lock_path(target: Path) -> Path:
    # resolved: one lock (and one entry in _HELD) however the path is spelled
    return target.absolute().parent.resolve() / fit_name(".", target.name, LOCK_SUFFIX)


def _take_lock(lock: Path, target: Path) -> int:
    """Open and ``flock`` the lock file, or refuse: another writer holds it."""
    while True:
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
        except OSError as err:
            msg = f"{target}: cannot create its lock file {lock.name} ({err.strerror})"
            raise OutputError(msg) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            os.close(fd)
            if err.errno not in {errno.EWOULDBLOCK, errno.EAGAIN}:
                msg = f"{target}: cannot lock its lock file {lock.name} ({err.strerror})"
                raise OutputError(msg) from None
            msg = (
                f"{target}: another command is writing this output directory now; wait for "
                "it or choose another directory"
            )
            raise OutputError(msg) from None
        # The holder before removes the file as it lets go: a lock on a file no longer at
        # the path locks nothing, so take it again.
        with contextlib.suppress(FileNotFoundError):
            if lock.stat().st_ino == os.fstat(fd).st_ino:
                return fd
        os.close(fd)


@contextlib.contextmanager
def output_lock(out_dir: str | Path) -> Iterator[Path]:
    """Hold the one-writer lock of ``out_dir`` for the block; refuse if another holds it.

    Re-entrant within one process. Parent directories it had to create are removed again
    if still empty at the end (a refused command leaves nothing).
    """
    target = _check_target(out_dir)
    lock = _lock_path(target)
    if lock in _HELD:
        _HELD[lock] += 1
        try:
            yield target
        finally:
            _HELD[lock] -= 1
        return
    created = _make_parents(lock.parent, target)
    try:
        fd = _take_lock(lock, target)
    except OutputError:
        _remove_empty(created)
        raise
    _HELD[lock] = 1
    try:
        yield target
    finally:
        del _HELD[lock]
        with contextlib.suppress(FileNotFoundError):
            lock.unlink()
        os.close(fd)
        _remove_empty(created)


def _make_parents(parent: Path, target: Path) -> list[Path]:
    """Create ``parent`` and its missing ancestors; those created, deepest first."""
    missing = [p for p in (parent, *parent.parents) if not p.exists()]
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        msg = f"{target}: cannot create the output directory ({err.strerror})"
        raise OutputError(msg) from None
    return missing


def _remove_empty(directories: list[Path]) -> None:
    for directory in directories:
        with contextlib.suppress(OSError):
            directory.rmdir()


def _partial_dir(target: Path) -> Path:
    """Create an empty ``.NAME.partial-HOST-PID-RANDOM`` directory beside ``target``."""
    parent = target.absolute().parent
    prefix = f"{_staged_stem(target.name)}{PARTIAL_MARK}{socket.gethostname()}-{os.getpid()}-"
    try:
        parent.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(prefix=prefix, dir=parent))
    except OSError as err:
        msg = f"{target}: cannot create the output directory ({err.strerror})"
        raise OutputError(msg) from None


@contextlib.contextmanager
def scratch_beside(out_dir: str | Path) -> Iterator[Path]:
    """Yield a scratch directory beside ``out_dir`` (same file system), removed at exit.

    For files a producer writes while running and then moves into its output (SUMO's);
    named like a staging directory, so a killed run's scratch is cleaned up too.
    """
    scratch = _partial_dir(_check_target(out_dir))
    try:
        yield scratch
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


@contextlib.contextmanager
def publish_dir(out_dir: str | Path, *, replace: bool = False) -> Iterator[Path]:
    """Yield an empty staging directory beside ``out_dir``; on success it becomes ``out_dir``.

    ``out_dir`` must be absent or empty, or ``replace`` must be set: then the old directory
    is replaced whole (never merged). On failure or interruption the staging directory is
    removed and ``out_dir`` is left as it was. Leftovers of killed runs are removed first.
    """
    target = check_output_dir(out_dir, replace=replace)
    remove_leftovers(target.absolute().parent, target.name)
    with scratch_beside(target) as staging:
        yield staging
        staging.chmod(0o777 & ~_umask())
        if target.exists():
            old = _partial_dir(target)
            target.replace(old / "previous")
            staging.replace(target)
            shutil.rmtree(old, ignore_errors=True)
        else:
            staging.replace(target)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def staged_files(directory: str | Path) -> Iterator[Path]:
    """Yield a staging directory inside ``directory``; on success its files move into it.

    For adding files (figures) to an existing directory: each appears complete or not at
    all; same-named files are replaced.
    """
    target = Path(directory)
    try:
        target.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".staging{PARTIAL_MARK}", dir=target))
    except OSError as err:
        msg = f"{target}: cannot write into the directory ({err.strerror})"
        raise OutputError(msg) from None
    try:
        yield staging
        for entry in sorted(staging.iterdir()):
            entry.replace(target / entry.name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
