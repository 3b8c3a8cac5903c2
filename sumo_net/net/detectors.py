"""SUMO detectors at every topology detector and at the toll gate, in an additional file.

A topology detector at x covers all lanes of [x, x + length). In SUMO it is:

- lane-area (E2) detectors on every lane of every edge piece of [x, x + length), for the
  density and the mean speed;
- induction loops (E1) at x on every lane, for the flow.

The toll gate has its own: on every booth lane an E2 over the stretch from 2 x
:data:`QUEUE_M` to :data:`QUEUE_M` before the stop line (does the queue reach back that
far?) and a loop just after the gate (what passed?), both aggregated over a whole number
of gate cycles, so a saturated window lets exactly ``releases`` vehicles per booth lane
through. :mod:`sumo_net.output.detectors` reads what they write.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import TYPE_CHECKING

from sumo_net.net.network import EXIT_EDGE_ID
from sumo_net.net.xml import write_xml, xml_number

if TYPE_CHECKING:
    from pathlib import Path

    from mchca import Topology
    from sumo_net.net.network import Layout

E2_FILE = "detectors_e2.csv"
E1_FILE = "detectors_e1.csv"
GATE_E2_FILE = "gate_queue_e2.csv"
GATE_E1_FILE = "gate_passed_e1.csv"

QUEUE_M = 75.0
"""The gate's queue detector covers [stop line - 2 QUEUE_M, stop line - QUEUE_M) (m)."""

GATE_LOOP_POS_M = 1.0
"""Position of the gate's loops on the exit edge, just after the stop line (m)."""

MIN_PIECE_M = 0.1
"""Edge pieces of a detector shorter than this are left out (m)."""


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


def _area(root: ET.Element, area: AreaPiece, period: str, file: str) -> None:
    """Append one lane-area (E2) detector (positions m, period s)."""
    attrs = {
        "id": area.id,
        "lane": area.lane,
        "pos": xml_number(area.pos_m),
        "length": xml_number(area.length_m),
        "period": period,
        "file": file,
    }
    ET.SubElement(root, "laneAreaDetector", attrs)


def _loop(root: ET.Element, loop: tuple[str, str, float], period: str, file: str) -> None:
    """Append one induction loop (E1) at (id, lane, position m)."""
    loop_id, lane, pos = loop
    attrs = {"id": loop_id, "lane": lane, "pos": xml_number(pos), "period": period, "file": file}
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
    period = xml_number(interval_s)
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
    return write_xml(root, path)
