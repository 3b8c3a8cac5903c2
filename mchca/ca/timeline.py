"""The CA's road timeline: what each event does to the road, step by step, in pure numpy.

:func:`event_timeline` turns a topology's events into the sorted steps at which the road
changes and, from each, the closed cells of every lane, the cell speed limits and which
ramps are open. Nothing here runs a model or touches a file.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mchca import units
from mchca.ca.kernel import FAR
from mchca.topology.events import LaneClosure, RampClosure, cell_range, event_steps, ramp_index

if TYPE_CHECKING:
    from collections.abc import Sequence

    from mchca.ca.model import RoadLayout
    from mchca.topology.schema import Topology


@dataclass(frozen=True)
class RoadState:
    """The road from one change step on: what the CA kernel must use until the next one.

    ``step`` counts steps from the start of the first demand period.
    """

    step: int
    closed: np.ndarray
    """closed[l, x] = 1 where lane l is closed at cell x, shape (lanes, cells), int64."""
    vlimit: np.ndarray
    """Speed limit of each cell in force (cells/step), the layout's where no event acts."""
    on_ramp_open: np.ndarray
    """1 for each on-ramp that is open (layout order), 0 while it is closed."""
    off_ramp_open: np.ndarray
    """1 for each off-ramp that is open, 0 while it is closed."""
    active: tuple[int, ...]
    """Indices (in ``topology.events``) of the events in force."""

    def lane_ok(self, layout: RoadLayout) -> np.ndarray:
        """The layout's ``lane_ok`` with the closed cells taken out (no one stands there)."""
        ok: np.ndarray = layout.lane_ok() * (1 - self.closed)
        return ok

    def obstacle_next(self, layout: RoadLayout) -> np.ndarray:
        """The layout's ``obstacle_next`` with the first cell of every closed stretch added.

        out[l, x] is the first obstacle cell >= x on lane l (FAR if none), shape
        (lanes, cells + 2): a closure is a standing obstacle at its upstream end, like a
        lane end. A vehicle inside a closed stretch (there when it began) reads the entry
        at x + 1 and so sees no obstacle behind it: it drives on out.
        """
        out: np.ndarray = np.minimum(layout.obstacle_next(), closure_obstacles(self.closed))
        return out


def closure_obstacles(closed: np.ndarray) -> np.ndarray:
    """First cell >= x of a closed stretch on each lane (FAR if none), shape (lanes, cells + 2).

    A closed stretch begins where a closed cell follows an open one (or the entrance).
    """
    lanes, cells = closed.shape
    before = np.zeros_like(closed)
    before[:, 1:] = closed[:, :-1]
    starts = (closed == 1) & (before == 0)
    index = np.where(starts, np.arange(cells)[None, :], FAR)
    out = np.full((lanes, cells + 2), FAR, np.int64)
    out[:, :cells] = np.minimum.accumulate(index[:, ::-1], axis=1)[:, ::-1]
    return out


@dataclass(frozen=True)
class EventTimeline:
    """The road's states in order of their first step; ``states[0]`` starts at step 0."""

    states: tuple[RoadState, ...]

    @property
    def change_steps(self) -> tuple[int, ...]:
        """Steps (from the schedule start) at which the road changes; 0 first."""
        return tuple(s.step for s in self.states)

    def state_at(self, step: int) -> RoadState:
        """The state in force at ``step``."""
        index = int(np.searchsorted(self.change_steps, step, side="right")) - 1
        return self.states[max(index, 0)]

    def next_change(self, step: int) -> int | None:
        """The first change step after ``step``; None when the road no longer changes."""
        steps = self.change_steps
        index = int(np.searchsorted(steps, step, side="right"))
        return steps[index] if index < len(steps) else None


def event_timeline(topology: Topology, layout: RoadLayout) -> EventTimeline:
    """The road's states over the schedule, one from step 0 and one per change step.

    Each closure closes the cells of its range (:func:`cell_range`) on its lanes, each
    limit caps its cells at ``floor(limit / 27 km/h)`` cells/step (never above the
    layout's own limit), each ramp closure shuts its ramp. A state is built only at steps where
    some event starts or ends, and two events that change at one step give one state.
    """
    windows = [event_steps(e) for e in topology.events]
    steps = sorted({0} | {s for w in windows for s in w})
    states = [_state(topology, layout, step, windows) for step in steps]
    return EventTimeline(tuple(states))


def _state(
    topology: Topology, layout: RoadLayout, step: int, windows: Sequence[tuple[int, int]]
) -> RoadState:
    closed = np.zeros((layout.lanes, layout.cells), np.int64)
    vlimit = layout.vlimit.copy()
    on_open = np.ones(layout.on_ramps.shape[0], np.int64)
    off_open = np.ones(layout.off_ramps.shape[0], np.int64)
    active = tuple(i for i, (s, e) in enumerate(windows) if s <= step < e)
    for i in active:
        event = topology.events[i]
        if isinstance(event, RampClosure):
            side, index = ramp_index(topology, event, f"events[{i}]")
            (on_open if side == "on" else off_open)[index] = 0
            continue
        a, b = cell_range(event.from_m, event.to_m, layout.cells)
        if isinstance(event, LaneClosure):
            closed[list(event.lanes), a:b] = 1
        else:
            limit = units.km_h_to_cells_per_step(event.speed_limit_km_h)
            vlimit[a:b] = np.minimum(vlimit[a:b], limit)
    return RoadState(step, closed, vlimit, on_open, off_open, active)
