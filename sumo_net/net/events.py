"""The topology's events in the SUMO twin, applied through libsumo at the CA's seconds.

- A lane closure disallows every vehicle class on its lanes of the edges that make up its
  range (the network is split at every event boundary,
  :func:`sumo_net.net.network.event_split_points`, so the closure covers exactly
  [from_m, to_m)). Every vehicle then recomputes its preferred lanes
  (``vehicle.updateBestLanes``): upstream of the closure the closed lane now leads nowhere,
  so drivers merge before it as before a lane end; a vehicle already inside drives on out.
  At the end the lanes get their permissions back and the vehicles recompute again.
- A speed limit sets the lanes' maximum speed to the limit (never above the lane's own)
  and restores it at the end.
- An on-ramp closure removes each of the ramp's vehicles in the step it departs, on the
  feeder edge before it reaches the road (the CA draws no ramp vehicle while a ramp is
  closed; SUMO cannot pause a flow, and disallowing the feeder lane is fatal for a flow
  with a fixed departure lane); the run's counts leave them out.
- An off-ramp closure sends every vehicle bound for the ramp to the road end instead
  (``vehicle.changeTarget``), those on the road when it starts and those entering later.

Times: an event acts from SUMO second ``schedule_start_s`` + its first step to
``schedule_start_s`` + its end step (:func:`mchca.event_steps`: minutes rounded to whole
steps), the steps at which the CA's timeline changes. :class:`EventApplier` logs what it did; the
run's metadata carry the log.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

from mchca import LaneClosure, RampClosure, event_steps, ramp_index, units

if TYPE_CHECKING:
    from types import ModuleType

    from mchca import Topology
    from sumo_net.net.network import Layout


class RunCounts(Protocol):
    """The run's counters that ramp closures correct (see ``sumo_net.run.study._Counters``)."""

    inserted_on_ramps: int
    leaving_by_ramp: set[str]


_EPS_M = 1e-6
"""Tolerance (m) when matching edges to an event's range."""


@dataclass(frozen=True)
class LaneAction:
    """One change of lanes at one SUMO second: close/open lanes or set/restore limits."""

    second: int
    event: int
    what: str
    """"close", "open", "limit" or "restore"."""
    lanes: tuple[str, ...]
    speed_m_s: float | None = None


@dataclass(frozen=True)
class RampAction:
    """A ramp closing or opening at one SUMO second."""

    second: int
    event: int
    what: str
    """"close" or "open"."""
    side: str
    """"on" or "off"."""
    edge: str


@dataclass(frozen=True)
class EventPlan:
    """Everything the run does for the events, in SUMO seconds, in order."""

    lane_actions: tuple[LaneAction, ...] = ()
    ramp_actions: tuple[RampAction, ...] = ()

    @property
    def actions(self) -> tuple[LaneAction | RampAction, ...]:
        """Every action, lanes first."""
        return (*self.lane_actions, *self.ramp_actions)

    @property
    def seconds(self) -> tuple[int, ...]:
        """The SUMO seconds at which something happens, sorted."""
        return tuple(sorted({a.second for a in self.actions}))


def _edges_over(layout: Layout, from_m: float, to_m: float) -> list[int]:
    return [
        k
        for k, edge in enumerate(layout.edges)
        if edge.start_m >= from_m - _EPS_M and edge.end_m <= to_m + _EPS_M
    ]


def event_plan(topology: Topology, layout: Layout, schedule_start_s: int) -> EventPlan:
    """Turn the topology's events into lane and ramp actions at SUMO seconds."""
    lane_actions: list[LaneAction] = []
    ramp_actions: list[RampAction] = []
    for i, event in enumerate(topology.events):
        first, end = (schedule_start_s + s for s in event_steps(event))
        if end <= first:
            continue  # never in force in the CA either (the loader refuses it)
        if isinstance(event, RampClosure):
            side, index = ramp_index(topology, event, f"events[{i}]")
            ramps = layout.on_ramps if side == "on" else layout.off_ramps
            edge = next(r.id for r in ramps if r.index == index)
            ramp_actions.append(RampAction(first, i, "close", side, edge))
            ramp_actions.append(RampAction(end, i, "open", side, edge))
            continue
        edges = [layout.edges[k] for k in _edges_over(layout, event.from_m, event.to_m)]
        if isinstance(event, LaneClosure):
            lanes = tuple(
                f"{e.id}_{e.first_main_lane + lane}" for e in edges for lane in event.lanes
            )
            lane_actions.append(LaneAction(first, i, "close", lanes))
            lane_actions.append(LaneAction(end, i, "open", lanes))
        else:
            lanes = tuple(f"{e.id}_{k}" for e in edges for k in range(e.lanes))
            limit = units.km_h_to_m_s(event.speed_limit_km_h)
            lane_actions.append(LaneAction(first, i, "limit", lanes, limit))
            lane_actions.append(LaneAction(end, i, "restore", lanes))
    # At one second, openings and restorations go first, so back-to-back events chain.
    order = {"open": 0, "restore": 0, "close": 1, "limit": 1}
    lane_actions.sort(key=lambda a: (a.second, order[a.what]))
    ramp_actions.sort(key=lambda a: (a.second, order[a.what]))
    return EventPlan(tuple(lane_actions), tuple(ramp_actions))


