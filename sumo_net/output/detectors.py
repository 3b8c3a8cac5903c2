"""SUMO's detector outputs read back: the CA's detector table and the toll gate's outflow.

The detectors are those of :mod:`sumo_net.net.detectors`. At the gate, traffic below its
capacity runs near the speed limit upstream of the stop-line area (it only brakes for a
red light in the last ~35 m); a queue fed by more than the capacity crawls there, which is
how a window is told saturated.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from mchca import DETECTOR_COLUMNS, units
from sumo_net.net.demand import VEHICLE_LENGTH_M
from sumo_net.net.detectors import E1_FILE, E2_FILE, GATE_E1_FILE, GATE_E2_FILE

if TYPE_CHECKING:
    from pathlib import Path

    from sumo_net.net.detectors import DetectorPlan, GatePlan

SATURATED_SPEED_FRACTION = 0.5
"""A booth lane is saturated in a window when the mean speed on its queue detector is
below this fraction of the lane's speed limit: the queue reaches back past it."""

_M_S_PER_KM_H = units.km_h_to_m_s(1.0)


def _per_hour(vehicles: float, seconds: float) -> float:
    """Vehicles counted over ``seconds`` as veh/h (numbers or pandas columns)."""
    return units.veh_per_step_to_veh_h(vehicles / (seconds / units.STEP_S))


def read_sumo_csv(path: Path) -> pd.DataFrame:
    """Read one of SUMO's ';'-separated outputs, dropping the ``interval_`` prefixes."""
    if not path.exists() or path.stat().st_size == 0:
        return pd.DataFrame()
    table = pd.read_csv(path, sep=";")
    table.columns = [c.split("_", 1)[1] if "_" in c else c for c in table.columns]
    return table


def detector_table(
    plans: list[DetectorPlan], output_dir: Path, *, schedule_start_s: float
) -> pd.DataFrame:
    """Build the CA's detector table (``DETECTOR_COLUMNS``) from SUMO's output files.

    Density: vehicles in the stretch, as the time average of the length they occupy on
    the E2 detectors divided by the vehicle length (a vehicle half on the stretch counts
    half), per km of main lane. Flow: loop counts, all lanes, veh/h. Speed: the E2s' mean
    speed weighted by each one's vehicle-seconds, km/h, NaN when no vehicle was there.
    Intervals before ``schedule_start_s`` (the warm-up) are left out.
    """
    areas = read_sumo_csv(output_dir / E2_FILE)
    loops = read_sumo_csv(output_dir / E1_FILE)
    area_owner = {a.id: p.detector for p in plans for a in p.areas}
    area_len = {a.id: a.length_m for p in plans for a in p.areas}
    loop_owner = {lid: p.detector for p in plans for lid, _lane, _pos in p.loops}
    if areas.empty or loops.empty:
        return pd.DataFrame(columns=list(DETECTOR_COLUMNS))
    areas = areas[areas["begin"] >= schedule_start_s - 1e-6].copy()
    loops = loops[loops["begin"] >= schedule_start_s - 1e-6].copy()
    areas["detector"] = areas["id"].map(area_owner)
    areas["vehicles"] = (
        areas["meanOccupancy"] / 100.0 * areas["id"].map(area_len) / (VEHICLE_LENGTH_M)
    )
    areas["speed_seconds"] = np.where(
        areas["sampledSeconds"] > 0, areas["meanSpeed"] * areas["sampledSeconds"], 0.0
    )
    loops["detector"] = loops["id"].map(loop_owner)
    by_area = areas.groupby(["detector", "begin", "end"], sort=False)[
        ["vehicles", "speed_seconds", "sampledSeconds"]
    ].sum()
    by_loop = loops.groupby(["detector", "begin", "end"], sort=False)[["nVehContrib"]].sum()
    table = by_area.join(by_loop, how="outer").reset_index()
    lane_m = {p.detector: p.main_lanes_m for p in plans}
    position = {p.detector: p.position_m for p in plans}
    duration = table["end"] - table["begin"]
    out = pd.DataFrame(
        {
            "detector": table["detector"],
            "position_m": table["detector"].map(position),
            "t_start_min": units.steps_to_min((table["begin"] - schedule_start_s).round()),
            "t_end_min": units.steps_to_min((table["end"] - schedule_start_s).round()),
            "density_veh_km_lane": table["vehicles"] / (table["detector"].map(lane_m) / 1000.0),
            "flow_veh_h": _per_hour(table["nVehContrib"].fillna(0), duration),
            "speed_km_h": np.where(
                table["sampledSeconds"] > 0,
                table["speed_seconds"]
                / table["sampledSeconds"].where(table["sampledSeconds"] > 0)
                / _M_S_PER_KM_H,
                np.nan,
            ),
        }
    )
    order = {p.detector: i for i, p in enumerate(plans)}
    out = out.assign(_o=out["detector"].map(order)).sort_values(["_o", "t_start_min"])
    return out.drop(columns="_o").reset_index(drop=True)


