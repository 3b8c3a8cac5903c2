"""The events of a topology as boxes in space and time, for the figures."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from mchca.topology.events import LaneClosure, RampClosure, ramp_index

if TYPE_CHECKING:
    from mchca.topology.schema import Topology


@dataclass(frozen=True)
class EventBox:
    """An event as a box in space (m) and time (min), for figures."""

    from_m: float
    to_m: float
    start_min: float
    end_min: float
    kind: str
    label: str


def event_boxes(topology: Topology | None) -> tuple[EventBox, ...]:
    """One box per event of ``topology`` (none without one); a ramp's covers its stretch."""
    if topology is None:
        return ()
    boxes = []
    for event in topology.events:
        if isinstance(event, RampClosure):
            side, index = ramp_index(topology, event)
            ramp = (topology.on_ramps if side == "on" else topology.off_ramps)[index]
            span = ramp.position_m, ramp.position_m + ramp.length_m
            label = f"{side}-ramp {ramp.id} closed"
        elif isinstance(event, LaneClosure):
            span = event.from_m, event.to_m
            label = "lane " + ", ".join(str(lane) for lane in event.lanes) + " closed"
        else:
            span = event.from_m, event.to_m
            label = f"{event.speed_limit_km_h:g} km/h"
        if event.name:
            label = f"{event.name}: {label}"
        boxes.append(EventBox(*span, event.start_min, event.end_min, event.kind, label))
    return tuple(boxes)
