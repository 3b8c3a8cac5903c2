"""Observed data in the PeMS 5-minute station layout, turned into a detector table.

Traffic agencies publish station files in the layout of Caltrans PeMS ``station_5min``:
comma-separated, no header, one row per station and interval, the columns

    Timestamp (MM/DD/YYYY HH:MM:SS, start of the interval), Station, District, Freeway,
    Direction, Lane Type, Station Length, Samples, % Observed, Total Flow (vehicles over
    all lanes in the interval), Avg Occupancy (0-1, mean over lanes), Avg Speed (mph,
    flow-weighted mean; empty where not measured)

then five columns per lane (samples, flow, occupancy, speed, observed), which are not
needed here. A *station map* (CSV: ``station,detector,position_m`` and optionally
``lanes``) says which stations to use, under which detector ids, at which positions (m
from the entrance of the modelled road). Conversions:

- flow (veh/h) = Total Flow x 60 / interval (min);
- density (veh/km/lane) = Avg Occupancy / effective vehicle length
  (:func:`mchca.units.occupancy_to_veh_km`);
- speed (km/h) from mph; where it is empty and the map gives ``lanes``, flow per lane /
  density (the usual single-loop estimate), else left empty;
- time (min) from the earliest timestamp in the file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import pandas as pd

from mchca import (
    DETECTOR_COLUMNS,
    DataError,
    OptionError,
    mph_to_km_h,
    occupancy_to_veh_km,
    read_csv_file,
)

if TYPE_CHECKING:
    from pathlib import Path

PEMS_COLUMNS = (
    "timestamp",
    "station",
    "district",
    "freeway",
    "direction",
    "lane_type",
    "station_length",
    "samples",
    "observed_pct",
    "total_flow",
    "avg_occupancy",
    "avg_speed_mph",
)
"""The first twelve columns of a PeMS station_5min file, in order (per-lane ones follow)."""

EFFECTIVE_VEHICLE_LENGTH_M = 6.7
"""Default effective vehicle length (m) for density from occupancy: a car of about 4.5-5 m
plus a loop detector of about 1.8 m (6 ft), the 22 ft that single-loop speed estimates
commonly take for mixed traffic. Heavy-vehicle shares raise it; give the site's own value
where it is known (density scales as 1 / length)."""

FloatArray = npt.NDArray[np.float64]

_TIMESTAMP_FORMAT = "%m/%d/%Y %H:%M:%S"
_MAP_COLUMNS = ("station", "detector", "position_m")


MIN_EFFECTIVE_LENGTH_M = 3.0
MAX_EFFECTIVE_LENGTH_M = 30.0
"""Effective vehicle lengths (m) outside these are not a vehicle plus a loop: a car is about
4.5 m long, a loop 1.8 m; a truck-only lane reaches about 20-25 m."""

_LANE_FIELDS = 5
"""Columns per lane after the first twelve: samples, flow, occupancy, speed, observed."""


@dataclass(frozen=True)
class StationMap:
    """Which PeMS stations to read, as which detectors, where; and the vehicle length."""

    detector: dict[str, str]
    position_m: dict[str, float]
    lanes: dict[str, int]
    effective_length_m: float = EFFECTIVE_VEHICLE_LENGTH_M
    path: Path | None = None
    row: dict[str, int] = field(default_factory=dict)
    """Station -> its 1-based line in the map file (for messages)."""

    def __post_init__(self) -> None:
        """Refuse a vehicle length that cannot be one."""
        length = self.effective_length_m
        if not (MIN_EFFECTIVE_LENGTH_M <= length <= MAX_EFFECTIVE_LENGTH_M):
            msg = (
                f"effective vehicle length must be a finite {MIN_EFFECTIVE_LENGTH_M:g}-"
                f"{MAX_EFFECTIVE_LENGTH_M:g} m (a vehicle plus the loop), got {length:g}"
            )
            raise OptionError(msg, option="effective_vehicle_length")

    def where(self, station: str, column: str) -> str:
        """``map.csv: row N, column C`` of one station, for a message that blames the map."""
        return f"{self.path or 'station map'}: row {self.row.get(station, '-')}, column {column}"


def read_station_map(path: Path, effective_length_m: float | None = None) -> StationMap:
    """Read a station map CSV (``station,detector,position_m[,lanes]``), its cells checked.

    ``effective_length_m`` defaults to ``EFFECTIVE_VEHICLE_LENGTH_M``.
    """
    table = read_csv_file(
        path, "station map CSV", error=OptionError, dtype=str, keep_default_na=False
    )
    missing = [c for c in _MAP_COLUMNS if c not in table.columns]
    if missing:
        msg = (
            f"{path}: missing column(s) {', '.join(missing)}; expected station,detector,position_m"
        )
        raise OptionError(msg)
    unknown = [c for c in table.columns if c not in (*_MAP_COLUMNS, "lanes")]
    if unknown:
        msg = f"{path}: row 1, column {unknown[0]}: not a station map column"
        raise DataError(msg)
    for column in ("station", "detector"):
        table[column] = table[column].str.strip()
        empty = table[column] == ""
        if empty.any():
            msg = f"{path}: row {int(np.flatnonzero(empty)[0]) + 2}, column {column}: empty cell"
            raise DataError(msg)
        repeated = table[column][table[column].duplicated()]
        if not repeated.empty:
            msg = f"{path}: {column} {repeated.iloc[0]} appears twice"
            raise OptionError(msg)
    positions = pd.to_numeric(table["position_m"], errors="coerce")
    bad = ~np.isfinite(positions.to_numpy(dtype=float)) | (positions < 0).to_numpy()
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        msg = f"{path}: row {row + 2}: position_m must be a number >= 0"
        raise OptionError(msg)
    repeated = positions.duplicated().to_numpy()
    if repeated.any():
        row = int(np.flatnonzero(repeated)[0])
        msg = (
            f"{path}: row {row + 2}, column position_m: {positions.iloc[row]:g} m is the"
            " position of another station"
        )
        raise DataError(msg)
    lanes = _lanes(table, path) if "lanes" in table.columns else {}
    return StationMap(
        dict(zip(table["station"], table["detector"], strict=True)),
        dict(zip(table["station"], positions.astype(float), strict=True)),
        lanes,
        EFFECTIVE_VEHICLE_LENGTH_M if effective_length_m is None else effective_length_m,
        path,
        {station: row + 2 for row, station in enumerate(table["station"])},
    )


def _lanes(table: pd.DataFrame, path: Path) -> dict[str, int]:
    """The optional lanes column: station -> lanes (stations left empty are skipped)."""
    lanes: dict[str, int] = {}
    for row, (station, text) in enumerate(zip(table["station"], table["lanes"], strict=True)):
        cell = str(text).strip()
        if not cell:
            continue
        if not cell.isdigit() or int(cell) < 1:
            msg = f"{path}: row {row + 2}, column lanes: {cell!r} is not a whole number >= 1"
            raise DataError(msg)
        lanes[str(station)] = int(cell)
    return lanes


def is_pems_file(path: Path) -> bool:
    """Whether a file's first line looks like a PeMS station row (a timestamp, no header)."""
    try:
        with path.open(encoding="utf-8", errors="replace") as handle:
            first = handle.readline().split(",", 1)[0].strip()
    except OSError:
        return False
    try:
        pd.to_datetime(first, format=_TIMESTAMP_FORMAT)
    except ValueError:
        return False
    return True


