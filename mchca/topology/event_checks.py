"""The events' checks against the rest of the topology: what neither model could run.

Each raises ``ValueError("events[i].field: fault")``; the loader names the file. Events are
checked as the models run them: at whole steps (:func:`~mchca.topology.events.event_steps`),
over the CA's whole cells (:func:`~mchca.topology.events.cell_range`) and over the metres
the SUMO twin's edges cover. Checking n events takes O(n log n) time plus one pass over
the pieces of road each closure covers.
"""

from __future__ import annotations

import bisect
from collections import defaultdict
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mchca import units
from mchca.topology.checks import check_on_the_road
from mchca.topology.events import (
    LaneClosure,
    RampClosure,
    SpeedLimit,
    cell_range,
    event_steps,
    ramp_index,
)
from mchca.topology.fields import MAX_LANES, POSITION_TOLERANCE_M

if TYPE_CHECKING:
    from collections.abc import Sequence

    from mchca.topology.events import Event
    from mchca.topology.schema import Topology

_Closures = list[tuple[int, LaneClosure]]
"""(index in ``topology.events``, closure) of every lane closure."""


def check_events(topology: Topology) -> None:
    """Raise ``ValueError("events[i].field: fault")`` for the first event that cannot be run.

    Names given once, times inside the schedule and at least one step long, ranges on
    the road, at least one cell long, starting in a whole cell and ending before the toll
    plaza, closed lanes existing in every cell and metre of the range and never cutting a
    ramp off, speed limits of at least one cell per step, ramps that exist, no two events
    of one kind acting on the same lane, stretch or ramp at the same step, and at least one
    lane open in every cell at every step.
    """
    named: dict[str, int] = {}
    for i, event in enumerate(topology.events):
        entry = f"events[{i}]"
        if event.name in named:
            msg = f"{entry}.name: {event.name!r} is already the name of events[{named[event.name]}]"
            raise ValueError(msg)
        if event.name:
            named[event.name] = i
        _check_times(topology, event, entry)
        if isinstance(event, RampClosure):
            ramp_index(topology, event, entry)
            continue
        _check_range(topology, event, entry)
        if isinstance(event, LaneClosure):
            _check_ramp_lanes(topology, event, entry)
        elif units.km_h_to_cells_per_step(event.speed_limit_km_h) < 1:
            msg = (
                f"{entry}.speed_limit_km_h: {event.speed_limit_km_h:g} km/h is below one cell "
                f"per step ({units.KM_H_PER_CELL_PER_STEP:g} km/h)"
            )
            raise ValueError(msg)
    closures = [(i, e) for i, e in enumerate(topology.events) if isinstance(e, LaneClosure)]
    grids = (_metre_grid(topology, closures), _cell_grid(topology, closures)) if closures else ()
    for grid in grids:
        _check_lanes_exist(grid, closures)
    _check_overlaps(topology)
    for grid in grids:
        _check_one_lane_open(grid, closures)


def _check_times(topology: Topology, event: Event, entry: str) -> None:
    duration = topology.demand.duration_min
    if event.end_min > duration + 1e-9:
        msg = (
            f"{entry}.end_min: {event.end_min:g} min is after the end of the demand "
            f"schedule ({duration:g} min)"
        )
        raise ValueError(msg)
    first, end = event_steps(event)
    if end <= first:
        msg = (
            f"{entry}.end_min: the event ({event.start_min:g}-{event.end_min:g} min) is "
            f"shorter than one step ({units.STEP_S:g} s): both models act at whole steps, "
            f"and it would start and end at step {first}"
        )
        raise ValueError(msg)


def _check_range(topology: Topology, event: LaneClosure | SpeedLimit, entry: str) -> None:
    length = topology.road.length_m
    check_on_the_road(topology, f"{entry}.from_m", event.from_m, rounded=True)
    if event.to_m > length + POSITION_TOLERANCE_M:
        msg = f"{entry}.to_m: {event.to_m:g} m is past the road end ({length:g} m)"
        raise ValueError(msg)
    if event.to_m - event.from_m < units.CELL_M:
        msg = f"{entry}.to_m: the range is shorter than one cell ({units.CELL_M:g} m)"
        raise ValueError(msg)
    plaza = topology.toll_plaza
    if plaza is not None and event.to_m > plaza.start_m + POSITION_TOLERANCE_M:
        msg = (
            f"{entry}.to_m: the event reaches into the toll plaza (from {plaza.start_m:g} m); "
            "events must end before it"
        )
        raise ValueError(msg)


