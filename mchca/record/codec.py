"""How a run's files are encoded: CSV tables (the same bytes as pandas, faster) and JSON."""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from mchca.errors import MchcaError, RunDirError
from mchca.files import InputError, check_input_file

if TYPE_CHECKING:
    from typing import TypeAlias

    import pandas as pd

    Table: TypeAlias = pd.DataFrame | Mapping[str, Any]
    """A table: a DataFrame, or its columns by name (numpy arrays or lists), in order."""

TABLE_FLOAT_FORMAT = "%.9g"
"""How a run's extra tables (``travel_times.csv``) write floats: minutes to 1e-9 relative."""

DETECTOR_FLOAT_FORMAT = "%.6g"
"""How detector tables write floats: six significant digits, the detectors' own precision."""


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
    if file.exists() and not file.is_dir():  # a pipe or device would block the read
        try:
            check_input_file(file, what)
        except InputError as err:
            raise error(str(err)) from None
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
