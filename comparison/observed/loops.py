"""Loop-detector files of real roads, read into the project's detector schema.

A *station table* (CSV: ``detector,position_m,lanes,file``; ``source_file`` is accepted for
``file``, extra columns such as ``km_post`` are ignored) names one file per cross-section,
relative to the table's folder. Each file is one time series of one cross-section; how its
columns give time, flow and speed is a :class:`ColumnMap`. Two layouts are built in and
recognised from the file's own header line (the names of its leading columns):

``a9``
    whitespace separated, ``#`` comments; ``t r v`` then per lane ``r_P v_P r_L v_L r v``.
    ``r`` is the density per main lane (veh/km/lane) and ``v`` the speed (km/h), so the total
    flow is ``lanes * r * v`` (veh/h) and the density is ``r``.
``a5``
    a ``#`` header with the number of main lanes and the km post; ``t Qav vAvg vHarm`` then
    per lane ``Qcar vcar Qtruck vtruck``. ``Qav`` is the mean lane flow (veh/h/lane), so the
    total is ``lanes * Qav``; the speed is ``vHarm``, the harmonic mean, which is the one that
    makes ``flow = lanes * density * speed`` hold; the truck share is sum(Qtruck) / total.

The result is the project's detector schema, ``detector, position_m, t_start_min,
t_end_min, density_veh_km_lane, flow_veh_h, speed_km_h`` (+ ``truck_share`` where the
files have trucks), times in minutes after midnight, the clock of the files kept.

Every fault of the input raises :class:`ObservedDataError` with one line naming the file,
the row (the 1-based line number in that file) and the column, so a user can go there.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import pandas as pd

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

FloatArray = npt.NDArray[np.float64]

SCHEMA = (
    "detector",
    "position_m",
    "t_start_min",
    "t_end_min",
    "density_veh_km_lane",
    "flow_veh_h",
    "speed_km_h",
)
"""The project's detector columns, in order; ``truck_share`` may follow."""

MAX_FLOW_VEH_H_LANE = 4000.0
"""Above this a lane's flow is impossible (the record is about 2500-3000 veh/h/lane)."""

MAX_SPEED_KM_H = 300.0
"""Above this a loop's speed is a fault, not a vehicle."""

MAX_DENSITY_VEH_KM_LANE = 300.0
"""Above this a lane holds more than bumper-to-bumper cars (about 150-200 veh/km)."""

CONSTANT_RUN_MIN = 30.0
"""A station whose speed or flow repeats exactly for this long while the others vary looks
imputed (a stuck loop or a filled gap): :func:`flag_stations` names it."""


class ObservedDataError(ValueError):
    """A fault in observed detector data: one line naming file, row, column and the fault."""


def _fail(file: Path | str, row: int | None, column: str, what: str) -> ObservedDataError:
    """The error for one fault; ``row`` is the 1-based line number in ``file``."""
    where = f"row {row}" if row is not None else "row -"
    return ObservedDataError(f"{file}: {where}, column {column!r}: {what}")


@dataclass(frozen=True)
class ColumnMap:
    """How a loop file's columns give time (min), total flow (veh/h) and speed (km/h).

    ``fixed`` names the columns before the per-lane blocks, ``per_lane`` the columns of one
    lane's block (``{i}`` is the 1-based lane number). The total flow over the main lanes is
    ``lanes * file[flow]``, times ``file[speed]`` when ``flow_is_density`` (the column is a
    density per lane, veh/km/lane). ``truck_flow`` names the per-lane truck flow (veh/h)
    where the files have one.
    """

    name: str
    fixed: tuple[str, ...]
    per_lane: tuple[str, ...]
    time: str
    flow: str
    speed: str
    flow_is_density: bool
    truck_flow: str | None = None

    def columns(self, lanes: int) -> tuple[str, ...]:
        """Every column name of a file with ``lanes`` main lanes, in file order."""
        blocks = tuple(c.format(i=i) for i in range(1, lanes + 1) for c in self.per_lane)
        return self.fixed + blocks


