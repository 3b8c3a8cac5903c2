"""Events in the topology file (schema, cross-checks, --set) and the CA's event timeline."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pandas as pd
import pytest
from matplotlib.patches import Rectangle
from roads import LONG_CLOSURE, long_closure_road

from comparison.analysis.align import align
from comparison.analysis.jams import detector_jams, find_queues, main_queue
from comparison.analysis.shockwave import MeasuredFront, queue_checks
from mchca import JamCriteria, RoadLayout, TopologyError, topology_from_dict
from mchca.ca.timeline import cell_range, event_timeline
from mchca.figures.boxes import event_boxes
from mchca.figures.plots import spacetime_figure
from mchca.figures.schematic import schematic_figure
from mchca.record.run import SpaceTime
from mchca.topology.events import LaneClosure, RampClosure, SpeedLimit
from mchca.topology.load import apply_overrides, read_topology_dict
from mchca.topology.summary import topology_summary
from mchca.topology.variants import apply_variant
from mchca.units import CELL_M, km_h_to_cells_per_step, min_to_steps


def _road(events: list[dict[str, Any]], **extra: Any) -> dict[str, Any]:
    data: dict[str, Any] = {
        "road": {"name": "events test", "length_m": 6000.0},
        "sections": [
            {"start_m": 0.0, "end_m": 3000.0, "lanes": 3},
            {"start_m": 3000.0, "end_m": 4000.0, "lanes": 2, "speed_limit_km_h": 100.0},
            {"start_m": 4000.0, "end_m": 5800.0, "lanes": 3},
            {"start_m": 5800.0, "end_m": 6000.0, "lanes": 4},
        ],
        "on_ramps": [{"id": "R", "position_m": 1000.0, "share": 0.1}],
        "off_ramps": [{"id": "R", "position_m": 4500.0, "share": 0.05}],
        "toll": {"capacity_veh_h": 4000.0, "booths": 4},
        "demand": {"warmup": 0, "periods": [{"duration_min": 30.0, "inflow_veh_h": 3000.0}]},
        "events": events,
    }
    data.update(extra)
    return data


def _closure(**fields: Any) -> dict[str, Any]:
    base = {"kind": "lane_closure", "lanes": [1], "from_m": 2000.0, "to_m": 2500.0}
    return base | {"start_min": 5.0, "end_min": 15.0} | fields


def _error(events: list[dict[str, Any]]) -> str:
    with pytest.raises(TopologyError) as err:
        topology_from_dict(_road(events), "road.toml")
    return str(err.value)


def test_each_kind_loads_into_its_own_type() -> None:
    topo = topology_from_dict(
        _road(
            [
                _closure(),
                {
                    "kind": "speed_limit",
                    "from_m": 1000.0,
                    "to_m": 2000.0,
                    "speed_limit_km_h": 60.0,
                    "start_min": 0.0,
                    "end_min": 30.0,
                },
                {
                    "kind": "ramp_closure",
                    "ramp": "R",
                    "ramp_type": "on",
                    "start_min": 1,
                    "end_min": 2,
                },
            ]
        )
    )
    assert [type(e) for e in topo.events] == [LaneClosure, SpeedLimit, RampClosure]


def test_a_topology_without_events_has_none() -> None:
    data = _road([])
    del data["events"]
    assert topology_from_dict(data).events == ()


@pytest.mark.parametrize(
    ("events", "entry", "words"),
    [
        ([_closure(kind="lane_clossure")], "events[0]", "kind: must be one of"),
        ([_closure(lane=[1])], "events[0].lane", "unknown"),
        ([_closure(to_m=1500.0)], "events[0].to_m", "greater than from_m"),
        ([_closure(end_min=5.0)], "events[0].end_min", "later than start_min"),
        ([_closure(end_min=31.0)], "events[0].end_min", "after the end of the demand schedule"),
        ([_closure(to_m=6100.0)], "events[0].to_m", "past the road end"),
        ([_closure(to_m=5900.0)], "events[0].to_m", "toll plaza"),
        ([_closure(lanes=[2], to_m=3100.0)], "events[0].lanes", "lane 2 does not exist in sections[1]"),
        ([_closure(lanes=[1, 1])], "events[0].lanes", "listed twice"),
        ([_closure(to_m=2005.0)], "events[0].to_m", "shorter than one cell"),
        ([_closure(lanes=[0], from_m=900.0, to_m=1100.0)], "events[0].lanes", "on_ramps[0]"),
        ([_closure(lanes=[0, 1, 2])], "events[0].lanes", "at least one lane must stay open"),
        (
            [_closure(lanes=[0, 1]), _closure(lanes=[2], from_m=2400.0, to_m=2800.0)],
            "events[1].lanes",
            "at least one lane must stay open",
        ),
        ([_closure(), _closure(from_m=2400.0, to_m=2800.0)], "events[1]", "overlaps events[0]"),
        (
            [_closure(name="crash"), _closure(name="crash", start_min=15.0, end_min=20.0)],
            "events[1].name",
            "'crash' is already the name of events[0]",
        ),
        (
            [{"kind": "ramp_closure", "ramp": "R", "start_min": 1, "end_min": 2}],
            "events[0].ramp",
            'set ramp_type = "on" or "off"',
        ),
        (
            [{"kind": "ramp_closure", "ramp": "Q", "start_min": 1, "end_min": 2}],
            "events[0].ramp",
            "no ramp 'Q'",
        ),
        (
            [
                {"kind": "speed_limit", "from_m": 0, "to_m": 100, "speed_limit_km_h": 20,
                 "start_min": 0, "end_min": 1},
            ],
            "events[0].speed_limit_km_h",
            "below one cell per step",
        ),
    ],
)  # fmt: skip
def test_a_bad_event_is_one_line_naming_file_entry_and_fault(
    events: list[dict[str, Any]], entry: str, words: str
) -> None:
    message = _error(events)
    assert message.startswith(f"road.toml: {entry}: ")
    assert words in message
    assert "\n" not in message


def test_closures_on_other_lanes_or_at_other_times_may_share_the_road() -> None:
    topo = topology_from_dict(
        _road([_closure(lanes=[1]), _closure(lanes=[2]), _closure(start_min=15.0, end_min=20.0)])
    )
    assert len(topo.events) == 3


def test_set_reaches_an_event_entry_and_is_checked_again() -> None:
    data = _road([_closure()])
    changed = topology_from_dict(apply_overrides(data, {"events.0.end_min": "25"}, "road.toml"))
    assert changed.events[0].end_min == 25.0
    with pytest.raises(TopologyError, match=r"events\[0\]\.end_min: .*after the end"):
        topology_from_dict(apply_overrides(data, {"events.0.end_min": "99"}, "road.toml"))
    with pytest.raises(TopologyError, match="no such list entry"):
        apply_overrides(data, {"events.1.end_min": "25"}, "road.toml")


def test_topology_check_lists_every_event() -> None:
    topo = topology_from_dict(_road([_closure(name="crash"), _closure(lanes=[2])]))
    text = topology_summary(topo, "road.toml")
    assert "events: 2" in text
    assert "lane 1 closed 2000-2500 m, 5-15 min [crash]" in text


# -- the timeline ------------------------------------------------------------------------


def _timeline(events: list[dict[str, Any]]) -> tuple[Any, RoadLayout]:
    topo = topology_from_dict(_road(events))
    layout = RoadLayout.from_topology(topo)
    return event_timeline(topo, layout), layout


def test_without_events_the_timeline_is_the_layout_itself() -> None:
    timeline, layout = _timeline([])
    assert timeline.change_steps == (0,)
    state = timeline.states[0]
    assert not state.closed.any()
    np.testing.assert_array_equal(state.vlimit, layout.vlimit)
    np.testing.assert_array_equal(state.lane_ok(layout), layout.lane_ok())
    np.testing.assert_array_equal(state.obstacle_next(layout), layout.obstacle_next())


def test_a_closure_closes_the_cells_of_its_range_while_it_lasts() -> None:
    timeline, _ = _timeline([_closure(from_m=2001.0, to_m=2500.0)])
    assert timeline.change_steps == (0, min_to_steps(5.0), min_to_steps(15.0))
    during = timeline.state_at(min_to_steps(5.0))
    lanes, cells = np.nonzero(during.closed)
    assert set(lanes) == {1}
    # the closed cells run from the cell edge nearest from_m to the one nearest to_m
    assert abs(cells.min() * CELL_M - 2001.0) <= CELL_M / 2
    assert abs((cells.max() + 1) * CELL_M - 2500.0) <= CELL_M / 2
    assert cells.size == cells.max() - cells.min() + 1
    assert not timeline.state_at(min_to_steps(5.0) - 1).closed.any()
    assert not timeline.state_at(min_to_steps(15.0)).closed.any()
    assert during.active == (0,)


def test_a_closure_is_a_standing_obstacle_at_its_upstream_end() -> None:
    timeline, layout = _timeline([_closure()])
    state = timeline.state_at(min_to_steps(5.0))
    a, b = cell_range(2000.0, 2500.0, layout.cells)
    obstacle = state.obstacle_next(layout)
    base = layout.obstacle_next()
    assert obstacle[1, a - 50] == a  # vehicles upstream see it ahead
    assert obstacle[1, a] == a
    # inside the stretch (vehicles there when it began) the obstacle is behind them
    assert obstacle[1, a + 1] == base[1, a + 1]
    np.testing.assert_array_equal(obstacle[[0, 2]], base[[0, 2]])  # other lanes untouched
    ok = state.lane_ok(layout)
    assert not ok[1, a:b].any()
    assert ok[1, a - 1] == 1
    assert ok[1, b] == 1
    np.testing.assert_array_equal(ok[0], layout.lane_ok()[0])


def test_a_limit_caps_its_cells_and_never_raises_a_posted_one() -> None:
    limit = {"kind": "speed_limit", "from_m": 2500.0, "to_m": 3500.0, "start_min": 10.0}
    timeline, layout = _timeline([limit | {"end_min": 20.0, "speed_limit_km_h": 60.0}])
    state = timeline.state_at(min_to_steps(12.0))
    a, b = cell_range(2500.0, 3500.0, layout.cells)
    assert (state.vlimit[a:b] == km_h_to_cells_per_step(60.0)).all()
    np.testing.assert_array_equal(state.vlimit[:a], layout.vlimit[:a])
    np.testing.assert_array_equal(state.vlimit[b:], layout.vlimit[b:])
    raised, layout = _timeline([limit | {"end_min": 20.0, "speed_limit_km_h": 130.0}])
    capped = raised.state_at(min_to_steps(12.0)).vlimit
    np.testing.assert_array_equal(capped, np.minimum(layout.vlimit, capped))
    assert (capped[a:b] <= km_h_to_cells_per_step(130.0)).all()
    np.testing.assert_array_equal(capped[a:b], np.minimum(layout.vlimit[a:b], 4))


def test_ramp_closures_shut_only_their_ramp() -> None:
    events = [
        {"kind": "ramp_closure", "ramp": "R", "ramp_type": "off", "start_min": 2, "end_min": 4},
        {"kind": "ramp_closure", "ramp": "R", "ramp_type": "on", "start_min": 3, "end_min": 6},
    ]
    timeline, _ = _timeline(events)
    at = timeline.state_at
    assert timeline.change_steps == (0, 120, 180, 240, 360)
    assert (at(150).on_ramp_open.tolist(), at(150).off_ramp_open.tolist()) == ([1], [0])
    assert (at(200).on_ramp_open.tolist(), at(200).off_ramp_open.tolist()) == ([0], [0])
    assert (at(300).on_ramp_open.tolist(), at(300).off_ramp_open.tolist()) == ([0], [1])
    assert (at(360).on_ramp_open.tolist(), at(360).off_ramp_open.tolist()) == ([1], [1])


def test_back_to_back_and_overlapping_events_give_one_state_per_change() -> None:
    events = [
        _closure(lanes=[1], start_min=5.0, end_min=10.0),
        _closure(lanes=[1], start_min=10.0, end_min=12.0),
        _closure(lanes=[2], start_min=8.0, end_min=11.0),
    ]
    timeline, _ = _timeline(events)
    assert timeline.change_steps == tuple(min_to_steps(m) for m in (0, 5, 8, 10, 11, 12))
    assert timeline.change_steps == tuple(sorted(set(timeline.change_steps)))
    for state in timeline.states:
        closed_lanes = set(np.nonzero(state.closed.any(axis=1))[0])
        expected = {lane for i in state.active for lane in events[i]["lanes"]}
        assert closed_lanes == expected
    assert timeline.next_change(min_to_steps(10.0)) == min_to_steps(11.0)
    assert timeline.next_change(min_to_steps(12.0)) is None
    # the lane stays closed across the hand-over at 10 min
    assert timeline.state_at(min_to_steps(10.0)).closed[1].any()


def test_closures_that_touch_in_metres_share_no_cell() -> None:
    # 2500 m lies inside a cell (333.3 cells): the two stretches must not both take it
    events = [_closure(lanes=[0, 1]), _closure(lanes=[2], from_m=2500.0, to_m=2900.0)]
    timeline, layout = _timeline(events)
    for state in timeline.states:
        assert (state.lane_ok(layout).sum(axis=0)[: layout.cells - 1] >= 1).all()


# -- the CA running a closure: the timeline's arrays handed to today's kernel ------------
#
# Until the kernel takes the timeline itself (issue 12), this drives it the way the study
# loop will: split the steps at the change steps and, at each, swap in the state's
# lane_ok, obstacle and vlimit arrays. It reaches into Simulation's private arrays for
# that, and only here.

CA_CLOSURE = LONG_CLOSURE


def _ca_closure_topology() -> Any:
    return long_closure_road(3400.0)


@pytest.fixture(scope="module")
def ca_closure() -> dict[str, Any]:
    """Run the CA through the closure step by step, checking the closed cells every step."""
    from mchca.ca.model import ModelParams, Simulation  # noqa: PLC0415 - only this test
    from mchca.ca.study import _Recorder  # noqa: PLC0415 - the study's own detector sums

    topo = _ca_closure_topology()
    layout = RoadLayout.from_topology(topo)
    timeline = event_timeline(topo, layout)
    own = dataclasses.replace(layout, vlimit=layout.vlimit.copy())
    sim = Simulation(own, ModelParams.from_topology(topo), 11)
    q_in = {0: 3400.0 / 3600.0 / 2, 1: 1200.0 / 3600.0 / 2}
    sim.advance(topo.warmup_steps, q_in=q_in[0])
    sim.reset_accumulators()
    recorder = _Recorder(sim)
    positions = {d.id: d.position_m for d in topo.detectors}
    total = min_to_steps(topo.demand.duration_min)
    inside_at_start: set[int] = set()
    entered = 0
    state = timeline.state_at(0)
    for step in range(total):
        if step in timeline.change_steps:
            state = timeline.state_at(step)
            sim.set_road(state.lane_ok(own), state.obstacle_next(own), state.vlimit)
            now = sim.vehicles()
            inside_at_start = set(now["id"][state.closed[now["lane"], now["x"]] == 1].tolist())
        sim.advance(1, q_in=q_in[0] if step < min_to_steps(25.0) else q_in[1], record=True)
        recorder.det_steps += 1
        now = sim.vehicles()
        on_closed = now["id"][(now["x"] >= 0) & (state.closed[now["lane"], now["x"].clip(0)] == 1)]
        entered += len(set(on_closed.tolist()) - inside_at_start)
        if (step + 1) % 60 == 0:
            recorder.detector_interval(step // 60, step // 60 + 1, positions)
    table = pd.DataFrame.from_records(recorder.rows)
    return {"topology": topo, "table": table, "entered_closed": entered, "sim": sim}


def test_no_ca_vehicle_ever_enters_a_closed_cell(ca_closure: dict[str, Any]) -> None:
    assert ca_closure["entered_closed"] == 0
    # and no vehicle stood in two places at once: one vehicle per occupied cell
    now = ca_closure["sim"].vehicles()
    cells = set(zip(now["lane"].tolist(), now["x"].tolist(), strict=True))
    assert len(cells) == now["id"].size


def test_a_ca_queue_forms_behind_the_closure_and_clears_after_it(
    ca_closure: dict[str, Any],
) -> None:
    aligned = align({"ca": ca_closure["table"]})
    jams = detector_jams(aligned, "ca", JamCriteria())
    queue = main_queue(find_queues(jams, aligned.interval_min))  # the one call into the fit
    assert queue is not None
    fit = MeasuredFront.of_queue(queue)
    assert jams.loc[jams["position_m"] >= CA_CLOSURE["from_m"], "onset_min"].isna().all()
    chain = jams.set_index("detector").loc[list(fit.detectors)]
    assert len(chain) >= 3
    assert (chain["onset_min"] >= CA_CLOSURE["start_min"]).all()
    assert chain["dissolution_min"].notna().all()
    assert chain["dissolution_min"].max() <= CA_CLOSURE["end_min"] + 15.0
    topo = ca_closure["topology"]
    tail = queue_checks(
        aligned.table("ca"), jams, fit, topo.lanes_at, interval_min=aligned.interval_min
    )[0]
    assert tail.agrees, (tail.predicted_km_h, tail.measured_km_h, tail.combined_se_km_h)


# -- event boxes in figures -----------------------------------------------------------------


def test_each_event_is_a_box_in_space_and_time_a_ramp_over_its_stretch() -> None:
    events = [
        _closure(name="crash"),
        {"kind": "ramp_closure", "ramp": "R", "ramp_type": "on", "start_min": 1, "end_min": 2},
    ]
    topo = topology_from_dict(_road(events))
    crash, ramp = event_boxes(topo)
    assert (crash.from_m, crash.to_m, crash.start_min, crash.end_min) == (2000, 2500, 5, 15)
    assert crash.label == "crash: lane 1 closed"
    assert (ramp.from_m, ramp.to_m) == (1000.0, 1150.0)
    assert event_boxes(None) == ()


def test_figures_draw_one_marked_box_per_event() -> None:
    topo = topology_from_dict(_road([_closure(), _closure(lanes=[2])]))
    fig = schematic_figure(topo)
    hatched = [p for p in fig.axes[0].patches if isinstance(p, Rectangle) and p.get_hatch()]
    assert len(hatched) == 2  # one lane each
    grid = SpaceTime(
        position_m=np.arange(60) * 100.0,
        t_start_min=np.arange(30.0),
        density_veh_km_lane=np.full((30, 60), 10.0),
        speed_km_h=np.full((30, 60), 100.0),
    )
    figure = spacetime_figure({"ca": grid}, event_boxes(topo))
    boxes = [p for p in figure.axes[0].patches if isinstance(p, Rectangle)]
    assert [(b.get_x(), b.get_width()) for b in boxes] == [(5.0, 10.0), (5.0, 10.0)]


def test_event_numbers_must_be_numbers() -> None:
    message = _error([_closure(start_min="5")])
    assert message.startswith("road.toml: events[0].start_min: ")
    assert _error([_closure(lanes=[1.0])]).startswith("road.toml: events[0].lanes[0]: ")


def test_the_incident_variant_closes_the_three_lane_stretch_before_d13_in_period_4() -> None:
    data, source = read_topology_dict(None)
    topo = topology_from_dict(apply_variant(data, "incident"), source)
    (event,) = topo.events
    assert isinstance(event, LaneClosure)
    assert topo.lanes_at(event.from_m) == topo.lanes_at(event.to_m - 1.0) == 3
    assert len(event.lanes) < topo.lanes_at(event.from_m)
    d13 = next(d.position_m for d in topo.detectors if d.id == "D13")
    assert 0 < d13 - event.to_m < 5000.0
    edges, _ = topo.demand.schedule()
    assert edges[3] <= event.start_min < event.end_min <= edges[4]
    assert event.end_min - event.start_min == 30.0
    added = [d for d in topo.detectors if d.id.startswith("I")]
    assert all(d.position_m < event.from_m for d in added)
