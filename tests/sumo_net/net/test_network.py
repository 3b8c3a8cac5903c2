"""The SUMO network matches the topology: positions, lengths, lanes, ramps, limits, gate."""

from __future__ import annotations

import math
from fractions import Fraction
from typing import TYPE_CHECKING, Any

import pytest
import sumolib
from hypothesis import given, settings
from hypothesis import strategies as st

from mchca import SumoError, Topology, TopologyError, topology_from_dict
from sumo_net import build_network, detector_plans, road_layout, sumo_binary, toll_gate
from sumo_net.binaries import run_tool
from sumo_net.net.network import EXIT_EDGE_ID, MAX_EDGE_M, TOLL_TLS_ID

if TYPE_CHECKING:
    from pathlib import Path


def _road(**changes: Any) -> dict[str, Any]:
    """3.3 km: 2 lanes, a 1-lane narrowing, a 3-lane stretch with a curve limit, a 4-lane
    plaza and toll; an on-ramp and an off-ramp; detectors, one across an edge boundary."""
    data: dict[str, Any] = {
        "road": {"name": "network test", "length_m": 3300.0},
        "sections": [
            {"start_m": 0.0, "end_m": 1200.0, "lanes": 2},
            {"start_m": 1200.0, "end_m": 1500.0, "lanes": 1},
            {"start_m": 1500.0, "end_m": 2000.0, "lanes": 3, "speed_limit_km_h": 60.0},
            {"start_m": 2000.0, "end_m": 3000.0, "lanes": 3},
            {"start_m": 3000.0, "end_m": 3300.0, "lanes": 4, "speed_limit_km_h": 81.0},
        ],
        "on_ramps": [{"id": "On A", "position_m": 2100.0, "length_m": 150.0, "share": 0.1}],
        "off_ramps": [{"id": "Off B", "position_m": 400.0, "length_m": 120.0, "share": 0.05}],
        "toll": {"capacity_veh_h": 3000.0, "booths": 4},
        "detectors": [
            {"id": "D1", "position_m": 100.0},
            {"id": "D2", "position_m": 1150.0, "length_m": 100.0},
            {"id": "D3", "position_m": 2120.0},
            {"id": "D4", "position_m": 3200.0},
        ],
        "demand": {"warmup": 0, "periods": [{"duration_min": 5.0, "inflow_veh_h": 600.0}]},
    }
    data.update(changes)
    return data


@pytest.fixture(scope="module")
def topology() -> Topology:
    return topology_from_dict(_road())


@pytest.fixture(scope="module")
def net(topology: Topology, tmp_path_factory: pytest.TempPathFactory) -> sumolib.net.Net:
    path = build_network(topology, tmp_path_factory.mktemp("net"))
    return sumolib.net.readNet(str(path), withPrograms=True)


def _main_edges(net: sumolib.net.Net, topology: Topology) -> list[Any]:
    return [net.getEdge(e.id) for e in road_layout(topology).edges]


@pytest.mark.sumo
def test_a_position_in_the_topology_is_the_same_distance_along_sumo(
    net: sumolib.net.Net, topology: Topology
) -> None:
    along = 0.0
    for edge in _main_edges(net, topology):
        x, y = edge.getFromNode().getCoord()
        assert x == pytest.approx(along, abs=0.01)
        assert y == pytest.approx(0.0, abs=1e-9)
        for lane in edge.getLanes():
            assert lane.getLength() == pytest.approx(edge.getLength(), abs=0.01)
        along += edge.getLength()
    assert along == pytest.approx(topology.road.length_m, abs=0.01)
    assert net.getEdge(EXIT_EDGE_ID).getFromNode().getCoord()[0] == pytest.approx(along)


@pytest.mark.sumo
def test_a_node_at_every_section_boundary_and_no_edge_too_long(
    net: sumolib.net.Net, topology: Topology
) -> None:
    starts = {round(e.getFromNode().getCoord()[0], 2) for e in _main_edges(net, topology)}
    for section in topology.sections:
        assert round(section.start_m, 2) in starts
    assert all(e.getLength() <= MAX_EDGE_M + 0.01 for e in _main_edges(net, topology))


