"""The paper's what-ifs as variants of the raw topology, validated like any topology file."""

from __future__ import annotations

import json

import pytest

from comparison import pair_topology, run_pair
from mchca import (
    VARIANTS,
    OptionError,
    applicable_variants,
    apply_variant,
    load_topology,
    topology_from_dict,
)
from mchca.topology.expectations import VARIANT_NEEDS
from mchca.topology.load import packaged_topology_path, read_topology_dict


def test_no_toll_removes_the_booth_and_keeps_the_road():
    data, _ = read_topology_dict()
    topology = topology_from_dict(apply_variant(data, "no_toll"))
    original = topology_from_dict(data)
    assert topology.toll is None
    assert topology.sections == original.sections
    assert "toll" in data  # the input is left as it was


def test_extra_lane_widens_every_section_but_the_toll_plaza():
    data, _ = read_topology_dict()
    original = topology_from_dict(data)
    topology = topology_from_dict(apply_variant(data, "extra_lane"))
    lanes = [s.lanes for s in topology.sections]
    assert lanes[:-1] == [s.lanes + 1 for s in original.sections[:-1]]
    assert lanes[-1] == original.sections[-1].lanes
    assert topology.toll == original.toll


def test_extra_lane_without_a_toll_widens_everything():
    data, _ = read_topology_dict()
    data.pop("toll")
    data.pop("expectations")  # one of them is about no_toll, which needs a toll
    topology = topology_from_dict(apply_variant(data, "extra_lane"))
    assert [s.lanes for s in topology.sections] == [4, 4, 4, 3, 4, 15]


def test_no_toll_is_offered_only_on_a_road_with_a_toll():
    assert applicable_variants(load_topology()) == ("no_toll", "extra_lane", "incident")
    data, _ = read_topology_dict()
    data.pop("toll")
    data.pop("expectations")
    assert applicable_variants(topology_from_dict(data)) == ("extra_lane", "incident")
    # the incident closes lanes at 45.5 km: it has no place on the 5 km example
    assert "incident" not in applicable_variants(
        load_topology(packaged_topology_path("example_toll.toml"))
    )
    with pytest.raises(OptionError, match="'no_toll' does not apply: the road has no toll"):
        apply_variant(data, "no_toll")
    example = load_topology(packaged_topology_path("example_toll.toml"))
    assert applicable_variants(example) == ("no_toll", "extra_lane")


def test_a_variant_road_carries_no_expectations_of_its_own():
    data, _ = read_topology_dict()
    for variant in VARIANTS:
        varied = topology_from_dict(apply_variant(data, variant))
        assert varied.expectations == ()
    assert set(VARIANTS) == set(VARIANT_NEEDS)


def test_unknown_variant_lists_the_known_ones():
    data, _ = read_topology_dict()
    with pytest.raises(OptionError, match="known ones: no_toll, extra_lane"):
        apply_variant(data, "tunnel")
    assert set(VARIANTS) == {"no_toll", "extra_lane", "incident"}


def test_pair_topology_applies_the_variant_after_the_overrides():
    topology, note = pair_topology(None, {"toll.capacity_veh_h": "2500"}, "extra_lane")
    assert topology.toll is not None
    assert topology.toll.capacity_veh_h == 2500.0
    assert note["variant"] == "extra_lane"


@pytest.mark.sumo
def test_a_variant_pair_is_judged_against_the_file_s_expectations_about_it(tmp_path):
    pytest.importorskip("sumo_net")
    text = packaged_topology_path("example_toll.toml").read_text("utf-8")
    text += """
[[expectations]]
kind = "variant_free"
variant = "no_toll"
source = "test: without the booth the 5 km road carries 1500 veh/h freely"

[[expectations]]
kind = "never_jams"
detectors = ["D1"]
source = "test"
"""
    path = tmp_path / "example.toml"
    path.write_text(text, "utf-8")
    short = {
        "demand.warmup": "600",
        "demand.periods.0.duration_min": "10",
        "demand.periods.1.duration_min": "15",
        "demand.periods.2.duration_min": "10",
    }
    report = run_pair(
        topology_path=path,
        overrides=short,
        out_dir=tmp_path / "out",
        seed=3,
        car_following="krauss",
        variant="no_toll",
        progress=False,
    )
    summary = json.loads((report.parent / "summary.json").read_text())
    claims = {c["claim"]: c for c in summary["claims"]}
    free = claims["Under no_toll the road stays in free flow"]
    assert free["scenario"] == "variant no_toll"
    assert free["ca_verdict"] in {"holds", "does not hold"}  # judged, not n/a
    assert claims["D1 never jams"]["ca_verdict"] == "n/a"  # about the road as given
    assert summary["sources"]["ca"]["variant"] == "no_toll"