A9 = ColumnMap(
    name="a9",
    fixed=("t", "r", "v"),
    per_lane=("r_{i}_P", "v_{i}_P", "r_{i}_L", "v_{i}_L", "r_{i}", "v_{i}"),
    time="t",
    flow="r",
    speed="v",
    flow_is_density=True,
)
A5 = ColumnMap(
    name="a5",
    fixed=("t", "Qav", "vAvg", "vHarm"),
    per_lane=("Q{i}car", "v{i}car", "Q{i}truck", "v{i}truck"),
    time="t",
    flow="Qav",
    speed="vHarm",
    flow_is_density=False,
    truck_flow="Q{i}truck",
)
LAYOUTS = (A9, A5)
"""The built-in layouts, recognised by the names of their leading columns."""

_LANES_HEADER = re.compile(r"number of main lanes\s*=\s*(\S+)", re.IGNORECASE)
_UNSIGNED_INT = re.compile(r"\d+")


def _header_names(comment: str) -> list[str]:
    """A comment line's column names without units: ``#t(min) Qav(/h)`` -> ``t, Qav``."""
    return [tok.split("(")[0] for tok in comment.lstrip("#").split()]


def detect_layout(path: Path, comments: Sequence[str]) -> ColumnMap:
    """The built-in layout whose leading column names a header line of the file starts with."""
    for line in comments:
        names = _header_names(line)
        for layout in LAYOUTS:
            if tuple(names[: len(layout.fixed)]) == layout.fixed:
                return layout
    known = ", ".join(f"{lay.name} ({' '.join(lay.fixed)} ...)" for lay in LAYOUTS)
    raise _fail(path, None, "header", f"no header line of a known layout: {known}")


def _parse_number(text: str) -> float:
    """One cell as a finite float, or ValueError."""
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(text)
    return value


def _read_rows(path: Path) -> tuple[list[str], list[int], list[list[str]]]:
    """The file's comment lines, the line numbers of its data rows and their fields."""
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise _fail(path, None, "file", f"cannot read: {exc.strerror}") from exc
    comments: list[str] = []
    numbers: list[int] = []
    rows: list[list[str]] = []
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            comments.append(stripped)
            continue
        numbers.append(number)
        rows.append(stripped.split())
    return comments, numbers, rows


def _to_matrix(
    path: Path, names: tuple[str, ...], numbers: list[int], rows: list[list[str]]
) -> FloatArray:
    """The rows as floats [row, column]; a short row or a non-number names its cell."""
    width = len(names)
    for number, fields in zip(numbers, rows, strict=True):
        if len(fields) < width:
            missing = names[len(fields)]
            raise _fail(
                path, number, missing, f"empty cell: the row has {len(fields)} of {width} fields"
            )
        if len(fields) > width:
            raise _fail(
                path,
                number,
                f"#{width + 1}",
                f"the row has {len(fields)} fields, {width} expected for this layout",
            )
    try:
        matrix = np.array(rows, dtype=np.float64).reshape(len(rows), width)
    except ValueError:
        matrix = None
    if matrix is None or not np.isfinite(matrix).all():
        # Only on a fault: find the first bad cell to name it.
        for number, fields in zip(numbers, rows, strict=True):
            for name, cell in zip(names, fields, strict=True):
                try:
                    _parse_number(cell)
                except ValueError:
                    raise _fail(path, number, name, f"{cell!r} is not a finite number") from None
    assert matrix is not None  # every bad cell raised above
    return matrix


def _check_times(path: Path, t: FloatArray, numbers: list[int], column: str) -> float:
    """The file's interval (min): times strictly increasing, evenly spaced, no gaps."""
    if t.size < 2:  # noqa: PLR2004 - an interval needs two rows
        raise _fail(
            path,
            numbers[0] if numbers else None,
            column,
            f"{t.size} data row(s): at least 2 are needed to know the interval",
        )
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        i = int(bad[0])
        what = "duplicated" if steps[i] == 0 else f"unsorted: it follows t={t[i]:g}"
        raise _fail(
            path, numbers[i + 1], column, f"time {t[i + 1]:g} min {what} (line {numbers[i]})"
        )
    values, counts = np.unique(steps, return_counts=True)
    interval = float(values[np.argmax(counts)])
    off = np.flatnonzero(~np.isclose(steps, interval, rtol=0.0, atol=1e-9))
    if off.size:
        i = int(off[0])
        ratio = steps[i] / interval
        if ratio > 1 and math.isclose(ratio, round(ratio), abs_tol=1e-9):
            raise _fail(
                path,
                numbers[i + 1],
                column,
                f"gap: {round(ratio) - 1} missing interval(s) of {interval:g} min"
                f" between t={t[i]:g} and t={t[i + 1]:g}",
            )
        raise _fail(
            path,
            numbers[i + 1],
            column,
            f"mixed intervals: {steps[i]:g} min after t={t[i]:g}, the file's"
            f" interval is {interval:g} min",
        )
    return interval


