"""SUMO detectors at every topology detector, and the CA's detector table from their files.

A topology detector at x covers all lanes of [x, x + length). In SUMO it is:

- lane-area (E2) detectors on every lane of every edge piece of [x, x + length), for the
  density and the mean speed;
- induction loops (E1) at x on every lane, for the flow.

The toll gate has its own: on every booth lane an E2 over the stretch from 2 x
:data:`QUEUE_M` to :data:`QUEUE_M` before the stop line (does the queue reach back that
far?) and a loop just after the gate (what passed?), both aggregated over a whole number
of gate cycles, so a saturated window lets exactly ``releases`` vehicles per booth lane
through. Upstream of the stop-line area, traffic below the gate's capacity runs near the
speed limit (it only brakes for a red light in the last ~35 m); a queue fed by more than
the capacity crawls there.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from mchca import DETECTOR_COLUMNS, units
from sumo_net.net.demand import VEHICLE_LENGTH_M
from sumo_net.net.network import EXIT_EDGE_ID, Layout

if TYPE_CHECKING:
    from pathlib import Path

    from mchca import Topology

E2_FILE = "detectors_e2.csv"
E1_FILE = "detectors_e1.csv"
GATE_E2_FILE = "gate_queue_e2.csv"
GATE_E1_FILE = "gate_passed_e1.csv"

QUEUE_M = 75.0
"""The gate's queue detector covers [stop line - 2 QUEUE_M, stop line - QUEUE_M) (m)."""

SATURATED_SPEED_FRACTION = 0.5
"""A booth lane is saturated in a window when the mean speed on its queue detector is
below this fraction of the lane's speed limit: the queue reaches back past it."""

GATE_LOOP_POS_M = 1.0
"""Position of the gate's loops on the exit edge, just after the stop line (m)."""

MIN_PIECE_M = 0.1
"""Edge pieces of a detector shorter than this are left out (m)."""

_M_S_PER_KM_H = units.km_h_to_m_s(1.0)


def _per_hour(vehicles: float, seconds: float) -> float:
    """Vehicles counted over ``seconds`` as veh/h (numbers or pandas columns)."""
    return units.veh_per_step_to_veh_h(vehicles / (seconds / units.STEP_S))


@dataclass(frozen=True)
class AreaPiece:
    """One E2 detector: one lane of one edge piece of a topology detector."""

    id: str
    lane: str
    pos_m: float
    length_m: float


@dataclass(frozen=True)
class DetectorPlan:
    """The SUMO detectors of one topology detector."""

    detector: str
    position_m: float
    length_m: float
    main_lanes_m: float
    """Main-lane metres of the stretch (sum over pieces of length x topology lanes)."""
    areas: tuple[AreaPiece, ...]
    loops: tuple[tuple[str, str, float], ...]
    """(loop id, lane id, position on the lane m) at x on every lane."""


@dataclass(frozen=True)
class GatePlan:
    """The toll gate's queue detectors and loops, aggregated every ``window_s`` seconds."""

    window_s: int
    lane_speed_m_s: float
    queues: tuple[AreaPiece, ...]
    loops: tuple[tuple[str, str, float], ...]


def detector_plans(topology: Topology, layout: Layout) -> list[DetectorPlan]:
    """Where each topology detector's E2 and E1 detectors go."""
    plans: list[DetectorPlan] = []
    for i, det in enumerate(topology.detectors):
        start = det.position_m
        length = topology.detector_length_m(det)
        end = start + length
        areas: list[AreaPiece] = []
        main_lanes_m = 0.0
        for k, edge in enumerate(layout.edges):
            lo, hi = max(start, edge.start_m), min(end, edge.end_m)
            if hi - lo < MIN_PIECE_M:
                continue
            main_lanes_m += (hi - lo) * edge.main_lanes
            areas.extend(
                AreaPiece(
                    f"d{i}_area_e{k}_l{lane}", f"{edge.id}_{lane}", lo - edge.start_m, hi - lo
                )
                for lane in range(edge.lanes)
            )
        edge = layout.edges[layout.edge_index_at(start)]
        pos = min(start - edge.start_m, edge.length_m - MIN_PIECE_M)
        loops = tuple(
            (f"d{i}_loop_l{lane}", f"{edge.id}_{lane}", pos) for lane in range(edge.lanes)
        )
        plans.append(DetectorPlan(det.id, start, length, main_lanes_m, tuple(areas), loops))
    return plans


