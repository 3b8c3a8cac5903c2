"""The CA study runs events (mchca/ca/study.py + the kernel): a one-lane closure queues
traffic behind it and the queue clears after it; no vehicle ever enters a closed cell;
closed ramps take and give no vehicles; vehicles are conserved."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from roads import CLOSURE, UPSTREAM, closure_road

from mchca import ModelParams, RoadLayout, Simulation, run_study
from mchca.ca.study import _Recorder
from mchca.ca.timeline import event_timeline
from mchca.record.travel import TRAVEL_CSV
from mchca.units import min_to_steps, veh_h_to_veh_per_step

ON_CLOSED = {"kind": "ramp_closure", "ramp": "in", "start_min": 2.0, "end_min": 8.0}
OFF_CLOSED = {"kind": "ramp_closure", "ramp": "out", "start_min": 10.0, "end_min": 20.0}
TOPOLOGY = closure_road([CLOSURE, ON_CLOSED, OFF_CLOSED])


@pytest.fixture(scope="module")
def study() -> Any:
    return run_study(TOPOLOGY, seed=3)


def _speeds(table: Any, detector: str, start_min: float, end_min: float) -> np.ndarray:
    rows = table[(table["detector"] == detector) & (table["t_start_min"] >= start_min)]
    speeds: np.ndarray = rows.loc[rows["t_end_min"] <= end_min, "speed_km_h"].to_numpy(float)
    return speeds


def test_a_queue_forms_behind_the_closure_and_clears_after_it(study: Any) -> None:
    table = study.detectors
    free = 60.0  # km/h: 3600 veh/h on two lanes is dense but flowing
    jammed = 40.0  # the detectors' jam rule
    # flowing before the closure, everywhere
    for detector in (*UPSTREAM, "DOWN"):
        assert np.nanmin(_speeds(table, detector, 0.0, 5.0)) > free
    # 3600 veh/h into one open lane (it passes about 2700 veh/h): a queue, growing
    # upstream, behind the closure only
    assert np.nanmax(_speeds(table, "U1", 8.0, 15.0)) < jammed
    assert np.nanmax(_speeds(table, "U3", 12.0, 15.0)) < jammed
    assert np.nanmin(_speeds(table, "DOWN", 5.0, 15.0)) > free
    # the demand drops to 1000 veh/h and the lane reopens at 15 min: cleared by 25 min
    for detector in UPSTREAM:
        assert np.nanmin(_speeds(table, detector, 25.0, 35.0)) > free


def test_vehicles_are_conserved_and_each_exit_has_its_trip(study: Any) -> None:
    meta = study.metadata
    assert meta.inserted == meta.exited + meta.present_at_end
    assert len(study.tables[TRAVEL_CSV]) == meta.exited
    changes = [c["t_min"] for c in meta["road_changes"]]
    assert changes == [0.0, 2.0, 5.0, 8.0, 10.0, 15.0, 20.0]


def test_closed_ramps_take_and_give_no_vehicles(study: Any) -> None:
    trips = study.tables[TRAVEL_CSV]
    on = trips[trips["entry"] == "in"]
    off = trips[trips["exit"] == "out"]
    closed_on = (on["entry_min"] >= ON_CLOSED["start_min"]) & (
        on["entry_min"] < ON_CLOSED["end_min"]
    )
    closed_off = (off["exit_min"] >= OFF_CLOSED["start_min"]) & (
        off["exit_min"] < OFF_CLOSED["end_min"]
    )
    assert not closed_on.any()
    assert not closed_off.any()
    # and they work while open (5 % of 3600 veh/h: 3 veh/min before they close)
    assert ((on["entry_min"] >= 0) & (on["entry_min"] < ON_CLOSED["start_min"])).sum() > 2
    assert (on["entry_min"] >= ON_CLOSED["end_min"]).sum() > 10
    assert ((off["exit_min"] >= 0) & (off["exit_min"] < OFF_CLOSED["start_min"])).sum() > 10
    assert (off["exit_min"] >= OFF_CLOSED["end_min"]).sum() > 0


def test_no_vehicle_ever_enters_a_closed_cell() -> None:
    """Step by step, with the study's own road change: the vehicles on a closed cell are
    only those that stood in the stretch when it closed; they drive out, none comes in."""
    topology = closure_road([CLOSURE])
    layout = RoadLayout.from_topology(topology)
    timeline = event_timeline(topology, layout)
    sim = Simulation(layout, ModelParams.from_topology(topology), 7)
    q_in = veh_h_to_veh_per_step(3600.0) / 2
    sim.advance(topology.warmup_steps, q_in=q_in)
    recorder = _Recorder(sim)
    state = timeline.state_at(0)
    inside: set[int] = set()
    seen_inside_at_start = 0
    last_inside_step = -1
    for step in range(min_to_steps(20.0)):
        if step in timeline.change_steps:
            state = timeline.state_at(step)
            recorder.change_road(topology, state)
            now = sim.vehicles()
            inside = set(now["id"][state.closed[now["lane"], now["x"]] == 1].tolist())
            seen_inside_at_start += len(inside)
        sim.advance(1, q_in=q_in if step < min_to_steps(15.0) else 0.1)
        now = sim.vehicles()
        cells = set(zip(now["lane"].tolist(), now["x"].tolist(), strict=True))
        assert len(cells) == now["id"].size  # one vehicle per cell
        on_closed = set(now["id"][state.closed[now["lane"], now["x"]] == 1].tolist())
        assert on_closed <= inside, f"step {step}: {on_closed - inside} entered a closed cell"
        inside = on_closed  # one that left may not come back
        if on_closed:
            last_inside_step = step
    closes = min_to_steps(CLOSURE["start_min"])
    assert seen_inside_at_start > 0  # the rule for vehicles inside was exercised
    assert closes <= last_inside_step < closes + 60  # and they drove out within a minute