def _check_range(
    path: Path, numbers: list[int], values: FloatArray, *, column: str, limit: float, what: str
) -> None:
    """Values must lie in [0, limit]; the first outside names its line."""
    bad = np.flatnonzero((values < 0) | (values > limit))
    if bad.size:
        i = int(bad[0])
        kind = "negative" if values[i] < 0 else f"impossible (over {limit:g})"
        raise _fail(path, numbers[i], column, f"{what} {values[i]:g} is {kind}")


def read_loop_file(path: Path, lanes: int, *, layout: ColumnMap | None = None) -> pd.DataFrame:
    """One cross-section's file, checked, as a detector table without detector columns.

    Columns ``t_start_min, t_end_min, density_veh_km_lane, flow_veh_h, speed_km_h``
    (+ ``truck_share``); ``layout`` detected when not given.

    A minute with no vehicle (flow 0 and speed 0) has no speed: it reads as NaN, density 0.
    """
    if not path.is_file():
        raise _fail(path, None, "file", "station file is missing")
    comments, numbers, rows = _read_rows(path)
    layout = layout or detect_layout(path, comments)
    for line in comments:
        match = _LANES_HEADER.search(line)
        if match and match.group(1) != str(lanes):
            raise _fail(
                path,
                None,
                "lanes",
                f"the header says {match.group(1)} main lanes, the station table {lanes}",
            )
    if not rows:
        raise _fail(path, None, layout.time, "no data rows")
    names = layout.columns(lanes)
    data = _to_matrix(path, names, numbers, rows)
    col = {name: data[:, i] for i, name in enumerate(names)}
    t = col[layout.time]
    interval = _check_times(path, t, numbers, layout.time)
    speed = col[layout.speed].copy()
    _check_range(
        path, numbers, speed, column=layout.speed, limit=MAX_SPEED_KM_H, what="speed (km/h)"
    )
    per_lane = col[layout.flow] * speed if layout.flow_is_density else col[layout.flow]
    flow_name = f"{layout.flow}*{layout.speed}" if layout.flow_is_density else layout.flow
    _check_range(
        path,
        numbers,
        per_lane,
        column=flow_name,
        limit=MAX_FLOW_VEH_H_LANE,
        what="flow (veh/h/lane)",
    )
    stopped = np.flatnonzero((speed == 0) & (per_lane > 0))
    if stopped.size:
        i = int(stopped[0])
        raise _fail(
            path,
            numbers[i],
            layout.speed,
            f"speed 0 km/h with flow {per_lane[i]:g} veh/h/lane is impossible",
        )
    # No vehicle, no speed: NaN (missing), and the density of an empty road, 0.
    speed[(speed == 0) & (per_lane == 0)] = np.nan
    with np.errstate(invalid="ignore", divide="ignore"):
        density = np.where(per_lane > 0, per_lane / speed, 0.0)
    density_name = layout.flow if layout.flow_is_density else f"{layout.flow}/{layout.speed}"
    _check_range(
        path,
        numbers,
        density,
        column=density_name,
        limit=MAX_DENSITY_VEH_KM_LANE,
        what="density (veh/km/lane)",
    )
    out = pd.DataFrame(
        {
            "t_start_min": t,
            "t_end_min": t + interval,
            "density_veh_km_lane": density,
            "flow_veh_h": lanes * per_lane,
            "speed_km_h": speed,
        }
    )
    if layout.truck_flow is not None:
        trucks = sum(col[layout.truck_flow.format(i=i)] for i in range(1, lanes + 1))
        total = lanes * per_lane
        with np.errstate(invalid="ignore", divide="ignore"):
            out["truck_share"] = np.where(total > 0, trucks / total, np.nan)
    return out


