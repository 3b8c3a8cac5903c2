"""Events the models could not run alike are refused in one line naming the entry and the
fault: a road shut in some cell, a lane missing in some cell, a ramp that is not there, a
closure shorter than one step, a start in the dropped last cell, a limit above the speed
cap, overlapping events; and the check of many events stays fast (benchmarks/event_checks.py)."""

from __future__ import annotations

import copy
from typing import Any

import pytest

from mchca import TopologyError, topology_from_dict
from mchca.topology.load import packaged_topology_path, read_topology_dict
from mchca.topology.variants import apply_variant
from mchca.units import CELL_M


def _road(events: list[dict[str, Any]], **extra: Any) -> dict[str, Any]:
    """3 km: two lanes to 2000 m, one lane to 2500 m, two lanes to the end; ramps R (on, off)."""
    data: dict[str, Any] = {
        "road": {"name": "bad events", "length_m": 3000.0},
        "sections": [
            {"start_m": 0.0, "end_m": 2000.0, "lanes": 2},
            {"start_m": 2000.0, "end_m": 2500.0, "lanes": 1},
            {"start_m": 2500.0, "end_m": 3000.0, "lanes": 2},
        ],
        "on_ramps": [{"id": "R", "position_m": 300.0, "share": 0.05}],
        "detectors": [{"id": "D1", "position_m": 1000.0}],
        "demand": {"warmup": 0, "periods": [{"duration_min": 60.0, "inflow_veh_h": 1500.0}]},
        "events": events,
    }
    data.update(extra)
    return data


def _closure(lanes: list[int], from_m: float, to_m: float, start: float = 10.0, end: float = 20.0):
    return {
        "kind": "lane_closure",
        "lanes": lanes,
        "from_m": from_m,
        "to_m": to_m,
        "start_min": start,
        "end_min": end,
    }


def _limit(from_m: float, to_m: float, km_h: float, start: float = 10.0, end: float = 20.0):
    return {
        "kind": "speed_limit",
        "from_m": from_m,
        "to_m": to_m,
        "speed_limit_km_h": km_h,
        "start_min": start,
        "end_min": end,
    }


def _refusal(data: dict[str, Any]) -> str:
    with pytest.raises(TopologyError) as caught:
        topology_from_dict(data, "road.toml")
    text = str(caught.value)
    assert "\n" not in text
    return text


def test_closing_the_only_lane_of_part_of_the_stretch_is_refused() -> None:
    # lane 0 of 1500-2400 m: 2000-2400 m has only that lane
    text = _refusal(_road([_closure([0], 1500.0, 2400.0)]))
    assert text.startswith("road.toml: events[0].lanes: every one of the 1 lane(s) at 2000-")
    assert "from 10 to 20 min" in text
    assert "at least one lane must stay open" in text


def test_two_closures_at_once_that_shut_a_stretch_together_are_refused() -> None:
    events = [_closure([0], 500.0, 1000.0), _closure([1], 800.0, 1500.0, 15.0, 30.0)]
    text = _refusal(_road(events))
    assert text.startswith("road.toml: events[1].lanes: every one of the 2 lane(s) at 800-1000 m")
    assert "together with events[0] from 15 to 20 min" in text
    # the same closures one after the other leave a lane open all the time
    events[1] |= {"start_min": 20.0, "end_min": 30.0}
    assert len(topology_from_dict(_road(events)).events) == 2


def test_a_lane_missing_in_some_metres_of_the_range_is_refused() -> None:
    text = _refusal(_road([_closure([1], 1500.0, 2400.0)]))
    assert "events[0].lanes: lane 1 does not exist in sections[1] (1 lanes" in text


def test_a_lane_missing_in_a_cell_the_ca_rounds_the_range_into_is_refused() -> None:
    # 1999.5 m rounds up to the cell edge at 2002.5 m; the CA puts the cell 1995-2002.5 m in
    # the one-lane section (it holds that section's start, 2000 m)
    assert 2000.0 // CELL_M * CELL_M == 1995.0
    text = _refusal(_road([_closure([1], 1500.0, 1999.5)]))
    assert "events[0].lanes: lane 1 does not exist in sections[1]" in text
    assert "the CA closes the whole cells of 1500-2002.5 m" in text
    # ending at 1996 m, the range keeps clear of that cell in both models
    assert topology_from_dict(_road([_closure([1], 1500.0, 1996.0)])).events


@pytest.mark.parametrize(
    ("closure", "message"),
    [
        ({"ramp": "nowhere"}, "events[0].ramp: no ramp 'nowhere' in this topology"),
        ({"ramp": "R", "ramp_type": "off"}, "events[0].ramp: no off-ramp 'R' in this topology"),
    ],
)
def test_a_ramp_closure_where_there_is_no_such_ramp_is_refused(closure, message) -> None:
    event = {"kind": "ramp_closure", "start_min": 1.0, "end_min": 2.0} | closure
    assert message in _refusal(_road([event]))


