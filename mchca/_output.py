"""Writing run outputs: staged (nothing half-written is ever left in place), with metadata.

Shared by the CA, the SUMO twin and the comparison, so every output directory has the same
shape: ``detectors.csv`` (exact columns below), ``run.json`` (seed, options, topology hash,
versions, counters) and whatever else the producer adds.
"""

from __future__ import annotations

import contextlib
import json
import platform
import shutil
import tempfile
from collections.abc import Iterator, Mapping
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from mchca._errors import OptionError

DETECTOR_COLUMNS = (
    "detector",
    "position_m",
    "t_start_min",
    "t_end_min",
    "density_veh_km_lane",
    "flow_veh_h",
    "speed_km_h",
)
"""Columns of every ``detectors.csv``, in order (speed empty where no vehicle passed)."""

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
            versions[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            versions[name] = "absent"
    return versions


@contextlib.contextmanager
def staged_output_dir(out_dir: str | Path) -> Iterator[Path]:
    """Yield an empty staging directory beside ``out_dir``, then publish or discard it.

    On success its entries move into ``out_dir`` (replacing same-named ones); on failure it
    is removed. So a run that fails, or is interrupted, leaves ``out_dir`` as it was.
    """
    target = Path(out_dir)
    if target.exists() and not target.is_dir():
        msg = f"{target}: --out names a file, not a directory; choose a directory path"
        raise OptionError(msg)
    parent = target.absolute().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.partial-", dir=parent))
    except OSError as err:
        msg = f"{target}: cannot create the output directory ({err.strerror})"
        raise OptionError(msg) from None
    try:
        yield staging
        target.mkdir(exist_ok=True)
        for entry in sorted(staging.iterdir()):
            destination = target / entry.name
            if destination.is_dir() and not destination.is_symlink():
                shutil.rmtree(destination)
            entry.replace(destination)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _json_default(value: object) -> object:
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return None if not np.isfinite(value) else float(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    msg = f"not JSON-serialisable: {type(value).__name__}"
    raise TypeError(msg)


def write_json(path: Path, data: Mapping[str, Any]) -> None:
    """Write ``data`` as indented JSON (numpy scalars converted; NaN as null)."""
    text = json.dumps(_finite(data), indent=2, default=_json_default, sort_keys=False)
    path.write_text(text + "\n", encoding="utf-8")


def _finite(value: object) -> object:
    if isinstance(value, float) and not np.isfinite(value):
        return None
    if isinstance(value, Mapping):
        return {str(k): _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def write_detectors_csv(table: pd.DataFrame, path: Path) -> None:
    """Write a detector table with exactly :data:`DETECTOR_COLUMNS` (speed blank if NaN)."""
    missing = [c for c in DETECTOR_COLUMNS if c not in table.columns]
    if missing:
        msg = f"detector table lacks columns {missing}"
        raise ValueError(msg)
    table.loc[:, list(DETECTOR_COLUMNS)].to_csv(path, index=False, float_format="%.6g")


def read_detectors_csv(path: str | Path) -> pd.DataFrame:
    """Read a ``detectors.csv``; a missing or malformed file is an :class:`OptionError`."""
    file = Path(path)
    try:
        table = pd.read_csv(file, dtype={"detector": str})
    except FileNotFoundError:
        msg = f"{file}: no such file"
        raise OptionError(msg) from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        msg = f"{file}: not a detector CSV ({err})"
        raise OptionError(msg) from None
    missing = [c for c in DETECTOR_COLUMNS if c not in table.columns]
    if missing:
        msg = (
            f"{file}: missing column(s) {', '.join(missing)}; expected {','.join(DETECTOR_COLUMNS)}"
        )
        raise OptionError(msg)
    return table