def _check_ramp_lanes(topology: Topology, event: LaneClosure, entry: str) -> None:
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


# -- the road cut into pieces, as one model sees it ------------------------------------------


@dataclass(frozen=True)
class _Grid:
    """The road cut at every section start and closure end, as one model runs it.

    Piece k is [edges[k], edges[k + 1]) m, with ``lanes[k]`` lanes (more than any lane
    count on a piece below the position tolerance, which no check counts), of
    ``sections[section[k]]``; closure n covers pieces ``spans[n]`` = [k0, k1).
    """

    edges: np.ndarray
    lanes: np.ndarray
    section: np.ndarray
    spans: tuple[tuple[int, int], ...]
    note: str
    """How this model places a closure ('' for the file's metres); {0} and {1} its ends."""


def _grid(
    starts: Sequence[float],
    end_m: float,
    topology: Topology,
    bounds: Sequence[tuple[float, float]],
    note: str,
) -> _Grid:
    """The grid of sections starting at ``starts`` (m) up to ``end_m``, closures at ``bounds``."""
    section_starts = np.asarray(starts, float)
    cuts = [*starts, end_m, *(x for pair in bounds for x in pair)]
    edges = np.unique(np.asarray(cuts, float))
    section = np.searchsorted(section_starts, edges[:-1], side="right") - 1
    lanes = np.array([s.lanes for s in topology.sections], np.int64)[section]
    lanes[np.diff(edges) <= POSITION_TOLERANCE_M] = MAX_LANES + 1
    spans = tuple(
        (int(np.searchsorted(edges, a)), int(np.searchsorted(edges, b))) for a, b in bounds
    )
    return _Grid(edges, lanes, section, spans, note)


def _metre_grid(topology: Topology, closures: _Closures) -> _Grid:
    """The road as the file gives it (and the SUMO twin's edges cover it)."""
    bounds = [(e.from_m, e.to_m) for _, e in closures]
    starts = [s.start_m for s in topology.sections]
    return _grid(starts, topology.road.length_m, topology, bounds, "")


def _cell_grid(topology: Topology, closures: _Closures) -> _Grid:
    """The road as the CA runs it: whole cells, sections from the cell of their start."""
    cells = topology.cells
    bounds = []
    for _, event in closures:
        a, b = cell_range(event.from_m, event.to_m, cells)
        bounds.append((units.cell_to_m(a), units.cell_to_m(b)))
    starts = [units.cell_to_m(units.m_to_cell(s.start_m)) for s in topology.sections]
    note = " (the CA closes the whole cells of {0:g}-{1:g} m)"
    return _grid(starts, units.cell_to_m(cells), topology, bounds, note)


def _check_lanes_exist(grid: _Grid, closures: _Closures) -> None:
    for n, (i, event) in enumerate(closures):
        k0, k1 = grid.spans[n]
        short = np.nonzero(grid.lanes[k0:k1] <= max(event.lanes))[0]
        if short.size:
            k = k0 + int(short[0])
            lanes = int(grid.lanes[k])
            missing = next(lane for lane in event.lanes if lane >= lanes)
            note = grid.note.format(grid.edges[k0], grid.edges[k1])
            msg = (
                f"events[{i}].lanes: lane {missing} does not exist in "
                f"sections[{grid.section[k]}] ({lanes} lanes, 0 = rightmost){note}"
            )
            raise ValueError(msg)


def _moments(windows: Sequence[tuple[int, int]]) -> list[tuple[int, int, int]]:
    """(step, 0 for an end or 1 for a start, item) of every window, in order: ends first."""
    return sorted(
        [(s, 1, n) for n, (s, _) in enumerate(windows)]
        + [(e, 0, n) for n, (_, e) in enumerate(windows)]
    )


