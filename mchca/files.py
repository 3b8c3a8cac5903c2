"""Paths a user names: inputs checked before they are opened, names that fit the file system.

An input that is not a regular file (a named pipe, a device, a socket) would block or never
end when read: each is refused before anything opens it, with one line naming the path and
what it is. A name longer than the file system allows is refused in the same way.
"""

from __future__ import annotations

import errno
import hashlib
import os
import stat
from pathlib import Path

from mchca.errors import MchcaError

NAME_MAX_BYTES = 255
"""The longest file name (one path component, in bytes) of common file systems (ext4, XFS)."""

_KINDS = (
    (stat.S_ISFIFO, "a named pipe (FIFO)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISREG, "a regular file"),
)


class InputError(MchcaError):
    """A path given as input that does not exist or is not the kind of entry expected.

    ``path`` is the path as given, ``what`` what it should have been (``observed CSV``),
    ``problem`` what is wrong with it (``is a named pipe (FIFO), not a regular file``);
    ``detail`` the two in words, the message after the path.
    """

    def __init__(self, path: str | Path, what: str, problem: str) -> None:
        self.path = str(path)
        self.what = what
        self.problem = problem
        article = "an" if what[:1].lower() in set("aeiou") else "a"
        self.detail = f"{problem} (expected {article} {what})"
        super().__init__(f"{self.path}: {self.detail}")


def _kind(mode: int) -> str:
    return next((name for is_kind, name in _KINDS if is_kind(mode)), "a special file")


def _stat(path: Path, what: str) -> os.stat_result:
    """``os.stat`` (links followed) of an input; a fault is an :class:`InputError`."""
    try:
        too_long = next((p for p in path.parts if len(os.fsencode(p)) > NAME_MAX_BYTES), None)
    except UnicodeEncodeError:
        raise InputError(path, what, "has a name the file system cannot encode") from None
    if too_long is not None:
        size = len(os.fsencode(too_long))
        problem = f"has a name of {size} bytes, over the file system's {NAME_MAX_BYTES}"
        raise InputError(path, what, problem)
    try:
        return path.stat()
    except FileNotFoundError:
        problem = "no such file or directory; check the path"
        raise InputError(path, what, problem) from None
    except NotADirectoryError:
        raise InputError(path, what, "lies below a file, not a directory; check the path") from None
    except OSError as err:
        if err.errno == errno.ELOOP:
            problem = "is a symbolic link loop (a link that leads back to itself)"
        elif err.errno == errno.ENAMETOOLONG:
            problem = "has a path too long for the file system"
        else:
            problem = f"cannot be examined ({err.strerror})"
        raise InputError(path, what, problem) from None


def _readable(path: Path, what: str) -> None:
    if not os.access(path, os.R_OK):
        raise InputError(path, what, "cannot be read (permission denied)")


def check_input_file(path: str | Path, what: str) -> Path:
    """``path`` as a Path if it is a readable regular file (links followed); else InputError.

    ``what`` names its role in the message (``topology file``). Named pipes, devices,
    sockets, directories, link loops and missing paths are refused before anything opens
    them, so that a read never blocks.
    """
    file = Path(path)
    kind = _kind(_stat(file, what).st_mode)
    if kind != "a regular file":
        raise InputError(file, what, f"is {kind}, not a regular file")
    _readable(file, what)
    return file


def check_input_dir(path: str | Path, what: str) -> Path:
    """``path`` as a Path if it is a readable directory (links followed); else InputError."""
    directory = Path(path)
    kind = _kind(_stat(directory, what).st_mode)
    if kind != "a directory":
        raise InputError(directory, what, f"is {kind}, not a directory")
    _readable(directory, what)
    return directory


def check_input_path(path: str | Path, what: str) -> Path:
    """``path`` as a Path if it is a readable regular file or directory; else InputError.

    For an argument that may be either (a run directory or a CSV file).
    """
    entry = Path(path)
    kind = _kind(_stat(entry, what).st_mode)
    if kind not in {"a regular file", "a directory"}:
        raise InputError(entry, what, f"is {kind}, neither a regular file nor a directory")
    _readable(entry, what)
    return entry


def name_fits(name: str) -> bool:
    """Whether ``name`` (one path component) fits the file system's name limit."""
    try:
        return len(os.fsencode(name)) <= NAME_MAX_BYTES
    except UnicodeEncodeError:
        return False


def fit_name(prefix: str, stem: str, suffix: str) -> str:
    """``prefix + stem + suffix``, its stem shortened if need be to fit in NAME_MAX_BYTES.

    A shortened stem keeps its start and gains a digest of the whole stem, so that two long
    stems that share their start still give two names.
    """
    name = prefix + stem + suffix
    if name_fits(name):
        return name
    digest = hashlib.sha256(os.fsencode(stem)).hexdigest()[:16]
    room = NAME_MAX_BYTES - len(os.fsencode(prefix + suffix)) - len(digest) - 1
    start = os.fsdecode(os.fsencode(stem)[: max(room, 0)])
    return f"{prefix}{start}~{digest}{suffix}"
