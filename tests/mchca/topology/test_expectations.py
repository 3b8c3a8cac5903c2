"""Expectations in a topology file: schema-checked with one-line errors, cross-checked
against the road, kept through a run's record, and printed by ``mchca topology check``."""

from __future__ import annotations

import copy

import pytest
from roads import SMALL_TOLL_TOML, write_topology

from mchca import TopologyError, load_topology, topology_from_dict
from mchca.cli.main import main
from mchca.topology.expectations import KINDS, NeverJams
from mchca.topology.load import packaged_topology_path, read_topology_dict

ONE_OF_EACH = """
[[expectations]]
kind = "never_jams"
detectors = "A"
source = "survey 2024"

[[expectations]]
kind = "onset_window"
detector = "B"
from_min = 5.0
to_min = 15.0
after = "A"
source = "survey 2024"

[[expectations]]
kind = "jam_reaches"
from_detector = "B"
to_detector = "A"
after_min = 10.0
source = "survey 2024"

[[expectations]]
kind = "rise_reaches"
from_detector = "A"
to_detector = "B"
after_min = 2.0
tolerance_min = 1.0
source = "survey 2024"

[[expectations]]
kind = "variant_free"
variant = "no_toll"
text = "Without the booth nothing jams"
source = "planning note"

[[expectations]]
kind = "variant_jam_remains"
variant = "extra_lane"
source = "planning note"

[[expectations]]
kind = "event_queue_forms"
event = "works"
within_min = 5.0
source = "works plan"

[[expectations]]
kind = "event_queue_clears"
event = "incident"
variant = "incident"
within_min = 20.0
source = "incident review"

[[expectations]]
kind = "event_tail_reaches"
event = "works"
position_m = 100.0
source = "works plan"
"""

EVENTS = """
[[events]]
kind = "speed_limit"
name = "works"
from_m = 200.0
to_m = 1000.0
speed_limit_km_h = 40.0
start_min = 5.0
end_min = 15.0

[[events]]
kind = "ramp_closure"
name = "ramp works"
ramp = "in"
start_min = 5.0
end_min = 15.0
"""


def _with(entry: dict) -> dict:
    data, _ = read_topology_dict(packaged_topology_path("example_toll.toml"))
    data = copy.deepcopy(data)
    data["expectations"] = [entry]
    return data


def test_every_kind_loads_from_a_file_and_survives_a_run_record(tmp_path):
    path = write_topology(tmp_path, SMALL_TOLL_TOML + EVENTS + ONE_OF_EACH)
    topology = load_topology(path)
    assert [e.kind for e in topology.expectations] == list(KINDS)
    assert topology.expectations[0] == NeverJams(
        kind="never_jams", detectors=("A",), source="survey 2024"
    )
    assert topology.expectations[1].expected() == "onset 5-15 min, after A"
    assert topology.expectations[3].expected() == "2 ± 1 min"
    assert topology.expectations[4].statement() == "Without the booth nothing jams"
    assert topology.expectations[5].under_variant == "extra_lane"
    assert topology.expectations[6].statement() == "A queue forms behind works within 5 min"
    assert topology.expectations[7].under_variant == "incident"
    assert topology.expectations[8].expected() == "tail at or upstream of 0.1 km"
    # run.json keeps the topology as JSON; reading it back gives the same expectations
    assert topology_from_dict(topology.model_dump(mode="json")) == topology


def test_expectations_do_not_change_the_topology_hash(tmp_path):
    plain = load_topology(write_topology(tmp_path, SMALL_TOLL_TOML + EVENTS, "plain.toml"))
    expecting = load_topology(write_topology(tmp_path, SMALL_TOLL_TOML + EVENTS + ONE_OF_EACH))
    assert plain.sha256() == expecting.sha256()
    assert plain != expecting


@pytest.mark.parametrize(
    ("entry", "where", "message"),
    [
        (
            {"kind": "never_jams", "detectors": ["D1", "D9"], "source": "s"},
            "detectors",
            "no detector 'D9' in this topology",
        ),
        ({"kind": "rainbow", "source": "s"}, "kind", "unknown kind 'rainbow'; known kinds:"),
        (
            {"kind": "never_jams", "detectors": "D1", "source": "s", "detector": "D2"},
            "detector",
            "unknown entry; did you mean",
        ),
        ({"kind": "never_jams", "detectors": "D1"}, "source", "required entry is missing"),
        (
            {"kind": "onset_window", "detector": "D1", "from_min": 30, "to_min": 20, "source": "s"},
            "to_min",
            "20 is before from_min (30)",
        ),
        (
            {
                "kind": "onset_window",
                "detector": "D1",
                "from_min": 0,
                "to_min": 20,
                "after": "D7",
                "source": "s",
            },
            "after",
            "no detector 'D7'",
        ),
        (
            {
                "kind": "jam_reaches",
                "from_detector": "D2",
                "to_detector": "D2",
                "after_min": 5,
                "source": "s",
            },
            "to_detector",
            "the same detector as from_detector",
        ),
        (
            {"kind": "variant_free", "variant": "tunnel", "source": "s"},
            "variant",
            "unknown variant 'tunnel'; known ones: no_toll, extra_lane",
        ),
        (
            {
                "kind": "rise_reaches",
                "from_detector": "D1",
                "to_detector": "D2",
                "after_min": -3,
                "source": "s",
            },
            "after_min",
            "greater than or equal to 0",
        ),
    ],
)
def test_a_faulty_entry_is_named_in_one_line(entry, where, message):
    with pytest.raises(TopologyError) as caught:
        topology_from_dict(_with(entry), "road.toml")
    text = str(caught.value)
    assert text.startswith(f"road.toml: expectations[0].{where}: ")
    assert message in text
    assert "\n" not in text


@pytest.mark.parametrize(
    ("event", "message"),
    [
        ("crash", "no event named 'crash' in this topology (named events: 'ramp works')"),
        ("ramp works", "event 'ramp works' is a ramp_closure: only a lane closure or speed"),
    ],
)
def test_an_event_expectation_must_name_an_event_with_a_queue(tmp_path, event, message):
    entries = ONE_OF_EACH.replace('event = "works"', f'event = "{event}"', 1)
    text = SMALL_TOLL_TOML + EVENTS.replace('name = "works"', 'name = ""') + entries
    with pytest.raises(TopologyError) as caught:
        load_topology(write_topology(tmp_path, text))
    assert f"expectations[6].event: {message}" in str(caught.value)


def test_a_variant_that_cannot_apply_is_refused():
    data = _with({"kind": "variant_free", "variant": "no_toll", "source": "s"})
    topology_from_dict(data)  # the example has a toll: fine
    data.pop("toll")
    data["sections"][-1]["lanes"] = 1
    with pytest.raises(TopologyError, match=r"expectations\[0\].variant: variant 'no_toll' does"):
        topology_from_dict(data, "road.toml")


def test_topology_check_prints_the_expectations(capsys):
    assert main(["topology", "check", str(packaged_topology_path("mexico_cuernavaca.toml"))]) == 0
    out = capsys.readouterr().out
    assert "expectations: 9" in out
    assert (
        "D17 is free before minute 135 and jammed by minute 140 [onset_window, as given; "
        "expected: onset 130-140 min]" in out
    )
    assert "Extra lanes do not remove the jam [variant_jam_remains, under variant extra_lane" in out
    assert "source: [paper] Simulation results, Fig. 4a" in out
    assert main(["topology", "check", str(packaged_topology_path("example_toll.toml"))]) == 0
    assert "expectations: none" in capsys.readouterr().out