def _check_one_lane_open(grid: _Grid, closures: _Closures) -> None:
    """Sweep the closures in time, counting the lanes closed on every piece of road.

    Overlapping closures share no lane (:func:`_check_overlaps`), so the count is the
    number of lanes closed; a piece is shut when it reaches the piece's lanes.
    """
    windows = [event_steps(e) for _, e in closures]
    closed = np.zeros(grid.lanes.size, np.int64)
    active: set[int] = set()
    for _step, starts, n in _moments(windows):
        k0, k1 = grid.spans[n]
        change = len(closures[n][1].lanes)
        if not starts:
            closed[k0:k1] -= change
            active.discard(n)
            continue
        closed[k0:k1] += change
        active.add(n)
        shut = np.nonzero(closed[k0:k1] >= grid.lanes[k0:k1])[0]
        if shut.size:
            k = k0 + int(shut[0])
            covering = [
                (closures[m][0], windows[m])
                for m in sorted(active)
                if grid.spans[m][0] <= k < grid.spans[m][1]
            ]
            _refuse_shut(grid, covering, k, closed, grid.spans[n])


def _refuse_shut(
    grid: _Grid,
    covering: Sequence[tuple[int, tuple[int, int]]],
    k: int,
    closed: np.ndarray,
    span: tuple[int, int],
) -> None:
    """Refuse piece ``k`` shut by the ``covering`` (event index, steps) closures, last last."""
    last = k
    while last + 1 < grid.lanes.size and closed[last + 1] >= grid.lanes[last + 1]:
        last += 1
    first_step = max(s for _, (s, _e) in covering)
    end_step = min(e for _, (_s, e) in covering)
    others = ", ".join(f"events[{i}]" for i, _ in covering[:-1])
    together = f" together with {others}" if others else ""
    msg = (
        f"events[{covering[-1][0]}].lanes: every one of the {grid.lanes[k]} lane(s) at "
        f"{grid.edges[k]:g}-{grid.edges[last + 1]:g} m is closed{together} from "
        f"{units.steps_to_min(first_step):g} to {units.steps_to_min(end_step):g} min"
        f"{grid.note.format(grid.edges[span[0]], grid.edges[span[1]])}; at least one lane "
        "must stay open"
    )
    raise ValueError(msg)


def _check_overlaps(topology: Topology) -> None:
    """Refuse two events of one kind on one lane, stretch or ramp at the same step.

    A sweep in time keeps, for each lane (each kind of limit, each ramp), the stretches
    in force sorted by start: they never overlap, so a new one need only be compared with
    its two neighbours.
    """
    items: list[tuple[tuple[object, ...], float, float, int]] = []
    windows: list[tuple[int, int]] = []
    for i, event in enumerate(topology.events):
        if isinstance(event, LaneClosure):
            keys: list[tuple[object, ...]] = [("lane", lane) for lane in event.lanes]
        elif isinstance(event, SpeedLimit):
            keys = [("limit",)]
        else:
            keys = [("ramp", *ramp_index(topology, event, f"events[{i}]"))]
        x0, x1 = (0.0, 1.0) if isinstance(event, RampClosure) else (event.from_m, event.to_m)
        for key in keys:
            items.append((key, x0, x1, i))
            windows.append(event_steps(event))
    in_force: dict[tuple[object, ...], list[tuple[float, float, int]]] = defaultdict(list)
    for _step, starts, n in _moments(windows):
        key, x0, x1, i = items[n]
        row = in_force[key]
        at = bisect.bisect_left(row, (x0, x1, i))
        if not starts:
            del row[at]
            continue
        for a, b, j in row[max(at - 1, 0) : at + 1]:
            if a < x1 and x0 < b:
                _refuse_overlap(topology, min(i, j), max(i, j), key)
        row.insert(at, (x0, x1, i))


def _refuse_overlap(topology: Topology, i: int, j: int, key: tuple[object, ...]) -> None:
    what = {"lane": f"both close lane {key[-1]} of", "limit": "both limit"}.get(str(key[0]))
    where = f"{what} the same stretch" if what else "both close the same ramp"
    msg = (
        f"events[{j}]: overlaps events[{i}] (both {topology.events[j].kind}: {where} at the "
        "same time); merge them into one event"
    )
    raise ValueError(msg)