@dataclass(frozen=True)
class Station:
    """One row of a station table: the file of a cross-section, its position and lanes."""

    detector: str
    position_m: float
    lanes: int
    file: Path
    row: int
    """1-based line of the station table."""


def _table_row(
    table: Path, row: int, record: dict[str, str], file_col: str, data_dir: Path
) -> Station:
    """One row of a station table, its cells checked (``row``: its 1-based line)."""
    for column in ("detector", "position_m", "lanes", file_col):
        if not str(record[column]).strip():
            raise _fail(table, row, column, "empty cell")
    try:
        position = _parse_number(record["position_m"])
    except ValueError:
        raise _fail(
            table, row, "position_m", f"{record['position_m']!r} is not a finite number"
        ) from None
    lanes_text = record["lanes"].strip()
    if not _UNSIGNED_INT.fullmatch(lanes_text) or int(lanes_text) == 0:
        raise _fail(table, row, "lanes", f"{lanes_text!r} is not a positive whole number")
    path = data_dir / record[file_col].strip()
    if not path.is_file():
        raise _fail(table, row, file_col, f"station file {path} is missing")
    return Station(record["detector"].strip(), position, int(lanes_text), path, row)


def read_station_table(table: Path, *, data_dir: Path | None = None) -> list[Station]:
    """The stations of a table CSV, checked.

    Cells filled, positions increasing, lanes whole and positive, every file present.

    Files are relative to ``data_dir``; by default the table's folder for a ``file`` column,
    and its ``raw/`` folder for a ``source_file`` column (the project's observed sets keep
    the source's files, named by ``source_file``, in ``raw/`` beside the table).
    """
    if not table.is_file():
        raise _fail(table, None, "file", "station table is missing")
    frame = pd.read_csv(table, dtype=str, keep_default_na=False, skip_blank_lines=False)
    file_col = "file" if "file" in frame.columns else "source_file"
    if data_dir is None:
        data_dir = table.parent if file_col == "file" else table.parent / "raw"
    for column in ("detector", "position_m", "lanes", file_col):
        if column not in frame.columns:
            raise _fail(table, 1, column, "column is missing from the header")
    stations: list[Station] = []
    for index, record in enumerate(frame.to_dict("records")):
        # Line 1 is the header.
        station = _table_row(table, index + 2, record, file_col, data_dir)
        if stations and station.position_m <= stations[-1].position_m:
            raise _fail(
                table,
                station.row,
                "position_m",
                f"position {station.position_m:g} m does not increase (previous"
                f" {stations[-1].position_m:g} m, row {stations[-1].row})",
            )
        if any(s.detector == station.detector for s in stations):
            raise _fail(table, station.row, "detector", f"detector {station.detector!r} repeats")
        stations.append(station)
    if not stations:
        raise _fail(table, None, "detector", "the station table has no stations")
    return stations


def read_stations(
    table: Path, *, data_dir: Path | None = None, layout: ColumnMap | None = None
) -> pd.DataFrame:
    """Every station of a table as one detector table (:data:`SCHEMA`).

    Sorted by station then time; all files must share one interval. ``data_dir``: see
    :func:`read_station_table`; ``layout`` detected per file when not given.
    """
    frames: list[pd.DataFrame] = []
    first: tuple[Station, float] | None = None
    for station in read_station_table(table, data_dir=data_dir):
        frame = read_loop_file(station.file, station.lanes, layout=layout)
        interval = float(frame["t_end_min"].iloc[0] - frame["t_start_min"].iloc[0])
        if first is None:
            first = (station, interval)
        elif not math.isclose(interval, first[1]):
            raise _fail(
                station.file,
                None,
                "t",
                f"mixed intervals: {interval:g} min here, {first[1]:g} min in {first[0].file.name}",
            )
        frame.insert(0, "position_m", station.position_m)
        frame.insert(0, "detector", station.detector)
        frames.append(frame)
    out = pd.concat(frames, ignore_index=True)
    if "truck_share" in out.columns and out["truck_share"].isna().all():
        out = out.drop(columns="truck_share")
    return out


