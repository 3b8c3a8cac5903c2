"""The CA's road timeline and the SUMO twin's event plan run the same events: the same
steps, the same lanes, the same ramps, over the same stretch (the CA to the nearest cell
edge, SUMO to the metre). No SUMO run: both plans are compared as built."""

from __future__ import annotations

import itertools
from typing import Any

import pytest
from roads import closure_road

from mchca import RoadLayout, event_timeline
from mchca.units import CELL_M, km_h_to_cells_per_step, km_h_to_m_s, min_to_steps
from sumo_net import road_layout
from sumo_net.net.events import event_plan

SCHEDULE_START_S = 300
EVENTS: list[dict[str, Any]] = [
    {"kind": "lane_closure", "lanes": [1], "from_m": 3001.3, "to_m": 3197.2}
    | {"start_min": 5.004, "end_min": 14.9917},
    {"kind": "speed_limit", "from_m": 1003.3, "to_m": 1800.1, "speed_limit_km_h": 61.0}
    | {"start_min": 2.0, "end_min": 7.5},
    {"kind": "ramp_closure", "ramp": "in", "start_min": 1.0, "end_min": 3.00833},
    {"kind": "ramp_closure", "ramp": "out", "start_min": 20.0, "end_min": 25.0},
]


@pytest.fixture(scope="module")
def plans() -> tuple[Any, Any, Any, Any]:
    topology = closure_road(EVENTS)
    ca_layout = RoadLayout.from_topology(topology)
    sumo_layout = road_layout(topology)
    return (
        topology,
        event_timeline(topology, ca_layout),
        sumo_layout,
        event_plan(topology, sumo_layout, SCHEDULE_START_S),
    )


def _ca_window(timeline: Any, index: int) -> tuple[int, int]:
    """[first, end) step of the CA states in which event ``index`` is in force."""
    steps = [s.step for s in timeline.states if index in s.active]
    after = [s.step for s in timeline.states if s.step > steps[-1] and index not in s.active]
    return steps[0], after[0]


@pytest.mark.parametrize("index", range(len(EVENTS)))
def test_both_models_switch_each_event_at_the_same_steps(plans, index) -> None:
    topology, timeline, _layout, plan = plans
    sumo = sorted(a.second - SCHEDULE_START_S for a in plan.actions if a.event == index)
    assert tuple(sumo) == _ca_window(timeline, index)
    event = topology.events[index]
    assert tuple(sumo) == (min_to_steps(event.start_min), min_to_steps(event.end_min))


@pytest.mark.parametrize("index", [0, 1])
def test_both_models_act_over_the_same_stretch_and_lanes(plans, index) -> None:
    topology, timeline, layout, plan = plans
    event = topology.events[index]
    action = next(a for a in plan.lane_actions if a.event == index)
    by_id = {e.id: e for e in layout.edges}
    edges = sorted(
        {lane.rsplit("_", 1)[0] for lane in action.lanes}, key=lambda i: by_id[i].start_m
    )
    spans = [(by_id[i].start_m, by_id[i].end_m) for i in edges]
    assert spans[0][0] == pytest.approx(event.from_m)
    assert spans[-1][1] == pytest.approx(event.to_m)
    assert all(a[1] == pytest.approx(b[0]) for a, b in itertools.pairwise(spans))
    state = next(s for s in timeline.states if index in s.active)
    if event.kind == "lane_closure":
        lanes, cells = state.closed.nonzero()
        assert set(lanes.tolist()) == set(event.lanes)
        sumo_lanes = {
            int(x.rsplit("_", 1)[1]) - by_id[x.rsplit("_", 1)[0]].first_main_lane
            for x in action.lanes
        }
        assert sumo_lanes == set(event.lanes)
    else:
        cells = (state.vlimit == km_h_to_cells_per_step(event.speed_limit_km_h)).nonzero()[0]
        assert action.speed_m_s == pytest.approx(km_h_to_m_s(event.speed_limit_km_h))
    # the CA covers the range to the nearest cell edge, SUMO to the metre
    assert abs(cells.min() * CELL_M - event.from_m) <= CELL_M / 2
    assert abs((cells.max() + 1) * CELL_M - event.to_m) <= CELL_M / 2


@pytest.mark.parametrize(("index", "side"), [(2, "on"), (3, "off")])
def test_both_models_close_the_same_ramp(plans, index, side) -> None:
    _topology, timeline, layout, plan = plans
    action = next(a for a in plan.ramp_actions if a.event == index)
    ramps = layout.on_ramps if side == "on" else layout.off_ramps
    ramp = next(r for r in ramps if r.id == action.edge)
    state = next(s for s in timeline.states if index in s.active)
    open_now = state.on_ramp_open if side == "on" else state.off_ramp_open
    assert (action.side, open_now.tolist()) == (
        side,
        [0 if k == ramp.index else 1 for k in range(len(ramps))],
    )