@dataclass
class EventApplier:
    """Applies an :class:`EventPlan` to a running libsumo simulation, second by second."""

    plan: EventPlan
    exit_edge: str
    log: list[dict[str, Any]] = field(default_factory=list)
    removed_at_closed_on_ramps: int = 0
    rerouted_from_closed_off_ramps: int = 0
    _allowed: dict[str, tuple[str, ...]] = field(default_factory=dict)
    _speed: dict[str, float] = field(default_factory=dict)
    _closed_on: set[str] = field(default_factory=set)
    _closed_off: set[str] = field(default_factory=set)
    _now: int = 0

    def __post_init__(self) -> None:
        """Order the actions by second."""
        self._pending = sorted(self.plan.actions, key=lambda a: a.second)

    @property
    def active(self) -> bool:
        """Whether there is anything to do at all (no events: the hook costs nothing)."""
        return bool(self.plan.actions)

    def step(self, sim: ModuleType, second: int, counters: RunCounts) -> None:
        """Call after the simulation step that ends at ``second`` (SUMO time).

        Applies the actions due by then (they take effect from the next step; one due at
        the very first second acts after the first step), then keeps closed ramps closed:
        vehicles departing from a closed on-ramp are removed (and taken off
        ``counters.inserted_on_ramps``), vehicles entering towards a closed off-ramp are
        sent to the road end (and dropped from ``counters.leaving_by_ramp``, whose members
        count as off-ramp exits).
        """
        leaving_by_ramp = counters.leaving_by_ramp
        due = 0
        while due < len(self._pending) and self._pending[due].second <= second:
            due += 1
        actions, self._pending = self._pending[:due], self._pending[due:]
        self._now = second
        lanes_changed = False
        for action in actions:
            if isinstance(action, LaneAction):
                self._lane_action(sim, action)
                lanes_changed = True
            else:
                self._ramp_action(sim, action, leaving_by_ramp)
        if lanes_changed:
            for vehicle in sim.vehicle.getIDList():
                sim.vehicle.updateBestLanes(vehicle)
        if self._closed_on or self._closed_off:
            for vehicle in sim.simulation.getDepartedIDList():
                if sim.vehicle.getRoute(vehicle)[0] in self._closed_on:
                    sim.vehicle.remove(vehicle)
                    self.removed_at_closed_on_ramps += 1
                    counters.inserted_on_ramps -= 1
                elif self._closed_off:
                    self._reroute(sim, vehicle, leaving_by_ramp)

    def _lane_action(self, sim: ModuleType, action: LaneAction) -> None:
        for lane in action.lanes:
            if action.what == "close":
                self._allowed[lane] = tuple(sim.lane.getAllowed(lane))
                sim.lane.setDisallowed(lane, ["all"])
            elif action.what == "open":
                sim.lane.setAllowed(lane, list(self._allowed.pop(lane, ())))
            elif action.what == "limit":
                self._speed[lane] = sim.lane.getMaxSpeed(lane)
                sim.lane.setMaxSpeed(lane, min(self._speed[lane], action.speed_m_s or 0.0))
            else:
                sim.lane.setMaxSpeed(lane, self._speed.pop(lane))
        self.log.append(
            {
                "second": action.second,
                "applied_at": self._now,
                "event": action.event,
                "action": action.what,
                "lanes": list(action.lanes),
                "vehicles_on_them": sum(sim.lane.getLastStepVehicleNumber(x) for x in action.lanes),
            }
            | ({"speed_m_s": action.speed_m_s} if action.speed_m_s is not None else {})
        )

    def _ramp_action(self, sim: ModuleType, action: RampAction, leaving: set[str]) -> None:
        entry: dict[str, Any] = {
            "second": action.second,
            "applied_at": self._now,
            "event": action.event,
            "action": f"{action.what} {action.side}-ramp",
            "edge": action.edge,
        }
        if action.side == "on":
            if action.what == "close":
                self._closed_on.add(action.edge)
            else:
                self._closed_on.discard(action.edge)
        elif action.what == "close":
            self._closed_off.add(action.edge)
            before = self.rerouted_from_closed_off_ramps
            for vehicle in (*sim.vehicle.getIDList(), *sim.simulation.getPendingVehicles()):
                self._reroute(sim, vehicle, leaving)
            entry["rerouted_on_the_road"] = self.rerouted_from_closed_off_ramps - before
        else:
            self._closed_off.discard(action.edge)
        self.log.append(entry)

    def _reroute(self, sim: ModuleType, vehicle: str, leaving: set[str]) -> None:
        route = sim.vehicle.getRoute(vehicle)
        if not route or route[-1] not in self._closed_off:
            return
        if sim.vehicle.getRoadID(vehicle) == route[-1]:
            return  # already on the ramp: it has left the road
        try:
            sim.vehicle.changeTarget(vehicle, self.exit_edge)
        except sim.TraCIException:
            return  # past the diverge: it leaves as planned
        leaving.discard(vehicle)
        self.rerouted_from_closed_off_ramps += 1

    def summary(self) -> dict[str, Any]:
        """What was applied when, for the run's metadata."""
        return {
            "applied": self.log,
            "removed_at_closed_on_ramps": self.removed_at_closed_on_ramps,
            "rerouted_from_closed_off_ramps": self.rerouted_from_closed_off_ramps,
        }