@pytest.mark.sumo
def test_lanes_per_section_plus_the_auxiliary_lanes(
    net: sumolib.net.Net, topology: Topology
) -> None:
    layout = road_layout(topology)
    for spec in layout.edges:
        middle = 0.5 * (spec.start_m + spec.end_m)
        extra = 1 if spec.aux else 0
        assert net.getEdge(spec.id).getLaneNumber() == topology.lanes_at(middle) + extra
    aux_length = {
        kind: sum(e.length_m for e in layout.edges if e.aux == kind) for kind in ("on", "off")
    }
    assert aux_length["on"] == pytest.approx(topology.on_ramps[0].length_m)
    assert aux_length["off"] == pytest.approx(topology.off_ramps[0].length_m)


def _outgoing(edge: Any) -> list[tuple[int, str, int]]:
    return sorted(
        (c.getFromLane().getIndex(), c.getTo().getID(), c.getToLane().getIndex())
        for conns in edge.getOutgoing().values()
        for c in conns
    )


@pytest.mark.sumo
def test_the_narrowing_drops_the_leftmost_lane(net: sumolib.net.Net, topology: Topology) -> None:
    layout = road_layout(topology)
    before = layout.edges[layout.edge_index_at(1199.0)]
    conns = _outgoing(net.getEdge(before.id))
    assert [c[0] for c in conns] == [0]  # lane 1 (the left one) has no way on: it ends
    widening = layout.edges[layout.edge_index_at(1499.0)]
    assert [c[2] for c in _outgoing(net.getEdge(widening.id))] == [0]  # new lanes start empty


@pytest.mark.sumo
def test_on_ramp_feeds_an_acceleration_lane_that_ends(
    net: sumolib.net.Net, topology: Topology
) -> None:
    layout = road_layout(topology)
    ramp = layout.on_ramps[0]
    first = layout.edges[layout.edge_index(ramp.main_edge)]
    assert first.start_m == pytest.approx(topology.on_ramps[0].position_m)
    assert _outgoing(net.getEdge(ramp.id)) == [(0, first.id, 0)]
    last = max((e for e in layout.edges if e.aux == "on"), key=lambda e: e.end_m)
    froms = [c[0] for c in _outgoing(net.getEdge(last.id))]
    assert 0 not in froms  # the acceleration lane has no way on
    assert froms == list(range(1, last.lanes))


@pytest.mark.sumo
def test_off_ramp_leaves_from_a_deceleration_lane(net: sumolib.net.Net, topology: Topology) -> None:
    layout = road_layout(topology)
    ramp = layout.off_ramps[0]
    last = layout.edges[layout.edge_index(ramp.main_edge)]
    assert last.end_m == pytest.approx(
        sum(topology.off_ramps[0].model_dump(include={"position_m", "length_m"}).values())
    )
    assert (0, ramp.id, 0) in _outgoing(net.getEdge(last.id))
    first = min((e for e in layout.edges if e.aux == "off"), key=lambda e: e.start_m)
    before = layout.edges[layout.edge_index(first.id) - 1]
    assert (0, first.id, 0) in _outgoing(net.getEdge(before.id))  # from the rightmost lane
    assert (0, first.id, 1) in _outgoing(net.getEdge(before.id))


@pytest.mark.sumo
def test_speed_limits_follow_the_sections(net: sumolib.net.Net, topology: Topology) -> None:
    fast = topology.vehicles.fast.vmax_km_h / 3.6
    for spec in road_layout(topology).edges:
        section = next(
            s for s in topology.sections if s.start_m <= 0.5 * (spec.start_m + spec.end_m) < s.end_m
        )
        expected = fast if section.speed_limit_km_h is None else section.speed_limit_km_h / 3.6
        assert net.getEdge(spec.id).getSpeed() == pytest.approx(expected, abs=0.01)


@pytest.mark.sumo
def test_detectors_cover_the_topology_stretch_on_every_lane(
    net: sumolib.net.Net, topology: Topology
) -> None:
    layout = road_layout(topology)
    starts = layout.edge_start_m()
    for plan, det in zip(detector_plans(topology, layout), topology.detectors, strict=True):
        length = topology.detector_length_m(det)
        covered: dict[float, int] = {}
        for area in plan.areas:
            lane = net.getLane(area.lane)
            begin = starts[lane.getEdge().getID()] + area.pos_m
            assert area.pos_m + area.length_m <= lane.getLength() + 1e-6
            covered[round(begin, 3)] = covered.get(round(begin, 3), 0) + 1
            assert det.position_m - 1e-6 <= begin < det.position_m + length
        pieces = {a.id.split("_l")[0]: a.length_m for a in plan.areas}
        assert sum(pieces.values()) == pytest.approx(length)
        lanes = net.getEdge(plan.loops[0][1].rsplit("_", 1)[0]).getLaneNumber()
        assert len(plan.loops) == lanes
        for _loop, lane_id, pos in plan.loops:
            edge = net.getLane(lane_id).getEdge().getID()
            assert starts[edge] + pos == pytest.approx(det.position_m)
    two_pieces = detector_plans(topology, layout)[1]  # D2 spans the 1200 m narrowing
    assert {a.lane.rsplit("_", 1)[0] for a in two_pieces.areas} == {
        layout.edges[layout.edge_index_at(1199.0)].id,
        layout.edges[layout.edge_index_at(1200.0)].id,
    }


