import re
import tomllib
from pathlib import Path

import pytest
from roads import SMALL_TOLL_TOML, write_topology

from mchca import Topology, TopologyError, load_topology, topology_from_dict
from mchca.topology.load import EXAMPLE_TOPOLOGY, apply_overrides, packaged_topology_path


def small() -> dict:
    return tomllib.loads(SMALL_TOLL_TOML)


def test_packaged_topologies_load():
    default = load_topology()
    assert default.road.length_m == 64000.0
    assert [d.id for d in default.detectors] == [f"D{i}" for i in range(1, 19)]
    assert sum(r.share for r in default.on_ramps) == pytest.approx(0.20)
    assert sum(r.share for r in default.off_ramps) == pytest.approx(0.05)
    example = load_topology(packaged_topology_path(EXAMPLE_TOPOLOGY))
    assert example.max_lanes == 1
    assert example.toll is not None


def test_derived_figures(small_toll_file: Path):
    topo = load_topology(small_toll_file)
    assert topo.cells == 400
    assert topo.lanes_at(100.0) == 2
    assert topo.lanes_at(2000.0) == 1
    assert topo.entry_lanes == 2
    assert topo.warmup_steps == 500
    assert topo.demand.duration_min == 20.0


def test_ten_l_warmup_is_ten_road_lengths():
    data = small()
    data["demand"]["warmup"] = "10L"
    assert topology_from_dict(data).warmup_steps == 4000


def test_hash_ignores_formatting_but_not_content(tmp_path: Path):
    a = load_topology(write_topology(tmp_path, SMALL_TOLL_TOML, "a.toml"))
    b = load_topology(write_topology(tmp_path, "# comment\n" + SMALL_TOLL_TOML, "b.toml"))
    c = load_topology(write_topology(tmp_path, SMALL_TOLL_TOML.replace("900.0", "901.0"), "c.toml"))
    assert a.sha256() == b.sha256()
    assert a.sha256() != c.sha256()


def _set(path: str, value):
    def change(data: dict) -> None:
        node = data
        parts = path.split(".")
        for part in parts[:-1]:
            node = node[int(part)] if isinstance(node, list) else node.setdefault(part, {})
        last = parts[-1]
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value

    return change


BAD = [
    ("unknown key", _set("road.lenght_m", 5.0), "road.lenght_m", "did you mean 'length_m'"),
    ("non-positive lanes", _set("sections.0.lanes", 0), "sections[0].lanes", "greater than"),
    ("non-positive length", _set("road.length_m", -1.0), "road.length_m", "greater than"),
    ("gap in the road", _set("sections.1.start_m", 1600.0), "sections[1].start_m", "gap"),
    ("overlapping sections", _set("sections.1.start_m", 1400.0), "sections[1].start_m", "overlaps"),
    ("road not covered", _set("road.length_m", 3100.0), "sections[2].end_m", "cover"),
    (
        "detector off the road",
        _set("detectors.1.position_m", 2990.0),
        "detectors[1].position_m",
        "off the road",
    ),
    ("duplicate detector", _set("detectors.1.id", "A"), "detectors[1].id", "duplicate"),
    (
        "demand beyond entry lanes",
        _set("demand.periods.1.inflow_veh_h", 7300.0),
        "demand.periods[1].inflow_veh_h",
        "entry lane",
    ),
    ("ramp on a missing lane", _set("on_ramps.0.lane", 2), "on_ramps[0].lane", "does not exist"),
    (
        "ramp past the road end",
        _set("off_ramps.0.position_m", 2950.0),
        "off_ramps[0].position_m",
        "past the road end",
    ),
    ("toll with no lanes", _set("toll.booths", 0), "toll.booths", "greater than"),
    ("toll booths and plaza disagree", _set("toll.booths", 3), "toll.booths", "plaza"),
    (
        "unknown option value",
        _set("model.update", "random"),
        "model.update",
        "'ordered' or 'parallel'",
    ),
    ("share above one", _set("on_ramps.0.share", 1.5), "on_ramps[0].share", "less than or equal"),
    ("empty schedule", _set("demand.periods", []), "demand.periods", "at least one entry"),
    ("negative warm-up", _set("demand.warmup", -3), "demand.warmup", "from 0 to"),
    (
        "speed limit below a cell",
        _set("sections.2.speed_limit_km_h", 10.0),
        "sections[2].speed_limit_km_h",
        "below one cell",
    ),
]


@pytest.mark.parametrize(("case", "change", "entry", "fragment"), BAD, ids=[b[0] for b in BAD])
def test_bad_entry_names_file_entry_and_fault(case, change, entry, fragment):
    data = small()
    change(data)
    with pytest.raises(TopologyError) as caught:
        topology_from_dict(data, "study.toml")
    err = caught.value
    assert err.source == "study.toml", case
    assert err.entry == entry, (case, str(err))
    assert fragment in err.message, (case, str(err))
    assert "\n" not in str(err)
    assert str(err).startswith(f"study.toml: {entry}: ")


def test_missing_and_unreadable_files(tmp_path: Path):
    with pytest.raises(TopologyError, match="no such file"):
        load_topology(tmp_path / "absent.toml")
    broken = write_topology(tmp_path, "[road\nlength_m = 1", "broken.toml")
    with pytest.raises(TopologyError, match="not valid TOML"):
        load_topology(broken)


def test_overrides_change_values_and_refuse_unknown_keys():
    data = small()
    changed = apply_overrides(
        data, {"model.R": "0.35", "demand.periods.0.inflow_veh_h": "1000"}, "x"
    )
    topo = topology_from_dict(changed)
    assert topo.model.R == 0.35
    assert topo.demand.periods[0].inflow_veh_h == 1000.0
    assert data["demand"]["periods"][0]["inflow_veh_h"] == 900.0  # the original is untouched
    with pytest.raises(TopologyError, match=r"unknown entry; did you mean 'R'"):
        apply_overrides(data, {"model.RR": "1"}, "x")
    with pytest.raises(TopologyError, match="no such list entry"):
        apply_overrides(data, {"demand.periods.9.inflow_veh_h": "1"}, "x")
    # an entry left to its default can still be set
    assert (
        topology_from_dict(
            apply_overrides(data, {"vehicles.slow_share": "0.5"}, "x")
        ).vehicles.slow_share
        == 0.5
    )


def test_topology_is_immutable(small_toll_file: Path):
    topo = load_topology(small_toll_file)
    with pytest.raises(Exception, match="frozen"):
        topo.road = None  # type: ignore[misc]
    assert isinstance(topo, Topology)


def test_the_documented_example_is_a_valid_topology():
    text = (Path(__file__).resolve().parents[3] / "docs" / "topology.md").read_text()
    block = re.search(r"```toml\n(.*?)```", text, re.DOTALL)
    assert block is not None
    topo = topology_from_dict(tomllib.loads(block.group(1)), "docs/topology.md")
    assert topo.toll is not None
    assert topo.toll.booths == topo.sections[-1].lanes
