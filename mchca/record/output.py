"""Writing outputs: staged (nothing half-written is ever left in place), and their pieces.

Shared by the CA, the SUMO twin and the comparison, so every output directory has the same
shape: ``detectors.csv`` (exact columns below), ``run.json`` (seed, options, topology hash,
versions, counters) and whatever else the producer adds.
"""

from __future__ import annotations

import contextlib
import glob
import json
import math
import os
import platform
import shutil
import socket
import sys
import tempfile
from collections.abc import Iterator, Mapping
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, Self, cast

import numpy as np

from mchca.errors import MchcaError, OutputError, OutputExistsError, RunDirError

if TYPE_CHECKING:
    from typing import TypeAlias

    import pandas as pd

    Table: TypeAlias = pd.DataFrame | Mapping[str, Any]
    """A table: a DataFrame, or its columns by name (numpy arrays or lists), in order."""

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


class ProgressBar(Protocol):
    """What a run asks of its progress bar (a ``tqdm``, or :func:`progress_bar`'s stand-in)."""

    def update(self, n: float = 1) -> bool | None:
        """Advance the bar by ``n``."""

    def __enter__(self) -> object:
        """Show the bar."""

    def __exit__(self, *exc: object) -> None:
        """Close the bar."""


class _NoProgress:
    """A progress bar that shows nothing: ``tqdm(disable=True)`` without importing tqdm."""

    def update(self, n: float = 1) -> None:
        """Nothing to show."""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        """Nothing to close."""


def progress_bar(*, enabled: bool, **options: Any) -> ProgressBar:  # noqa: ANN401 - tqdm's
    """``tqdm(**options)`` on stderr where ``enabled``; else a silent stand-in.

    A quiet run never imports tqdm (17 ms of ``mchca run --quiet``).
    """
    if not enabled:
        return _NoProgress()
    from tqdm import tqdm  # noqa: PLC0415 - only a run that shows progress needs it

    bar: ProgressBar = tqdm(**options)
    return bar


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


def check_detector_table(table: Table, where: str) -> None:
    """Refuse a detector table without :data:`DETECTOR_COLUMNS` (ValueError naming them)."""
    missing = [c for c in DETECTOR_COLUMNS if c not in table]
    if missing:
        msg = (
            f"{where}: lacks column(s) {', '.join(missing)}; expected {','.join(DETECTOR_COLUMNS)}"
        )
        raise ValueError(msg)


def write_detectors_csv(table: Table, path: Path) -> None:
    """Write a detector table with exactly :data:`DETECTOR_COLUMNS` (speed blank if NaN)."""
    check_detector_table(table, str(path))
    columns = {name: table[name] for name in DETECTOR_COLUMNS}
    write_csv(columns, path, float_format="%.6g")


TABLE_FLOAT_FORMAT = "%.9g"
"""How a run's extra tables (``travel_times.csv``) write floats: minutes to 1e-9 relative."""

_NEEDS_QUOTES = (",", '"', "\n", "\r")


def _float_cells(values: np.ndarray, float_format: str) -> list[str]:
    """Each float as ``float_format`` makes it, NaN blank; each distinct value once.

    A run's trip times repeat (many vehicles enter or leave in one second): formatting
    the distinct values only is most of what this writer saves over pandas.
    """
    distinct, inverse = np.unique(values, return_inverse=True)
    text = np.array(
        ["" if math.isnan(v) else float_format % v for v in distinct.tolist()], dtype=object
    )
    cells: list[str] = text[inverse.reshape(-1)].tolist()
    return cells


def _text_cells(values: list[object]) -> list[str] | None:
    """Strings as they are, missing ones blank; None if one would need CSV quoting.

    A column of strings only is checked at once, on its joined text (one scan instead of
    a test per cell: 0.5 s of a default run's 72,000 trips); a cell needs quoting if it
    holds a mark, so the joined text holds one exactly when some cell does.
    """
    text = cast("list[str]", values)
    try:
        joined = "".join(text)
    except TypeError:  # a missing value, or another object, among the strings
        return _mixed_cells(values)
    if any(mark in joined for mark in _NEEDS_QUOTES):
        return None
    return text