@pytest.mark.sumo
def test_the_toll_gate_program_has_the_topology_capacity(
    net: sumolib.net.Net, topology: Topology
) -> None:
    assert topology.toll is not None
    tls = net.getTLS(TOLL_TLS_ID)
    (program,) = tls.getPrograms().values()
    phases = program.getPhases()
    cycle = sum(p.duration for p in phases)
    booths = topology.toll.booths
    greens = sum(1 for p in phases if p.state == "G" * booths)
    assert all(p.duration == 1 for p in phases if p.state in ("G" * booths, "y" * booths))
    assert booths * greens * 3600 / cycle == pytest.approx(topology.toll.capacity_veh_h, rel=1e-3)
    controlled = {(c[0].getID(), c[1].getID()) for c in tls.getConnections()}
    last = road_layout(topology).edges[-1].id
    assert controlled == {(f"{last}_{k}", f"{EXIT_EDGE_ID}_{k}") for k in range(booths)}


@pytest.mark.sumo
@settings(max_examples=60, deadline=None)
@given(capacity=st.floats(min_value=50.0, max_value=1800.0), booths=st.integers(1, 16))
def test_gate_capacity_matches_any_topology_capacity(capacity: float, booths: int) -> None:
    gate = toll_gate(capacity * booths, booths)
    assert gate.capacity_veh_h == pytest.approx(capacity * booths, rel=1e-3)
    assert sum(d for d, _state in gate.phases()) == gate.cycle_s
    assert sum(1 for _d, s in gate.phases() if s.startswith("G")) == gate.releases
    assert Fraction(gate.releases, gate.cycle_s) <= Fraction(1, 2)


def test_gate_refuses_more_than_one_release_per_two_seconds() -> None:
    with pytest.raises(TopologyError, match=r"toll\.capacity_veh_h: .*1800 veh/h per booth"):
        toll_gate(2000.0, 1)


@pytest.mark.sumo
def test_a_ramp_on_another_lane_is_refused_clearly(tmp_path: Path) -> None:
    data = _road()
    data["on_ramps"][0]["lane"] = 1
    with pytest.raises(TopologyError, match=r"on_ramps\[0\]\.lane: lane 1: .*set lane = 0"):
        build_network(topology_from_dict(data), tmp_path)
    assert not list(tmp_path.iterdir())


@pytest.mark.sumo
def test_overlapping_auxiliary_lanes_are_refused(tmp_path: Path) -> None:
    data = _road()
    data["off_ramps"][0]["position_m"] = 2150.0
    with pytest.raises(TopologyError, match=r"off_ramps\[0\]\.position_m: .*overlaps"):
        build_network(topology_from_dict(data), tmp_path)
    assert not list(tmp_path.iterdir())


@pytest.mark.sumo
def test_netconvert_failure_carries_its_own_message(tmp_path: Path) -> None:
    (tmp_path / "a.nod.xml").write_text("<nodes><node id='a' x='0' y='0'/></nodes>")
    (tmp_path / "a.edg.xml").write_text("<edges><edge id='e' from='a' to='nowhere'/></edges>")
    args = ["--node-files", "a.nod.xml", "--edge-files", "a.edg.xml", "-o", "a.net.xml"]
    with pytest.raises(SumoError, match=r"netconvert failed.*Error.*nowhere"):
        run_tool("netconvert", args, tmp_path)


@pytest.mark.sumo
def test_a_missing_sumo_program_is_a_clear_error() -> None:
    assert sumo_binary("netconvert").is_file()
    with pytest.raises(SumoError, match="SUMO cannot be found"):
        sumo_binary("no-such-sumo-tool")


def test_long_stretches_are_split_evenly(topology: Topology) -> None:
    layout = road_layout(topology, max_edge_m=250.0)
    assert max(e.length_m for e in layout.edges) <= 250.0 + 1e-9
    assert math.isclose(sum(e.length_m for e in layout.edges), topology.road.length_m)
