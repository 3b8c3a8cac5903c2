"""Sources (finished runs or observed CSVs) and their alignment on detector and interval.

Alignment is strict: every source must report the same detectors at the same positions,
over the same intervals, in the units of ``DETECTOR_COLUMNS``; anything else is refused
with a one-line :class:`~mchca.OptionError` that names the source and the mismatch.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from comparison.observed.pems import StationMap, is_pems_file, read_pems_stations
from mchca import DETECTOR_COLUMNS, OptionError, RunRecord, SpaceTime, read_detectors_csv, read_run

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence
    from pathlib import Path

    from mchca import Topology

FloatArray = npt.NDArray[np.float64]

QUANTITIES = ("density_veh_km_lane", "flow_veh_h", "speed_km_h")
"""The measured columns, each in the one unit its name says."""

POSITION_TOLERANCE_M = 1.0
"""Two sources' detectors of one name must sit within this distance (m)."""

_TIME_TOLERANCE_MIN = 1e-6
_UPPER_BOUNDS = {"density_veh_km_lane": 300.0, "speed_km_h": 300.0}
"""Values above these are not plausible in the column's unit (veh/km/lane, km/h)."""


@dataclass(frozen=True)
class Source:
    """One detector table with what is known about where it came from."""

    name: str
    table: pd.DataFrame
    path: Path | None = None
    run: Mapping[str, Any] | None = None
    """The run's metadata (a :class:`~mchca.RunMetadata`); None for observed data."""
    spacetime: SpaceTime | None = None
    topology: Topology | None = None
    origin: str = ""
    """What an observed source is, in words (empty: a detector CSV or a run)."""
    fine: pd.DataFrame | None = None
    """Observed only: the 1-min detector table before aggregation to ``table``'s interval
    (same columns, same clock); the wave speeds are measured on it. None for runs, whose
    1-min grid is ``spacetime``."""
    left_out: Mapping[str, str] = dataclasses.field(default_factory=dict)
    """Observed only: stations left out of ``table`` (detector -> the reason, one line)."""
    clock_t0_min: float | None = None
    """Minutes after midnight at ``t_start_min`` 0, when the clock is known."""
    spread: pd.DataFrame | None = None
    """Observed over several days: per detector and interval the mean and standard deviation
    over the days of flow and speed (``flow_mean``, ``flow_std``, ``speed_mean``,
    ``speed_std``, ``days``); ``table`` is the representative day. None for one day."""

    @property
    def kind(self) -> str:
        """``ca``, ``sumo`` (from run.json) or ``observed`` (a bare CSV)."""
        if self.run is not None:
            return str(self.run.get("source", "run"))
        return "observed"


@dataclass(frozen=True)
class Aligned:
    """Detector tables of several sources on one grid: ``grids[source][quantity][d, t]``.

    Detectors are ordered by position (upstream first); intervals by start time (min).
    """

    detectors: tuple[str, ...]
    positions_m: FloatArray
    t_start_min: FloatArray
    t_end_min: FloatArray
    sources: tuple[str, ...]
    grids: dict[str, dict[str, FloatArray]]

    @property
    def interval_min(self) -> float:
        """Length of one interval (min)."""
        return float(self.t_end_min[0] - self.t_start_min[0])

    def series(self, source: str, quantity: str, detector: str) -> FloatArray:
        """One detector's series of ``quantity`` from ``source``."""
        series: FloatArray = self.grids[source][quantity][self.detectors.index(detector)]
        return series

    def table(self, source: str) -> pd.DataFrame:
        """Return the aligned rows of one source as a detector table."""
        d, t = len(self.detectors), self.t_start_min.size
        frame: dict[str, Any] = {
            "detector": np.repeat(np.asarray(self.detectors, dtype=object), t),
            "position_m": np.repeat(self.positions_m, t),
            "t_start_min": np.tile(self.t_start_min, d),
            "t_end_min": np.tile(self.t_end_min, d),
        }
        for quantity in QUANTITIES:
            frame[quantity] = self.grids[source][quantity].reshape(-1)
        return pd.DataFrame(frame, columns=list(DETECTOR_COLUMNS))


def source_from_record(record: RunRecord, path: Path | None = None) -> Source:
    """A source from a run record in memory (``path``: where it is or will be written)."""
    where = str(path / "detectors.csv") if path is not None else record.metadata.source
    table = check_table(record.detectors, where)
    return Source(
        record.metadata.source, table, path, record.metadata, record.spacetime, record.topology()
    )


