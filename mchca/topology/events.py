"""Transient events of a study: lane closures, temporary speed limits, ramp closures.

An event lives in the topology file's ``[[events]]`` list, keyed by ``kind``. Times are
minutes from the start of the first demand period (the warm-up never has events),
positions metres from the entrance, lanes numbered from the right (0 = rightmost).

Here are the events' schema and where and when each acts (:func:`event_steps`,
:func:`cell_range`, :func:`ramp_index`, the one owner for both models); their checks
against the rest of the topology are :mod:`mchca.topology.event_checks`, the CA's road
timeline :mod:`mchca.ca.timeline`, the SUMO twin's plan :mod:`sumo_net.net.events`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Literal

from pydantic import Discriminator, Field, Tag, model_validator

from mchca import units
from mchca.topology.fields import Frozen, Int, Length, Name, Number, Position, Speed, Text

if TYPE_CHECKING:
    from mchca.topology.schema import Topology


class _Timed(Frozen):
    """What every event has: an optional name and its time window (min)."""

    name: Name = ""
    start_min: Annotated[Number, Field(ge=0)]
    end_min: Annotated[Number, Field(gt=0)]

    @model_validator(mode="after")
    def _start_before_end(self) -> _Timed:
        if self.end_min <= self.start_min:
            msg = (
                f"end_min: must be later than start_min ({self.start_min:g}), got {self.end_min:g}"
            )
            raise ValueError(msg)
        return self

    def overlaps_in_time(self, other: _Timed) -> bool:
        """Whether the two windows share some time (touching ends do not)."""
        return self.start_min < other.end_min and other.start_min < self.end_min


class _Ranged(_Timed):
    """An event over a stretch of road [from_m, to_m)."""

    from_m: Position
    to_m: Length

    @model_validator(mode="after")
    def _from_before_to(self) -> _Ranged:
        if self.to_m <= self.from_m:
            msg = f"to_m: must be greater than from_m ({self.from_m:g}), got {self.to_m:g}"
            raise ValueError(msg)
        return self

    def overlaps_in_space(self, other: _Ranged) -> bool:
        """Whether the two stretches share some road (touching ends do not)."""
        return self.from_m < other.to_m and other.from_m < self.to_m


class LaneClosure(_Ranged):
    """Lanes closed over [from_m, to_m) from start_min to end_min (a crash, road works).

    Vehicles must leave a closed lane before ``from_m`` as before a lane end; vehicles
    already inside when it starts drive on out of it.
    """

    kind: Literal["lane_closure"]
    lanes: Annotated[tuple[Annotated[Int, Field(ge=0)], ...], Field(min_length=1)]

    @model_validator(mode="after")
    def _distinct_lanes(self) -> LaneClosure:
        if len(set(self.lanes)) != len(self.lanes):
            msg = f"lanes: a lane is listed twice ({list(self.lanes)})"
            raise ValueError(msg)
        return self


class SpeedLimit(_Ranged):
    """A temporary speed limit (km/h) on all lanes of [from_m, to_m).

    Where a section already has a lower posted limit, that one stays: a temporary limit
    never raises the speed allowed.
    """

    kind: Literal["speed_limit"]
    speed_limit_km_h: Speed


class RampClosure(_Timed):
    """A ramp closed from start_min to end_min: no vehicle enters or leaves by it.

    ``ramp`` is the ramp's id; ``ramp_type`` ("on" or "off") is needed only where an
    on-ramp and an off-ramp share the id.
    """

    kind: Literal["ramp_closure"]
    ramp: Text
    ramp_type: Literal["on", "off"] | None = None


EVENT_KINDS = ("lane_closure", "speed_limit", "ramp_closure")
"""The ``kind`` of each event type (the key that picks its schema)."""


def _tag(kind: str) -> str:
    """The union tag of a kind, named like pydantic's own union tags.

    Error locations skip it as they skip theirs: ``events[0].to_m``, not
    ``events[0].lane_closure.to_m``.
    """
    return f"tagged-union[{kind}]"


def _kind_of(value: object) -> str | None:
    """The union tag of a raw event (a mapping) or a validated one; None if no kind fits."""
    kind = value.get("kind") if isinstance(value, dict) else getattr(value, "kind", None)
    return _tag(kind) if kind in EVENT_KINDS else None


Event = Annotated[
    Annotated[LaneClosure, Tag(_tag("lane_closure"))]
    | Annotated[SpeedLimit, Tag(_tag("speed_limit"))]
    | Annotated[RampClosure, Tag(_tag("ramp_closure"))],
    Discriminator(
        _kind_of,
        custom_error_type="event_kind",
        custom_error_message=f"kind: must be one of {', '.join(EVENT_KINDS)}",
    ),
]
"""One entry of the topology's ``events`` list."""


# -- where and when an event acts: one owner for the CA and the SUMO twin ---------------


def event_steps(event: _Timed) -> tuple[int, int]:
    """[first step, end step) of an event, in steps from the schedule start.

    Both models act at these whole steps (1 s): the start and end rounded to the nearest.
    """
    return units.min_to_steps(event.start_min), units.min_to_steps(event.end_min)


def cell_range(from_m: float, to_m: float, cells: int) -> tuple[int, int]:
    """Cells [a, b) of the range [from_m, to_m): its ends rounded to the nearest cell edge.

    Ranges that touch in metres never share a cell; a range at least one cell long gets
    at least one cell. The loader refuses an event whose start rounds past the last cell.
    """
    half = 0.5 * units.CELL_M
    a = units.m_to_cell(from_m + half)
    b = max(a + 1, units.m_to_cell(to_m + half))
    return min(a, cells - 1), min(b, cells)


def ramp_index(topology: Topology, event: RampClosure, entry: str = "event") -> tuple[str, int]:
    """("on" or "off", index in that list) of the ramp a closure names; ValueError if none."""
    found = [
        (side, i)
        for side, ramps in (("on", topology.on_ramps), ("off", topology.off_ramps))
        for i, ramp in enumerate(ramps)
        if ramp.id == event.ramp and event.ramp_type in (None, side)
    ]
    if not found:
        which = f"{event.ramp_type}-ramp" if event.ramp_type else "ramp"
        msg = f"{entry}.ramp: no {which} {event.ramp!r} in this topology"
        raise ValueError(msg)
    if len(found) > 1:
        msg = (
            f"{entry}.ramp: both an on-ramp and an off-ramp are called {event.ramp!r}; "
            'set ramp_type = "on" or "off"'
        )
        raise ValueError(msg)
    return found[0]


def describe_event(event: LaneClosure | SpeedLimit | RampClosure) -> str:
    """One line for summaries and figure labels: what, where, when."""
    when = f"{event.start_min:g}-{event.end_min:g} min"
    name = f" [{event.name}]" if event.name else ""
    if isinstance(event, LaneClosure):
        lanes = ", ".join(str(lane) for lane in event.lanes)
        noun = "lane" if len(event.lanes) == 1 else "lanes"
        what = f"{noun} {lanes} closed {event.from_m:g}-{event.to_m:g} m"
    elif isinstance(event, SpeedLimit):
        what = f"limit {event.speed_limit_km_h:g} km/h {event.from_m:g}-{event.to_m:g} m"
    else:
        side = f"{event.ramp_type}-ramp" if event.ramp_type else "ramp"
        what = f"{side} {event.ramp!r} closed"
    return f"{event.kind}: {what}, {when}{name}"