def _interval(table: pd.DataFrame) -> float:
    """The one interval (min) of a detector table."""
    widths = (table["t_end_min"] - table["t_start_min"]).to_numpy(dtype=np.float64)
    if widths.size == 0:
        raise _fail("table", None, "t_start_min", "the detector table is empty")
    if not np.allclose(widths, widths[0]):
        i = int(np.flatnonzero(~np.isclose(widths, widths[0]))[0])
        raise _fail(
            "table",
            i + 2,
            "t_end_min",
            f"mixed intervals: {widths[i]:g} min here, {widths[0]:g} min in row 2",
        )
    return float(widths[0])


def aggregate(table: pd.DataFrame, interval_min: float) -> pd.DataFrame:
    """A detector table at ``interval_min``, a whole multiple of its own interval.

    Intervals are aligned to whole multiples of ``interval_min`` after midnight; an
    incomplete one at either end is dropped. Flow is the mean; speed the flow-weighted
    harmonic mean sum(q) / sum(q / v) (space-mean, so that q = lanes k v still holds); the
    density is then q / (lanes v), which equals the mean of the densities (sum(q/v)/(n lanes)),
    so no lane count is needed. A truck share is flow weighted.
    """
    base = _interval(table)
    ratio = interval_min / base
    if ratio < 1 or not math.isclose(ratio, round(ratio), abs_tol=1e-9):
        raise _fail(
            "aggregate",
            None,
            "t_start_min",
            f"{interval_min:g} min is not a whole multiple of the table's {base:g} min",
        )
    k = round(ratio)
    frame = table.copy()
    frame["_bin"] = np.floor(frame["t_start_min"] / interval_min + 1e-9) * interval_min
    flow = frame["flow_veh_h"].to_numpy(dtype=np.float64)
    speed = frame["speed_km_h"].to_numpy(dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        frame["_q_over_v"] = np.where(flow > 0, flow / speed, 0.0)
    if "truck_share" in frame.columns:
        frame["_trucks"] = frame["truck_share"].fillna(0.0) * frame["flow_veh_h"]
    keys = ["detector", "position_m", "_bin"]
    grouped = frame.groupby(keys, sort=False)
    out = grouped.agg(
        _n=("flow_veh_h", "size"),
        flow_veh_h=("flow_veh_h", "mean"),
        _q=("flow_veh_h", "sum"),
        _q_over_v=("_q_over_v", "sum"),
        density_veh_km_lane=("density_veh_km_lane", "mean"),
        _v_mean=("speed_km_h", "mean"),
        **({"_trucks": ("_trucks", "sum")} if "truck_share" in frame.columns else {}),
    ).reset_index()
    out = out[out["_n"] == k]
    with np.errstate(invalid="ignore", divide="ignore"):
        harmonic = out["_q"] / out["_q_over_v"]
    # An interval without vehicles has no flow-weighted speed: the plain mean stands in.
    out["speed_km_h"] = harmonic.where(out["_q"] > 0, out["_v_mean"])
    out["t_start_min"] = out["_bin"]
    out["t_end_min"] = out["_bin"] + interval_min
    columns = list(SCHEMA)
    if "_trucks" in out.columns:
        out["truck_share"] = (out["_trucks"] / out["_q"]).where(out["_q"] > 0)
        columns.append("truck_share")
    return out[columns].reset_index(drop=True)


def _constant_runs(values: FloatArray) -> list[tuple[int, int]]:
    """(start, length) of every run of exactly repeated, non-missing values."""
    runs: list[tuple[int, int]] = []
    start = 0
    for i in range(1, values.size + 1):
        if i == values.size or values[i] != values[start] or np.isnan(values[start]):
            if not np.isnan(values[start]):
                runs.append((start, i - start))
            start = i
    return runs


def flag_stations(table: pd.DataFrame) -> dict[str, str]:
    """Stations whose data look impossible or imputed, each with a one-line reason.

    Flagged: values outside the physical limits (negative; flow over 4000 veh/h/lane, which
    is density times speed; speed over 300 km/h; density over 300 veh/km/lane); a flow of 0
    with a speed above 0 (nothing passed, yet a speed was measured); a speed or flow
    repeated exactly for :data:`CONSTANT_RUN_MIN` or more while at least half of the other
    stations vary over the same minutes (real traffic never holds still that long: such
    runs are a stuck loop or a filled gap). The caller leaves them out.
    """
    interval = _interval(table)
    need = math.ceil(CONSTANT_RUN_MIN / interval - 1e-9)
    flags: dict[str, str] = {}
    wide = {
        name: table.pivot_table(
            index="t_start_min", columns="detector", values=name, sort=False, dropna=False
        )
        for name in ("flow_veh_h", "speed_km_h")
    }
    times = wide["flow_veh_h"].index.to_numpy(dtype=np.float64)
    for detector, rows in table.groupby("detector", sort=False):
        q = rows["flow_veh_h"].to_numpy(dtype=np.float64)
        v = rows["speed_km_h"].to_numpy(dtype=np.float64)
        k = rows["density_veh_km_lane"].to_numpy(dtype=np.float64)
        t = rows["t_start_min"].to_numpy(dtype=np.float64)
        limits = (
            (q < 0, "negative flow"),
            (v < 0, "negative speed"),
            (k < 0, "negative density"),
            (k * v > MAX_FLOW_VEH_H_LANE, f"flow over {MAX_FLOW_VEH_H_LANE:g} veh/h/lane"),
            (v > MAX_SPEED_KM_H, f"speed over {MAX_SPEED_KM_H:g} km/h"),
            (k > MAX_DENSITY_VEH_KM_LANE, f"density over {MAX_DENSITY_VEH_KM_LANE:g} veh/km"),
            ((q == 0) & (v > 0), "flow 0 veh/h with a speed above 0"),
        )
        for mask, what in limits:
            if mask.any():
                i = int(np.flatnonzero(mask)[0])
                flags[str(detector)] = f"{what} at t={t[i]:g} min ({int(mask.sum())} interval(s))"
                break
        if str(detector) in flags:
            continue
        reason = _constant_reason(str(detector), wide, times, need, interval)
        if reason:
            flags[str(detector)] = reason
    return flags


def _constant_reason(
    detector: str, wide: dict[str, pd.DataFrame], times: FloatArray, need: int, interval: float
) -> str | None:
    """Why a station's speed or flow looks imputed, or None."""
    for name, label, unit in (("speed_km_h", "speed", "km/h"), ("flow_veh_h", "flow", "veh/h")):
        frame = wide[name]
        mine = frame[detector].to_numpy(dtype=np.float64)
        others = frame.drop(columns=detector).to_numpy(dtype=np.float64)
        for start, length in _constant_runs(mine):
            if length < need:
                continue
            window = others[start : start + length]
            varying = np.nanmax(window, axis=0) > np.nanmin(window, axis=0)
            if others.shape[1] == 0 or varying.mean() >= 0.5:  # noqa: PLR2004 - half of them
                return (
                    f"{label} constant at {mine[start]:g} {unit} for {length * interval:g}"
                    f" min from t={times[start]:g} min while other stations vary"
                )
    return None


def combine_days(tables: list[pd.DataFrame]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Several days of the same stations: (the first day, the spread over the days).

    The spread has per detector and interval the mean and the sample standard deviation
    (ddof 1; NaN for one day) of flow and speed over the days, and the number of days.
    """
    if not tables:
        raise _fail("combine_days", None, "tables", "no day given")
    keys = ["detector", "position_m", "t_start_min", "t_end_min"]
    reference = tables[0][keys].reset_index(drop=True)
    for day, frame in enumerate(tables[1:], start=2):
        other = frame[keys].reset_index(drop=True)
        if not other.equals(reference):
            mine = set(map(tuple, reference[["detector", "position_m"]].to_numpy()))
            theirs = set(map(tuple, other[["detector", "position_m"]].to_numpy()))
            what = "stations differ" if mine != theirs else "intervals differ"
            raise _fail(
                f"day {day}",
                None,
                "detector",
                f"{what} from day 1: {sorted(map(str, mine ^ theirs))[:3]}",
            )
    stack = pd.concat(tables, ignore_index=True)
    spread = (
        stack.groupby(keys, sort=False)
        .agg(
            flow_mean_veh_h=("flow_veh_h", "mean"),
            flow_std_veh_h=("flow_veh_h", "std"),
            speed_mean_km_h=("speed_km_h", "mean"),
            speed_std_km_h=("speed_km_h", "std"),
            days=("flow_veh_h", "size"),
        )
        .reset_index()
    )
    return tables[0].copy(), spread
