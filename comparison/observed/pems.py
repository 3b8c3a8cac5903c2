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

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import pandas as pd

from mchca import DETECTOR_COLUMNS, OptionError, mph_to_km_h, occupancy_to_veh_km, read_csv_file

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


@dataclass(frozen=True)
class StationMap:
    """Which PeMS stations to read, as which detectors, where; and the vehicle length."""

    detector: dict[str, str]
    position_m: dict[str, float]
    lanes: dict[str, int]
    effective_length_m: float = EFFECTIVE_VEHICLE_LENGTH_M
    path: Path | None = None

    def __post_init__(self) -> None:
        """Refuse a vehicle length that cannot be one."""
        if not self.effective_length_m > 0:
            msg = f"effective vehicle length must be > 0 m, got {self.effective_length_m:g}"
            raise OptionError(msg)


def read_station_map(path: Path, effective_length_m: float | None = None) -> StationMap:
    """Read a station map CSV (``station,detector,position_m[,lanes]``).

    ``effective_length_m`` defaults to ``EFFECTIVE_VEHICLE_LENGTH_M``.
    """
    table = read_csv_file(
        path, "station map CSV", error=OptionError, dtype={"station": str, "detector": str}
    )
    missing = [c for c in _MAP_COLUMNS if c not in table.columns]
    if missing:
        msg = (
            f"{path}: missing column(s) {', '.join(missing)}; expected station,detector,position_m"
        )
        raise OptionError(msg)
    for column in ("station", "detector"):
        repeated = table[column][table[column].duplicated()]
        if not repeated.empty:
            msg = f"{path}: {column} {repeated.iloc[0]} appears twice"
            raise OptionError(msg)
    positions = pd.to_numeric(table["position_m"], errors="coerce")
    if positions.isna().any() or (positions < 0).any():
        row = int(np.flatnonzero(positions.isna().to_numpy() | (positions < 0).to_numpy())[0])
        msg = f"{path}: row {row + 2}: position_m must be a number >= 0"
        raise OptionError(msg)
    lanes = _lanes(table, path) if "lanes" in table.columns else {}
    return StationMap(
        dict(zip(table["station"], table["detector"], strict=True)),
        dict(zip(table["station"], positions.astype(float), strict=True)),
        lanes,
        EFFECTIVE_VEHICLE_LENGTH_M if effective_length_m is None else effective_length_m,
        path,
    )


def _lanes(table: pd.DataFrame, path: Path) -> dict[str, int]:
    """The optional lanes column: station -> lanes (stations left empty are skipped)."""
    lanes: dict[str, int] = {}
    counts = pd.to_numeric(table["lanes"], errors="coerce")
    for station, count in zip(table["station"], counts, strict=True):
        if not np.isfinite(count):
            continue
        if count < 1:
            msg = f"{path}: station {station}: lanes must be >= 1"
            raise OptionError(msg)
        lanes[str(station)] = int(count)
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

    Only the stations of the map are kept; one of them missing from the file, or rows that
    do not parse, are an :class:`~mchca.OptionError` naming the file and what is wrong.
    """
    raw = _read_rows(path)
    raw["station"] = raw["station"].astype(str).str.strip()
    absent = [s for s in stations.detector if s not in set(raw["station"])]
    if absent:
        msg = f"{path}: station(s) {', '.join(absent)} of the station map are not in the file"
        raise OptionError(msg)
    raw = raw[raw["station"].isin(list(stations.detector))].copy()
    times = pd.to_datetime(raw["timestamp"].str.strip(), format=_TIMESTAMP_FORMAT, errors="coerce")
    if times.isna().any():
        value = raw.loc[times.isna(), "timestamp"].iloc[0]
        msg = f"{path}: timestamp {value!r} is not MM/DD/YYYY HH:MM:SS"
        raise OptionError(msg)
    start_min = (times - times.min()).dt.total_seconds().to_numpy() / 60.0
    steps = np.diff(np.unique(start_min))
    if steps.size == 0:
        msg = f"{path}: one interval only; at least two are needed"
        raise OptionError(msg)
    interval_min = float(steps.min())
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
    return table.loc[:, list(DETECTOR_COLUMNS)]


def _read_rows(path: Path) -> pd.DataFrame:
    raw = read_csv_file(
        path, "PeMS station file", error=OptionError, header=None, dtype=str, skipinitialspace=True
    )
    if raw.shape[1] < len(PEMS_COLUMNS):
        msg = (
            f"{path}: {raw.shape[1]} columns; a PeMS station_5min file has at least "
            f"{len(PEMS_COLUMNS)} ({', '.join(PEMS_COLUMNS)})"
        )
        raise OptionError(msg)
    raw = raw.iloc[:, : len(PEMS_COLUMNS)]
    raw.columns = list(PEMS_COLUMNS)
    return raw


def _numbers(raw: pd.DataFrame, column: str, path: Path) -> FloatArray:
    values = pd.to_numeric(raw[column], errors="coerce")
    bad = values.isna() & raw[column].notna() & (raw[column].str.strip() != "")
    if bad.any():
        msg = f"{path}: column {column} holds {raw.loc[bad, column].iloc[0]!r}, not a number"
        raise OptionError(msg)
    result: FloatArray = values.to_numpy(dtype=float)
    return result