@dataclass(frozen=True)
class GateMeasurement:
    """What the gate let through, in windows of whole gate cycles.

    ``saturated_*``: the windows in which every booth lane was saturated (the toll's
    saturated outflow); ``booth_*``: summed over booth lanes, each in its own saturated
    windows (the gate mechanism per booth, even when some booths are never reached).
    """

    window_s: int
    booths: int
    saturated_windows: int
    saturated_passed: int
    booth_saturated_windows: int
    booth_saturated_passed: int
    passed_total: int
    max_window_passed: int

    @property
    def saturated_outflow_veh_h(self) -> float | None:
        """Outflow with every booth saturated (veh/h), None if that never happened."""
        if self.saturated_windows == 0:
            return None
        return _per_hour(self.saturated_passed, self.saturated_windows * self.window_s)

    @property
    def booth_saturated_outflow_veh_h(self) -> float | None:
        """Mean outflow of a saturated booth lane times the booths (veh/h), or None."""
        if self.booth_saturated_windows == 0:
            return None
        per_booth = _per_hour(
            self.booth_saturated_passed, self.booth_saturated_windows * self.window_s
        )
        return per_booth * self.booths


def gate_measurement(gate: GatePlan, output_dir: Path) -> GateMeasurement:
    """Measure the gate's saturated outflow from its own detectors' outputs."""
    queues = read_sumo_csv(output_dir / GATE_E2_FILE)
    passed = read_sumo_csv(output_dir / GATE_E1_FILE)
    booths = len(gate.queues)
    if queues.empty or passed.empty:
        return GateMeasurement(gate.window_s, booths, 0, 0, 0, 0, 0, 0)
    queues = queues[queues["end"] - queues["begin"] >= gate.window_s - 1e-6].copy()
    queues["lane"] = queues["id"].str.rsplit("_l", n=1).str[1].astype(int)
    queues["saturated"] = (queues["sampledSeconds"] > 0) & (
        queues["meanSpeed"] < SATURATED_SPEED_FRACTION * gate.lane_speed_m_s
    )
    passed = passed.assign(lane=passed["id"].str.rsplit("_l", n=1).str[1].astype(int))
    merged = queues.merge(passed[["begin", "lane", "nVehContrib"]], on=["begin", "lane"])
    all_saturated = merged.groupby("begin")["saturated"].agg(lambda s: bool(s.all()))
    all_saturated = all_saturated[merged.groupby("begin")["lane"].nunique() == booths]
    per_window = passed.groupby("begin")["nVehContrib"].sum()
    full_windows = [b for b, ok in all_saturated.items() if ok]
    booth_rows = merged[merged["saturated"]]
    return GateMeasurement(
        window_s=gate.window_s,
        booths=booths,
        saturated_windows=len(full_windows),
        saturated_passed=int(sum(per_window.get(b, 0) for b in full_windows)),
        booth_saturated_windows=len(booth_rows),
        booth_saturated_passed=int(booth_rows["nVehContrib"].sum()),
        passed_total=int(per_window.sum()),
        max_window_passed=int(per_window.max()),
    )