@pytest.mark.parametrize(
    "event",
    [
        _closure([1], 500.0, 1000.0, 10.001, 10.005),
        _limit(500.0, 1000.0, 60.0, 10.001, 10.005),
        {"kind": "ramp_closure", "ramp": "R", "start_min": 10.001, "end_min": 10.005},
    ],
)
def test_an_event_shorter_than_one_step_is_refused(event) -> None:
    text = _refusal(_road([event]))
    assert "events[0].end_min: the event (10.001-10.005 min) is shorter than one step (1 s)" in text
    assert "start and end at step 600" in text


def test_events_that_overlap_only_within_one_step_run_back_to_back() -> None:
    # 10.004 min = 600.24 s and 10.002 min = 600.12 s: both models switch at step 600
    events = [_closure([1], 500.0, 1000.0, 5.0, 10.004), _closure([1], 500.0, 1000.0, 10.002, 20.0)]
    assert len(topology_from_dict(_road(events)).events) == 2


@pytest.mark.parametrize(
    ("second", "message"),
    [
        (_closure([1], 900.0, 1200.0, 15.0, 25.0), "both close lane 1 of the same stretch"),
        (_limit(900.0, 1200.0, 40.0, 15.0, 25.0), "both limit the same stretch"),
    ],
)
def test_two_events_of_a_kind_on_one_stretch_at_once_are_refused(second, message) -> None:
    first = (
        _closure([1], 500.0, 1000.0)
        if second["kind"] == "lane_closure"
        else _limit(500.0, 1000.0, 60.0)
    )
    text = _refusal(_road([first, second]))
    assert f"road.toml: events[1]: overlaps events[0] (both {second['kind']}: {message}" in text


def test_an_event_starting_in_the_dropped_last_cell_is_refused() -> None:
    # 3000 m = 400 cells exactly; 2997 m makes 399 whole cells (2992.5 m) and drops 4.5 m
    sections = [{"start_m": 0.0, "end_m": 2997.0, "lanes": 2}]
    limit = _road([_limit(2989.0, 2997.0, 60.0)], sections=sections)
    limit["road"]["length_m"] = 2997.0
    text = _refusal(limit)
    assert "events[0].from_m: 2989 m is in the road's last partial cell (rounded to the" in text
    assert "modelled as 399 cells = 2992.5 m" in text
    # the one check of detectors and ramps, which start in a whole cell or run off the road
    assert "place it before 2988.75 m" in text


def test_a_limit_above_the_speed_cap_is_refused() -> None:
    text = _refusal(_road([_limit(500.0, 1000.0, 1e9)]))
    assert "events[0].speed_limit_km_h: 1e+09 km/h is above the limit of 300 km/h" in text


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"from_m": 3500.0, "to_m": 3600.0}, "events[0].from_m: 3500 m is off the road (length"),
        ({"from_m": "500"}, "events[0].from_m: must be a number (got '500')"),
        ({"to_m": 2e9}, "events[0].to_m: 2e+09 m is above the limit"),
        ({"end_min": float("inf")}, "events[0].end_min: must be a finite number"),
        ({"lanes": [1.0]}, "events[0].lanes[0]: must be a whole number"),
        ({"name": " crash"}, "events[0].name: ' crash' starts or ends with a space"),
    ],
)
def test_a_faulty_field_of_an_event_is_named(fields, message) -> None:
    assert message in _refusal(_road([_closure([1], 500.0, 1000.0) | fields]))


def test_a_detector_past_the_road_end_is_said_to_be_off_the_road() -> None:
    data = _road([], detectors=[{"id": "D", "position_m": 6000.0}])
    text = _refusal(data)
    assert "detectors[0].position_m: 6000 m is off the road (length 3000 m)" in text
    assert "partial cell" not in text


def test_an_entry_a_variant_adds_is_said_to_be_the_variants() -> None:
    data, _ = read_topology_dict(packaged_topology_path("example_toll.toml"))
    with pytest.raises(TopologyError) as caught:
        topology_from_dict(apply_variant(copy.deepcopy(data), "incident"), "example")
    text = str(caught.value)
    first_added = len(data["detectors"])
    assert f"variant 'incident' adds detectors[{first_added}] ('I1'), which does not fit" in text
    assert "off the road" in text


def _many(n: int) -> dict[str, Any]:
    """n closures of lane 1, 100 m each, 200 m apart on a 100 km road, each 0.1 min later."""
    length = 100_000.0
    events = [
        _closure(
            [1], 100.0 + 200.0 * (k % 400), 200.0 + 200.0 * (k % 400), 1 + 0.1 * k, 6 + 0.1 * k
        )
        for k in range(n)
    ]
    return _road(
        events,
        road={"length_m": length},
        sections=[{"start_m": 0.0, "end_m": length, "lanes": 2}],
        on_ramps=[],
        demand={"warmup": 0, "periods": [{"duration_min": 200.0, "inflow_veh_h": 1000.0}]},
    )


def test_four_hundred_closures_are_checked_and_a_clash_among_them_found() -> None:
    assert len(topology_from_dict(_many(400)).events) == 400
    clash = _many(400)
    clash["events"].append(_closure([1], 150.0, 160.0, 3.0, 4.0))  # inside events[0]
    assert "events[400]: overlaps events[0] (both lane_closure" in _refusal(clash)
