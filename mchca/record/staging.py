"""Staged output directories: nothing half-written is ever left in place.

A producer writes into a staging directory beside its target; on success the staging
directory becomes the target whole, on failure it is removed. Staging directories left by
killed runs are removed before the next run of the same target.
"""

from __future__ import annotations

import contextlib
import glob
import os
import shutil
import socket
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

from mchca.errors import OutputError, OutputExistsError

if TYPE_CHECKING:
    from collections.abc import Iterator


PARTIAL_MARK = ".partial-"
"""Staging directories are named ``.NAME.partial-HOST-PID-RANDOM`` beside their target."""


def _check_target(out_dir: str | Path) -> Path:
    """Refuse output paths that cannot mean one new directory."""
    if not str(out_dir).strip():
        msg = "output directory: the path is empty; name a directory, e.g. results/run1"
        raise OutputError(msg)
    target = Path(out_dir)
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
    prefix = f".{name}{PARTIAL_MARK}{socket.gethostname()}-"
    for entry in parent.glob(f".{glob.escape(name)}{PARTIAL_MARK}*"):
        rest = entry.name.removeprefix(prefix)
        pid_text = rest.split("-", 1)[0] if rest != entry.name else ""
        if pid_text.isdigit() and not _pid_alive(int(pid_text)) and entry.is_dir():
            shutil.rmtree(entry, ignore_errors=True)
            removed.append(entry)
    return removed


def check_output_dir(out_dir: str | Path, *, replace: bool = False) -> Path:
    """Refuse ``out_dir`` before a long run if publishing into it would fail at the end."""
    target = _check_target(out_dir)
    if not replace and target.is_dir() and any(target.iterdir()):
        raise OutputExistsError(target)
    return target


def _partial_dir(target: Path) -> Path:
    """Create an empty ``.NAME.partial-HOST-PID-RANDOM`` directory beside ``target``."""
    parent = target.absolute().parent
    prefix = f".{target.name}{PARTIAL_MARK}{socket.gethostname()}-{os.getpid()}-"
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