def gate_plan(layout: Layout, detection_interval_s: float) -> GatePlan | None:
    """Place the gate's detectors, with a window of whole cycles near the detection interval."""
    if layout.toll is None:
        return None
    cycle = layout.toll.cycle_s
    window = cycle * max(1, round(detection_interval_s / cycle))
    last = layout.edges[-1]
    zone_end = max(last.length_m - QUEUE_M, 0.5 * last.length_m)
    zone_start = max(0.0, zone_end - QUEUE_M)
    queues = tuple(
        AreaPiece(f"gate_queue_l{k}", f"{last.id}_{k}", zone_start, zone_end - zone_start)
        for k in range(last.lanes)
    )
    loops = tuple(
        (f"gate_passed_l{k}", f"{EXIT_EDGE_ID}_{k}", GATE_LOOP_POS_M)
        for k in range(layout.exit_lanes)
    )
    return GatePlan(window, last.speed_m_s, queues, loops)


def _fmt(value: float) -> str:
    return f"{value:.6f}".rstrip("0").rstrip(".")


def _area(root: ET.Element, area: AreaPiece, period: str, file: str) -> None:
    """Append one lane-area (E2) detector (positions m, period s)."""
    attrs = {
        "id": area.id,
        "lane": area.lane,
        "pos": _fmt(area.pos_m),
        "length": _fmt(area.length_m),
        "period": period,
        "file": file,
    }
    ET.SubElement(root, "laneAreaDetector", attrs)


def _loop(root: ET.Element, loop: tuple[str, str, float], period: str, file: str) -> None:
    """Append one induction loop (E1) at (id, lane, position m)."""
    loop_id, lane, pos = loop
    attrs = {"id": loop_id, "lane": lane, "pos": _fmt(pos), "period": period, "file": file}
    ET.SubElement(root, "inductionLoop", attrs)


def write_additional(
    plans: list[DetectorPlan],
    gate: GatePlan | None,
    interval_s: float,
    path: Path,
    output_dir: str,
) -> Path:
    """Write the detectors' additional file; outputs go to ``output_dir`` (relative to it)."""
    root = ET.Element("additional")
    period = _fmt(interval_s)
    for plan in plans:
        for area in plan.areas:
            _area(root, area, period, f"{output_dir}/{E2_FILE}")
        for loop in plan.loops:
            _loop(root, loop, period, f"{output_dir}/{E1_FILE}")
    if gate is not None:
        for area in gate.queues:
            _area(root, area, str(gate.window_s), f"{output_dir}/{GATE_E2_FILE}")
        for loop in gate.loops:
            _loop(root, loop, str(gate.window_s), f"{output_dir}/{GATE_E1_FILE}")
    ET.indent(root)
    ET.ElementTree(root).write(path, encoding="UTF-8", xml_declaration=True)
    return path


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


def lane_count_per_bin(layout: Layout, bin_m: float) -> np.ndarray:
    """Mean topology (main) lanes over each ``bin_m`` bin of the road."""
    bins = math.ceil(layout.road_length_m / bin_m - 1e-9)
    lanes = np.zeros(bins)
    for edge in layout.edges:
        first = int(edge.start_m // bin_m)
        last = min(bins - 1, int((edge.end_m - 1e-9) // bin_m))
        for b in range(first, last + 1):
            lo = max(edge.start_m, b * bin_m)
            hi = min(edge.end_m, (b + 1) * bin_m, layout.road_length_m)
            lanes[b] += edge.main_lanes * max(0.0, hi - lo)
    widths = np.minimum(bin_m, layout.road_length_m - np.arange(bins) * bin_m)
    return np.asarray(lanes / widths)