def _mixed_cells(values: list[object]) -> list[str] | None:
    """:func:`_text_cells` of a column with missing values (or other objects), per cell."""
    cells = []
    for value in values:
        if isinstance(value, str):
            if any(mark in value for mark in _NEEDS_QUOTES):
                return None
            cells.append(value)
        elif value is None or _is_na(value) or (isinstance(value, float) and math.isnan(value)):
            cells.append("")
        else:
            return None
    return cells


def _is_na(value: object) -> bool:
    """Whether ``value`` is pandas' missing value (never, where pandas is not loaded)."""
    pandas = sys.modules.get("pandas")
    return pandas is not None and value is pandas.NA


def _frame(table: Table) -> pd.DataFrame:
    """``table`` as a DataFrame (columns by name become one, in their order)."""
    import pandas as pd  # noqa: PLC0415 - only where a table needs pandas' writer

    return table if isinstance(table, pd.DataFrame) else pd.DataFrame(dict(table))


def write_csv(table: Table, path: Path, *, float_format: str) -> None:
    """``table.to_csv(path, index=False, float_format=...)``, the same bytes, faster.

    ``table`` is a DataFrame or its columns by name (written as ``pd.DataFrame(columns)``
    would be).

    Floats, whole numbers without gaps and plain strings are written directly (0.12 s
    instead of 0.55 s for a default-study run's 72,000 trips); any other column, text that
    needs quoting, or a table of fewer than two columns (where pandas quotes an empty
    cell, so that its line is not blank) goes through pandas.
    """
    names = list(table)
    if len(names) < 2 or len(set(names)) < len(names):  # noqa: PLR2004 - one column: empty cells are quoted; repeated names: pandas' own
        _frame(table).to_csv(path, index=False, float_format=float_format)
        return
    columns: list[list[str]] = []
    for name in names:
        column = table[name]
        if not hasattr(column, "dtype"):
            column = np.asarray(column)
        kind = column.dtype.kind
        cells: list[str] | None
        if kind == "f":
            cells = _float_cells(np.asarray(column, dtype=float), float_format)
        elif kind in "iu" and not getattr(column, "hasnans", False):
            cells = [str(v) for v in column.tolist()]
        else:
            cells = _text_cells(column.tolist())
        if cells is None:
            _frame(table).to_csv(path, index=False, float_format=float_format)
            return
        columns.append(cells)
    header = _text_cells([str(c) for c in names])
    if header is None:
        _frame(table).to_csv(path, index=False, float_format=float_format)
        return
    lines = [",".join(header), *map(",".join, zip(*columns, strict=True))]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def read_csv_file(
    path: str | Path,
    what: str,
    *,
    error: type[MchcaError] = RunDirError,
    **options: Any,  # noqa: ANN401 - pandas options
) -> pd.DataFrame:
    """Read a CSV file; a missing, unreadable or malformed one is a one-line ``error``.

    ``what`` says what the file should have been (``detector CSV``, ``PeMS station file``).
    """
    import pandas as pd  # noqa: PLC0415 - writing a run needs no pandas

    file = Path(path)
    try:
        return pd.read_csv(file, **options)
    except FileNotFoundError:
        msg = f"{file}: no such file (expected a {what})"
        raise error(msg) from None
    except IsADirectoryError:
        msg = f"{file}: is a directory, not a {what}"
        raise error(msg) from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        msg = f"{file}: not a {what} ({err})"
        raise error(msg) from None


def read_detectors_csv(path: str | Path) -> pd.DataFrame:
    """Read a ``detectors.csv``; a missing or malformed file is a :class:`RunDirError`."""
    table = read_csv_file(path, "detector CSV", dtype={"detector": str})
    try:
        check_detector_table(table, str(path))
    except ValueError as err:
        raise RunDirError(str(err)) from None
    return table
