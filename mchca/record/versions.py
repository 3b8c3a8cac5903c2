"""The versions of Python and of the packages a run depends on, for its ``run.json``."""

from __future__ import annotations

import platform
from importlib import metadata as importlib_metadata

_VERSIONED = (
    "mchca",
    "numpy",
    "numba",
    "pydantic",
    "pandas",
    "matplotlib",
    "eclipse-sumo",
    "libsumo",
    "sumolib",
    "traci",
)


def package_versions() -> dict[str, str]:
    """Versions of Python and of the packages a run depends on ("absent" if not installed)."""
    versions = {"python": platform.python_version()}
    for name in _VERSIONED:
        try:
            versions[name] = _installed_version(name)
        except importlib_metadata.PackageNotFoundError:
            versions[name] = "absent"
    return versions


def _installed_version(name: str) -> str:
    """``importlib.metadata.version(name)``, read from the metadata's header lines.

    The version is among the first lines; ``version()`` parses the whole file as an email
    message (numpy's and pandas' carry their long descriptions): 15 -> 3 ms for the ten.
    """
    distribution = importlib_metadata.distribution(name)
    for line in (distribution.read_text("METADATA") or "").splitlines():
        if line.startswith("Version:"):
            return line.partition(":")[2].strip()
        if not line:
            break  # the end of the header
    return distribution.version