def load_source(path: Path, stations: StationMap | None = None) -> Source:
    """Load a run directory (a run record) or an observed file.

    An observed file is a CSV with the columns of ``detectors.csv``, or, given a station
    map, a PeMS station_5min file (comparison/observed/pems.py).
    """
    if path.is_dir():
        return source_from_record(read_run(path), path)
    if not path.exists():
        msg = f"{path}: no such file or directory (expected a run directory or a CSV file)"
        raise OptionError(msg)
    if stations is not None and is_pems_file(path):
        table = check_table(read_pems_stations(path, stations), str(path))
        origin = (
            f"observed: PeMS station file, {len(stations.detector)} stations, density from "
            f"occupancy with a {stations.effective_length_m:g} m effective vehicle length"
        )
        return Source(path.name.split(".")[0], table, path, origin=origin)
    _check_header_units(path)
    table = check_table(read_detectors_csv(path), str(path))
    return Source(path.stem, table, path)


def unique_names(sources: Sequence[Source]) -> list[Source]:
    """Rename sources whose names clash (directory name, then a number) so each is unique."""
    counts: dict[str, int] = {}
    for source in sources:
        counts[source.name] = counts.get(source.name, 0) + 1
    renamed: list[Source] = []
    taken: set[str] = set()
    for source in sources:
        name = source.name
        if counts[name] > 1 and source.path is not None:
            name = f"{name}-{source.path.name}"
        base, number = name, 2
        while name in taken:
            name, number = f"{base}-{number}", number + 1
        taken.add(name)
        renamed.append(dataclasses.replace(source, name=name))
    return renamed


def _check_header_units(path: Path) -> None:
    try:
        header = list(pd.read_csv(path, nrows=0).columns)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        msg = f"{path}: not a detector CSV ({err})"
        raise OptionError(msg) from None
    for expected in ("position_m", *QUANTITIES):
        prefix = expected.split("_")[0] + "_"
        for column in header:
            if column.startswith(prefix) and column != expected and expected not in header:
                msg = (
                    f"{path}: column {column!r} is not in the unit this comparison uses "
                    f"({expected!r}); convert it and name the column {expected}"
                )
                raise OptionError(msg)


def check_table(table: pd.DataFrame, where: str) -> pd.DataFrame:
    """Check one detector table and return it sorted by position and time.

    It must hold numbers in plausible ranges for its units, one row per detector and
    interval, intervals of one length, and the same intervals at every detector.
    """
    if table.empty:
        msg = f"{where}: no rows"
        raise OptionError(msg)
    table = table.loc[:, list(DETECTOR_COLUMNS)].copy()
    table["detector"] = table["detector"].astype(str)
    _check_numbers(table, where)
    duplicated = table.duplicated(["detector", "t_start_min"])
    if duplicated.any():
        row = table.loc[duplicated].iloc[0]
        msg = (
            f"{where}: detector {row['detector']} has two rows for the interval starting at "
            f"{row['t_start_min']:g} min"
        )
        raise OptionError(msg)
    positions = table.groupby("detector")["position_m"].nunique()
    if (positions > 1).any():
        msg = f"{where}: detector {positions[positions > 1].index[0]} has several positions"
        raise OptionError(msg)
    table = table.sort_values(["position_m", "detector", "t_start_min"], ignore_index=True)
    _check_interval_grid(table, where)
    return table


def _check_numbers(table: pd.DataFrame, where: str) -> None:
    """Convert the number columns in place; refuse text, gaps and values out of range."""
    for column in DETECTOR_COLUMNS[1:]:
        converted = pd.to_numeric(table[column], errors="coerce")
        bad = converted.isna() & table[column].notna()
        if bad.any():
            value = table.loc[bad, column].iloc[0]
            row = _row_of(table, bad.to_numpy())
            msg = f"{where}: {row}, column {column}: {value!r} is not a number"
            raise OptionError(msg)
        table[column] = converted.astype(float)
        empty = table[column].isna().to_numpy()
        if column != "speed_km_h" and empty.any():
            msg = (
                f"{where}: {_row_of(table, empty)}, column {column}: an empty cell (only "
                "speed_km_h may be empty, where no vehicle passed)"
            )
            raise OptionError(msg)
    for column in DETECTOR_COLUMNS[1:]:
        infinite = np.isinf(table[column].to_numpy(dtype=float))
        if infinite.any():
            msg = f"{where}: {_row_of(table, infinite)}, column {column}: not a finite number"
            raise OptionError(msg)
    for column in QUANTITIES:
        values = table[column]
        negative = (values < 0).to_numpy()
        if negative.any():
            msg = f"{where}: {_row_of(table, negative)}, column {column}: a negative value"
            raise OptionError(msg)
        bound = _UPPER_BOUNDS.get(column)
        if bound is not None and (values > bound).any():
            msg = (
                f"{where}: {column} reaches {values.max():g}, implausible in its unit; "
                "are the values in other units?"
            )
            raise OptionError(msg)
    if (table["t_end_min"] <= table["t_start_min"]).any():
        msg = f"{where}: some intervals end before they start (t_end_min <= t_start_min)"
        raise OptionError(msg)


