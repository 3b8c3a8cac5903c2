"""The detector table's column contract, shared by the CA, the SUMO twin and the comparison.

Every ``detectors.csv`` has exactly :data:`DETECTOR_COLUMNS`, in order.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mchca.errors import RunDirError
from mchca.record.codec import DETECTOR_FLOAT_FORMAT, read_csv_file, write_csv

if TYPE_CHECKING:
    from pathlib import Path

    import pandas as pd

    from mchca.record.codec import Table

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
    write_csv(columns, path, float_format=DETECTOR_FLOAT_FORMAT)


def read_detectors_csv(path: str | Path) -> pd.DataFrame:
    """Read a ``detectors.csv``; a missing or malformed file is a :class:`RunDirError`."""
    table = read_csv_file(path, "detector CSV", dtype={"detector": str})
    try:
        check_detector_table(table, str(path))
    except ValueError as err:
        raise RunDirError(str(err)) from None
    return table
