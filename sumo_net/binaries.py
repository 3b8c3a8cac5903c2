"""Finding the SUMO programs that the ``eclipse-sumo`` wheel ships.

SUMO's tools look for ``SUMO_HOME``; the wheel's ``sumo`` package knows where it is
installed, so it is set here (only when unset) rather than by hand.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
from pathlib import Path

from mchca import SumoError

_INSTALL_HINT = (
    "install the SUMO wheels pinned in pyproject.toml (pip install -e .) or set SUMO_HOME "
    "to a SUMO installation"
)


def ensure_sumo_home() -> str:
    """Set ``SUMO_HOME`` from the ``eclipse-sumo`` wheel if it is unset; return its value."""
    home = os.environ.get("SUMO_HOME")
    if home:
        return home
    spec = importlib.util.find_spec("sumo")
    if spec is None or spec.origin is None:
        msg = f"SUMO cannot be found: no SUMO_HOME and no 'eclipse-sumo' package; {_INSTALL_HINT}"
        raise SumoError(msg)
    home = str(Path(spec.origin).parent)
    os.environ["SUMO_HOME"] = home
    return home


def sumo_binary(name: str) -> Path:
    """Path of the SUMO program ``name`` (``netconvert``, ``sumo``...), or a SumoError."""
    ensure_sumo_home()
    try:
        import sumolib  # noqa: PLC0415
    except ImportError:
        msg = f"SUMO cannot be found: the 'sumolib' package is missing; {_INSTALL_HINT}"
        raise SumoError(msg) from None
    found = Path(sumolib.checkBinary(name))
    if not found.is_file() or not os.access(found, os.X_OK):
        msg = f"SUMO cannot be found: no '{name}' program (looked for {found}); {_INSTALL_HINT}"
        raise SumoError(msg)
    return found


def run_tool(name: str, args: list[str], cwd: Path) -> str:
    """Run a SUMO program in ``cwd``; on failure raise a SumoError with its own message."""
    binary = sumo_binary(name)
    result = subprocess.run(  # noqa: S603 - binary resolved by sumolib, args built here
        [str(binary), *args], cwd=cwd, capture_output=True, text=True, check=False
    )
    if result.returncode != 0:
        lines = [
            line.strip()
            for line in (result.stderr + "\n" + result.stdout).splitlines()
            if line.strip()
        ]
        errors = [line for line in lines if line.startswith("Error")] or lines[-3:]
        detail = " | ".join(errors[:3]) if errors else f"exit status {result.returncode}"
        if len(errors) > 3:  # noqa: PLR2004
            detail += f" | ... ({len(errors) - 3} more)"
        msg = f"{name} failed in {cwd}: {detail}"
        raise SumoError(msg)
    return result.stderr
