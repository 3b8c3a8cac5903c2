"""Transient events of a study: lane closures, temporary speed limits, ramp closures.

An event lives in the topology file's ``[[events]]`` list, keyed by ``kind``. Times are
minutes from the start of the first demand period (the warm-up never has events),
positions metres from the entrance, lanes numbered from the right (0 = rightmost).

Here are the events' schema and their checks against the rest of the topology; the CA's
road timeline is :mod:`mchca.ca.timeline`, the figures' boxes :mod:`mchca.figures.boxes`.
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING, Annotated, Literal

from pydantic import Discriminator, Field, Strict, Tag, model_validator

from mchca import units
from mchca.topology.fields import POSITION_TOLERANCE_M, Frozen, Int, Number

if TYPE_CHECKING:
    from mchca.topology.schema import Topology


class _Timed(Frozen):
    """What every event has: an optional name and its time window (min)."""

    name: Annotated[str, Strict()] = ""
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

    from_m: Annotated[Number, Field(ge=0)]
    to_m: Annotated[Number, Field(gt=0)]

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
    speed_limit_km_h: Annotated[Number, Field(gt=0)]


class RampClosure(_Timed):
    """A ramp closed from start_min to end_min: no vehicle enters or leaves by it.

    ``ramp`` is the ramp's id; ``ramp_type`` ("on" or "off") is needed only where an
    on-ramp and an off-ramp share the id.
    """

    kind: Literal["ramp_closure"]
    ramp: Annotated[str, Strict()]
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


# -- cross-checks against the rest of the topology -----------------------------------------


def check_events(topology: Topology) -> None:
    """Raise ``ValueError("events[i].field: fault")`` for the first event that cannot be run.

    Ranges inside the road and outside the toll plaza, times inside the schedule, closed
    lanes existing over the whole range and never closing the ramp lane of a ramp's
    stretch, at least one lane open everywhere at all times, ramps that exist, no two
    events of one kind overlapping (in time, space and lanes), and no name given twice
    (expectations name events).
    """
    duration = topology.demand.duration_min
    named: dict[str, int] = {}
    for i, event in enumerate(topology.events):
        entry = f"events[{i}]"
        if event.name and event.name in named:
            msg = f"{entry}.name: {event.name!r} is already the name of events[{named[event.name]}]"
            raise ValueError(msg)
        named.setdefault(event.name, i)
        if event.end_min > duration + 1e-9:
            msg = (
                f"{entry}.end_min: {event.end_min:g} min is after the end of the demand "
                f"schedule ({duration:g} min)"
            )
            raise ValueError(msg)
        if isinstance(event, RampClosure):
            ramp_index(topology, event, entry)
            continue
        _check_range(topology, event, entry)
        if isinstance(event, LaneClosure):
            _check_closed_lanes(topology, event, entry)
        elif units.km_h_to_cells_per_step(event.speed_limit_km_h) < 1:
            msg = (
                f"{entry}.speed_limit_km_h: {event.speed_limit_km_h:g} km/h is below one cell "
                f"per step ({units.KM_H_PER_CELL_PER_STEP:g} km/h)"
            )
            raise ValueError(msg)
    _check_overlaps(topology)
    _check_one_lane_open(topology)


def _check_range(topology: Topology, event: LaneClosure | SpeedLimit, entry: str) -> None:
    length = topology.road.length_m
    if event.to_m - event.from_m < units.CELL_M:
        msg = f"{entry}.to_m: the range is shorter than one cell ({units.CELL_M:g} m)"
        raise ValueError(msg)
    if event.to_m > length + POSITION_TOLERANCE_M:
        msg = f"{entry}.to_m: {event.to_m:g} m is past the road end ({length:g} m)"
        raise ValueError(msg)
    plaza = topology.toll_plaza
    if plaza is not None and event.to_m > plaza.start_m + POSITION_TOLERANCE_M:
        msg = (
            f"{entry}.to_m: the event reaches into the toll plaza (from {plaza.start_m:g} m); "
            "events must end before it"
        )
        raise ValueError(msg)


def _sections_over(topology: Topology, event: _Ranged) -> list[tuple[int, int]]:
    """(section index, lanes) of every section that shares road with the event."""
    return [
        (k, s.lanes)
        for k, s in enumerate(topology.sections)
        if s.start_m < event.to_m - POSITION_TOLERANCE_M
        and s.end_m > event.from_m + POSITION_TOLERANCE_M
    ]


def _check_closed_lanes(topology: Topology, event: LaneClosure, entry: str) -> None:
    for k, lanes in _sections_over(topology, event):
        missing = [lane for lane in event.lanes if lane >= lanes]
        if missing:
            msg = (
                f"{entry}.lanes: lane {missing[0]} does not exist in sections[{k}] "
                f"({lanes} lanes, 0 = rightmost)"
            )
            raise ValueError(msg)
    for kind, ramps in (("on_ramps", topology.on_ramps), ("off_ramps", topology.off_ramps)):
        for r, ramp in enumerate(ramps):
            end = ramp.position_m + ramp.length_m
            if (
                ramp.lane in event.lanes
                and event.from_m < end - POSITION_TOLERANCE_M
                and ramp.position_m < event.to_m - POSITION_TOLERANCE_M
            ):
                msg = (
                    f"{entry}.lanes: closing lane {ramp.lane} over {kind}[{r}] "
                    f"({ramp.id!r}, {ramp.position_m:g}-{end:g} m) cuts the ramp off; use a "
                    "ramp_closure or move the closure"
                )
                raise ValueError(msg)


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


def _check_overlaps(topology: Topology) -> None:
    events = list(enumerate(topology.events))
    for (i, a), (j, b) in itertools.combinations(events, 2):
        if a.kind != b.kind or not a.overlaps_in_time(b):
            continue
        clash = False
        if isinstance(a, LaneClosure) and isinstance(b, LaneClosure):
            clash = a.overlaps_in_space(b) and bool(set(a.lanes) & set(b.lanes))
        elif isinstance(a, SpeedLimit) and isinstance(b, SpeedLimit):
            clash = a.overlaps_in_space(b)
        elif isinstance(a, RampClosure) and isinstance(b, RampClosure):
            clash = ramp_index(topology, a, f"events[{i}]") == ramp_index(
                topology, b, f"events[{j}]"
            )
        if clash:
            msg = (
                f"events[{j}]: overlaps events[{i}] (both {a.kind}, at the same time on the "
                "same road); merge them into one event"
            )
            raise ValueError(msg)


def _check_one_lane_open(topology: Topology) -> None:
    closures = [(i, e) for i, e in enumerate(topology.events) if isinstance(e, LaneClosure)]
    if not closures:
        return
    cuts = sorted({e.from_m for _, e in closures} | {e.to_m for _, e in closures})
    times = sorted({e.start_min for _, e in closures} | {e.end_min for _, e in closures})
    for x0, x1 in itertools.pairwise(cuts):
        x = 0.5 * (x0 + x1)
        lanes = topology.lanes_at(x)
        for t0, t1 in itertools.pairwise(times):
            t = 0.5 * (t0 + t1)
            closing = [
                (i, e)
                for i, e in closures
                if e.from_m <= x < e.to_m and e.start_min <= t < e.end_min
            ]
            closed = {lane for _, e in closing for lane in e.lanes}
            if len(closed) >= lanes:
                last = max(i for i, _ in closing)
                others = " with the other closures" if len(closing) > 1 else ""
                msg = (
                    f"events[{last}].lanes: every one of the {lanes} lane(s) at {x0:g}-{x1:g} m "
                    f"is closed{others} at {t0:g}-{t1:g} min; at least one lane must stay open"
                )
                raise ValueError(msg)


def event_steps(event: _Timed) -> tuple[int, int]:
    """[first step, end step) of an event, in steps from the schedule start."""
    return units.min_to_steps(event.start_min), units.min_to_steps(event.end_min)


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
