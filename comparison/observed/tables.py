"""Detector tables of real stations: aggregated, faulty stations flagged, days combined."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pandas as pd

from comparison.observed.layouts import (
    CONSTANT_RUN_MIN,
    MAX_DENSITY_VEH_KM_LANE,
    MAX_FLOW_VEH_H_LANE,
    MAX_SPEED_KM_H,
    SCHEMA,
    data_fault,
)

FloatArray = npt.NDArray[np.float64]


def table_interval(table: pd.DataFrame) -> float:
    """The one interval (min) of a detector table."""
    widths = (table["t_end_min"] - table["t_start_min"]).to_numpy(dtype=np.float64)
    if widths.size == 0:
        raise data_fault("table", None, "t_start_min", "the detector table is empty")
    if not np.allclose(widths, widths[0]):
        i = int(np.flatnonzero(~np.isclose(widths, widths[0]))[0])
        raise data_fault(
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
    base = table_interval(table)
    ratio = interval_min / base
    if ratio < 1 or not math.isclose(ratio, round(ratio), abs_tol=1e-9):
        raise data_fault(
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
    interval = table_interval(table)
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
        raise data_fault("combine_days", None, "tables", "no day given")
    keys = ["detector", "position_m", "t_start_min", "t_end_min"]
    reference = tables[0][keys].reset_index(drop=True)
    for day, frame in enumerate(tables[1:], start=2):
        other = frame[keys].reset_index(drop=True)
        if not other.equals(reference):
            mine = set(map(tuple, reference[["detector", "position_m"]].to_numpy()))
            theirs = set(map(tuple, other[["detector", "position_m"]].to_numpy()))
            what = "stations differ" if mine != theirs else "intervals differ"
            raise data_fault(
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