def read_pems_stations(path: Path, stations: StationMap) -> pd.DataFrame:
    """Read a PeMS station_5min file into a detector table (``DETECTOR_COLUMNS``).

    Time in minutes from the earliest timestamp; see :func:`read_pems`.
    """
    return read_pems(path, stations)[0]


def read_pems(path: Path, stations: StationMap) -> tuple[pd.DataFrame, float]:
    """A PeMS file as a detector table and the clock (min after midnight) of its time 0.

    Only the stations of the map are kept. Refused, in one line naming the file (or the map,
    where the map is at fault), the row and the column: a station of the map missing from
    the file, rows whose lane columns disagree with the station's lanes, cells that do not
    parse, and a station without a row for an interval (a gap).
    """
    raw = _read_rows(path)
    absent = [s for s in stations.detector if s not in set(raw["station"])]
    if absent:
        where = stations.where(absent[0], "station")
        msg = f"{where}: station(s) {', '.join(absent)} of the station map are not in {path}"
        raise OptionError(msg)
    raw = raw[raw["station"].isin(list(stations.detector))].copy()
    _check_lane_fields(raw, stations, path)
    times = pd.to_datetime(raw["timestamp"].str.strip(), format=_TIMESTAMP_FORMAT, errors="coerce")
    if times.isna().any():
        value = raw.loc[times.isna(), "timestamp"].iloc[0]
        row = int(raw.index[times.isna().to_numpy()][0]) + 1
        msg = f"{path}: row {row}, column timestamp: {value!r} is not MM/DD/YYYY HH:MM:SS"
        raise OptionError(msg)
    first = times.min()
    start_min = (times - first).dt.total_seconds().to_numpy() / 60.0
    steps = np.diff(np.unique(start_min))
    if steps.size == 0:
        msg = f"{path}: one interval only; at least two are needed"
        raise OptionError(msg)
    interval_min = float(steps.min())
    _check_gaps(raw, start_min, interval_min, path)
    numbers = {c: _numbers(raw, c, path) for c in ("total_flow", "avg_occupancy", "avg_speed_mph")}
    occupancy = numbers["avg_occupancy"]
    if (occupancy > 1).any():
        msg = f"{path}: Avg Occupancy reaches {np.nanmax(occupancy):g}; PeMS gives it as 0-1"
        raise OptionError(msg)
    flow_veh_h = numbers["total_flow"] * 60.0 / interval_min
    density = occupancy_to_veh_km(occupancy, stations.effective_length_m)
    speed = mph_to_km_h(numbers["avg_speed_mph"])
    lanes = raw["station"].map(stations.lanes).to_numpy(dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        estimate = np.where(density > 0, flow_veh_h / lanes / density, np.nan)
    filled = np.where(np.isnan(speed), estimate, speed)
    table = pd.DataFrame(
        {
            "detector": raw["station"].map(stations.detector).to_numpy(),
            "position_m": raw["station"].map(stations.position_m).to_numpy(dtype=float),
            "t_start_min": start_min,
            "t_end_min": start_min + interval_min,
            "density_veh_km_lane": density,
            "flow_veh_h": flow_veh_h,
            "speed_km_h": filled,
        }
    )
    clock = float(first.hour * 60 + first.minute + first.second / 60.0)
    return table.loc[:, list(DETECTOR_COLUMNS)], clock


def _read_rows(path: Path) -> pd.DataFrame:
    """The first twelve fields of every row, plus ``fields`` (the row's count); index = row - 1.

    Rows may differ in length: each station has its own number of lanes.
    """
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as err:
        msg = f"{path}: cannot read the PeMS station file ({err.strerror})"
        raise OptionError(msg) from None
    lines = pd.Series(text.splitlines(), dtype=object)
    lines = lines[lines.str.strip() != ""]
    if lines.empty:
        msg = f"{path}: no rows (expected a PeMS station file)"
        raise OptionError(msg)
    fields = lines.str.count(",").to_numpy() + 1
    short = fields < len(PEMS_COLUMNS)
    if short.any():
        row = int(lines.index[short][0]) + 1
        msg = (
            f"{path}: row {row}, column {PEMS_COLUMNS[int(fields[short][0])]}: missing; the row "
            f"has {int(fields[short][0])} fields, a PeMS station_5min row at least "
            f"{len(PEMS_COLUMNS)} ({', '.join(PEMS_COLUMNS)})"
        )
        raise OptionError(msg)
    raw = lines.str.split(",", n=len(PEMS_COLUMNS), expand=True).iloc[:, : len(PEMS_COLUMNS)]
    raw.columns = list(PEMS_COLUMNS)
    raw = raw.apply(lambda column: column.str.strip())
    raw["fields"] = fields
    return raw


def _check_lane_fields(raw: pd.DataFrame, stations: StationMap, path: Path) -> None:
    """Each row has five columns per lane; as many lanes as the map gives its station."""
    per_lane = raw["fields"].to_numpy() - len(PEMS_COLUMNS)
    ragged = per_lane % _LANE_FIELDS != 0
    if ragged.any():
        row = int(raw.index[ragged][0]) + 1
        msg = (
            f"{path}: row {row}, column #{len(PEMS_COLUMNS) + 1}: {int(per_lane[ragged][0])}"
            f" per-lane fields, not {_LANE_FIELDS} per lane"
        )
        raise OptionError(msg)
    expected = raw["station"].map(stations.lanes).to_numpy(dtype=float)
    wrong = np.isfinite(expected) & (per_lane // _LANE_FIELDS != expected)
    if wrong.any():
        i = int(np.flatnonzero(wrong)[0])
        station = str(raw["station"].iloc[i])
        msg = (
            f"{path}: row {int(raw.index[i]) + 1}, column #{len(PEMS_COLUMNS) + 1}: station "
            f"{station} has {int(per_lane[i]) // _LANE_FIELDS} lane(s) here; the station map "
            f"({stations.where(station, 'lanes')}) gives {int(expected[i])}"
        )
        raise DataError(msg)


def _check_gaps(raw: pd.DataFrame, start_min: FloatArray, interval_min: float, path: Path) -> None:
    """Every station has one row per interval from the first to the last; no gap, no repeat."""
    frame = pd.DataFrame(
        {"station": raw["station"].to_numpy(), "t": start_min, "row": raw.index + 1}
    )
    frame = frame.sort_values(["station", "t"], kind="stable")
    steps = frame.groupby("station", sort=False)["t"].diff().to_numpy()
    bad = np.isfinite(steps) & ~np.isclose(steps, interval_min)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        row = frame.iloc[i]
        missing = round(steps[i] / interval_min) - 1
        what = (
            "a repeated interval"
            if steps[i] < interval_min
            else f"gap: {missing} missing {interval_min:g}-min interval(s) before it"
        )
        msg = f"{path}: row {int(row['row'])}, column timestamp: station {row['station']}: {what}"
        raise DataError(msg)
    spans = frame.groupby("station")["t"].agg(["min", "max"])
    short = (spans["min"] != spans["min"].min()) | (spans["max"] != spans["max"].max())
    if short.any():
        station = spans.index[short.to_numpy()][0]
        msg = (
            f"{path}: row -, column timestamp: station {station} covers fewer intervals than"
            " the others"
        )
        raise DataError(msg)


def _numbers(raw: pd.DataFrame, column: str, path: Path) -> FloatArray:
    values = pd.to_numeric(raw[column], errors="coerce")
    bad = values.isna() & raw[column].notna() & (raw[column].str.strip() != "")
    if bad.any():
        row = int(raw.index[bad.to_numpy()][0]) + 1
        msg = (
            f"{path}: row {row}, column {column}: {raw.loc[bad, column].iloc[0]!r} is not a number"
        )
        raise OptionError(msg)
    result: FloatArray = values.to_numpy(dtype=float)
    return result