def _row_of(table: pd.DataFrame, mask: npt.NDArray[np.bool_]) -> str:
    """The first flagged row, counted as in the file (row 1 = the first line after the header)."""
    index = int(table.index[np.flatnonzero(mask)[0]])
    return f"row {index + 1} (line {index + 2})"


def _check_interval_grid(table: pd.DataFrame, where: str) -> None:
    """Refuse intervals of several lengths, or detectors that report different intervals."""
    lengths = (table["t_end_min"] - table["t_start_min"]).round(6).unique()
    if lengths.size > 1:
        msg = (
            f"{where}: intervals of different lengths ({', '.join(f'{v:g}' for v in lengths)}"
            " min); every interval must be equally long"
        )
        raise OptionError(msg)
    grids = table.groupby("detector", sort=False)["t_start_min"].apply(tuple)
    first = grids.index[0]
    other = next((d for d in grids.index if grids[d] != grids[first]), None)
    if other is not None:
        msg = f"{where}: detectors {first} and {other} report different intervals"
        raise OptionError(msg)


def align(sources: Mapping[str, pd.DataFrame]) -> Aligned:
    """Align checked detector tables (by source name) on detector and interval.

    Refuses (``OptionError``) detectors, positions or intervals that differ between sources.
    """
    if len(sources) < 1:
        msg = "nothing to align: give at least one source"
        raise OptionError(msg)
    names = list(sources)
    reference_name = names[0]
    reference = sources[reference_name]
    detectors = tuple(dict.fromkeys(reference["detector"]))
    positions = reference.groupby("detector")["position_m"].first()
    first = reference[reference["detector"] == detectors[0]]
    t_start = first["t_start_min"].to_numpy(dtype=float)
    t_end = first["t_end_min"].to_numpy(dtype=float)
    grids: dict[str, dict[str, FloatArray]] = {}
    for name in names:
        table = sources[name]
        _same_detectors(reference_name, detectors, positions, name, table)
        _same_intervals(reference_name, t_start, t_end, name, table)
        indexed = table.set_index(["detector", "t_start_min"])
        grids[name] = {
            quantity: np.stack([indexed.loc[d, quantity].to_numpy(dtype=float) for d in detectors])
            for quantity in QUANTITIES
        }
    return Aligned(
        detectors,
        np.asarray([positions[d] for d in detectors], dtype=float),
        t_start,
        t_end,
        tuple(names),
        grids,
    )


def _same_detectors(
    ref_name: str,
    detectors: tuple[str, ...],
    positions: pd.Series,
    name: str,
    table: pd.DataFrame,
) -> None:
    theirs = set(table["detector"])
    only_ref = [d for d in detectors if d not in theirs]
    only_theirs = sorted(theirs - set(detectors))
    if only_ref or only_theirs:
        parts = []
        if only_ref:
            parts.append(f"{', '.join(only_ref)} only in {ref_name}")
        if only_theirs:
            parts.append(f"{', '.join(only_theirs)} only in {name}")
        msg = f"detectors do not match: {'; '.join(parts)}"
        raise OptionError(msg)
    their_positions = table.groupby("detector")["position_m"].first()
    for detector in detectors:
        gap = abs(float(their_positions[detector]) - float(positions[detector]))
        if gap > POSITION_TOLERANCE_M:
            msg = (
                f"detector {detector} sits at {float(positions[detector]):g} m in {ref_name} "
                f"but at {float(their_positions[detector]):g} m in {name}"
            )
            raise OptionError(msg)


def _same_intervals(
    ref_name: str, t_start: FloatArray, t_end: FloatArray, name: str, table: pd.DataFrame
) -> None:
    first = table[table["detector"] == table["detector"].iloc[0]]
    their_start = first["t_start_min"].to_numpy(dtype=float)
    their_end = first["t_end_min"].to_numpy(dtype=float)
    ref_length, their_length = t_end[0] - t_start[0], their_end[0] - their_start[0]
    if abs(ref_length - their_length) > _TIME_TOLERANCE_MIN:
        msg = (
            f"intervals do not match: {ref_name} has {ref_length:g}-min intervals, "
            f"{name} {their_length:g}-min ones"
        )
        raise OptionError(msg)
    if their_start.size != t_start.size or not np.allclose(
        their_start, t_start, atol=_TIME_TOLERANCE_MIN
    ):
        msg = (
            f"intervals do not match: {ref_name} covers {t_start[0]:g}-{t_end[-1]:g} min in "
            f"{t_start.size} intervals, {name} {their_start[0]:g}-{their_end[-1]:g} min in "
            f"{their_start.size}"
        )
        raise OptionError(msg)
