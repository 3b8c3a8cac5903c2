"""Expectations under the strict types of every other entry: numbers that are numbers,
finite, positions on the road, no detector measured against itself, and event names
checked under variants too; each fault one line naming the entry."""

from __future__ import annotations

import copy
from typing import Any

import pytest

from mchca import TopologyError, topology_from_dict
from mchca.topology.expectations import VARIANT_EVENTS
from mchca.topology.load import packaged_topology_path, read_topology_dict
from mchca.topology.variants import VARIANTS, apply_variant

ROAD_M = 5000.0
"""The packaged example's length (m); its detectors are D1-D4."""


def _with(entry: dict[str, Any]) -> dict[str, Any]:
    data, _ = read_topology_dict(packaged_topology_path("example_toll.toml"))
    data = copy.deepcopy(data)
    assert data["road"]["length_m"] == ROAD_M
    data["expectations"] = [entry]
    return data


def _onset(**fields: Any) -> dict[str, Any]:
    return (
        {"kind": "onset_window", "detector": "D2", "from_min": 5, "to_min": 20}
        | {"source": "s"}
        | fields
    )


def _reaches(**fields: Any) -> dict[str, Any]:
    base = {"kind": "jam_reaches", "from_detector": "D3", "to_detector": "D2", "after_min": 5}
    return base | {"source": "s"} | fields


def _tail(**fields: Any) -> dict[str, Any]:
    base = {"kind": "event_tail_reaches", "event": "incident", "variant": "incident"}
    return base | {"position_m": 1000.0, "source": "s"} | fields


@pytest.mark.parametrize(
    ("entry", "where", "message"),
    [
        (_onset(from_min="1"), "from_min", "must be a number (got '1')"),
        (_reaches(after_min=True), "after_min", "must be a number (got True)"),
        (_onset(to_min=float("inf")), "to_min", "must be a finite number"),
        (_reaches(tolerance_min=float("nan")), "tolerance_min", "must be a finite number"),
        (_onset(after="D2"), "after", "'D2' is the detector itself"),
        (_reaches(to_detector="D3"), "to_detector", "'D3' is the same detector as from_detector"),
        (_tail(position_m=1e9), "position_m", "1e+09 m is above the limit of 1e+06 m"),
        (_tail(position_m=6000.0), "position_m", "6000 m is off the road (length 5000 m)"),
        (
            _tail(event="crash"),
            "event",
            "no event named 'crash' in the road of variant 'incident' (named events: 'incident')",
        ),
        (_onset(detector=" D2"), "detector", "' D2' starts or ends with a space"),
        (_onset(source=7), "source", "must be a quoted string (got 7)"),
        (
            {"kind": "event_queue_forms", "event": "incident", "within_min": "5", "source": "s"},
            "within_min",
            "must be a number (got '5')",
        ),
    ],
)
def test_a_faulty_expectation_is_named_in_one_line(entry, where, message) -> None:
    with pytest.raises(TopologyError) as caught:
        topology_from_dict(_with(entry), "road.toml")
    text = str(caught.value)
    assert text.startswith(f"road.toml: expectations[0].{where}: ")
    assert message in text
    assert "\n" not in text


def test_an_expectation_about_the_variants_own_event_is_accepted() -> None:
    topology = topology_from_dict(_with(_tail()))
    assert topology.expectations[0].under_variant == "incident"


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_the_named_events_a_variant_adds_are_those_expectations_may_name(variant) -> None:
    data, _ = read_topology_dict(packaged_topology_path("mexico_cuernavaca.toml"))
    before = {e.get("name") for e in data.get("events", [])}
    varied = apply_variant(data, variant)
    added = {e["name"]: e["kind"] for e in varied.get("events", []) if e.get("name") not in before}
    assert added == VARIANT_EVENTS.get(variant, {})
