"""The paper's what-ifs as variants of the raw topology, validated like any topology file."""

from __future__ import annotations

import pytest

from comparison import VARIANTS, apply_variant, pair_topology
from mchca import OptionError, topology_from_dict
from mchca._topology import read_topology_dict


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
    topology = topology_from_dict(apply_variant(data, "extra_lane"))
    assert [s.lanes for s in topology.sections] == [4, 4, 4, 3, 4, 15]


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
