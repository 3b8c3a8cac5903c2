"""Where numba keeps the compiled kernel, so a read-only install still runs.

numba caches compiled functions beside their source (``__pycache__``) or in the user's
cache directory; where neither can be written (a system-wide install run by a user
without a writable home), ``cache=True`` fails at import. This module, imported first by
the package, points numba at a writable directory in that case only.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

_PACKAGE_DIR = Path(__file__).resolve().parent


def _writable(directory: Path) -> bool:
    """Whether ``directory`` exists and can be written, or can be created."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return os.access(directory, os.W_OK | os.X_OK)


def cache_dir() -> Path | None:
    """The directory numba should cache in, or None where its own choice works."""
    if os.environ.get("NUMBA_CACHE_DIR") or _writable(_PACKAGE_DIR / "__pycache__"):
        return None
    return _first_writable(_user_cache() / "numba", _temp_cache())


def _user_cache() -> Path:
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "mchca"


def _temp_cache() -> Path:
    return Path(tempfile.gettempdir()) / f"mchca-numba-{os.getuid()}"


def _first_writable(*candidates: Path) -> Path | None:
    for candidate in candidates:
        if _writable(candidate):
            return candidate
    return None


def results_cache_dir(what: str) -> Path | None:
    """A writable directory for mchca's own cached results ``what`` (e.g. ``"toll"``).

    Beside numba's fallback: ``$XDG_CACHE_HOME`` (or ``~/.cache``) ``/mchca/what``, else
    one in the temporary directory; None where neither can be written.
    """
    temp = Path(tempfile.gettempdir()) / f"mchca-{what}-{os.getuid()}"
    return _first_writable(_user_cache() / what, temp)


def configure() -> None:
    """Point numba's cache at :func:`cache_dir` where that is needed (before any @njit)."""
    directory = cache_dir()
    if directory is not None:
        os.environ["NUMBA_CACHE_DIR"] = str(directory)
        from numba.core import config  # noqa: PLC0415 - only where the fallback is needed

        config.CACHE_DIR = str(directory)  # type: ignore[attr-defined]


configure()
