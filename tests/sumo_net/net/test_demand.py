"""The SUMO demand and vehicle types follow the topology: the schedule, the ramp shares,
the vehicle mix, and the CA's parameters (with R mapped onto each model's dawdling)."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from typing import TYPE_CHECKING, Any

import pandas as pd
import pytest

from mchca import OptionError, Topology, topology_from_dict
from sumo_net import (
    TwinTuning,
    dawdle_sigma,
    road_layout,
    run_sumo_study,
    vehicle_types,
    write_routes,
)

PERIODS = [(8.0, 700.0), (8.0, 1400.0), (4.0, 0.0)]
"""(minutes, veh/h) of the demand test: two free-flow periods, then an empty one."""

if TYPE_CHECKING:
    from pathlib import Path


def _free_road(**model: Any) -> dict[str, Any]:
    """1.6 km, two lanes, no toll: free flow; an on-ramp and an off-ramp."""
    return {
        "road": {"name": "demand test", "length_m": 1600.0},
        "sections": [{"start_m": 0.0, "end_m": 1600.0, "lanes": 2}],
        "on_ramps": [{"id": "in", "position_m": 300.0, "length_m": 150.0, "share": 0.1}],
        "off_ramps": [{"id": "out", "position_m": 900.0, "length_m": 150.0, "share": 0.2}],
        "detection": {"interval_s": 240.0},
        "detectors": [
            {"id": "entrance", "position_m": 20.0},
            {"id": "after_ramps", "position_m": 1300.0},
        ],
        "model": model,
        "demand": {
            "warmup": 0,
            "periods": [{"duration_min": m, "inflow_veh_h": q} for m, q in PERIODS],
        },
    }


@pytest.fixture(scope="module")
def topology() -> Topology:
    return topology_from_dict(_free_road())


@pytest.fixture(scope="module")
def run_dir(topology: Topology, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return run_sumo_study(topology, tmp_path_factory.mktemp("demand") / "run", seed=3)


def test_vehicle_types_copy_the_ca_vehicles(topology: Topology) -> None:
    types = vehicle_types(topology, "krauss")
    for name, ca in (("fast", topology.vehicles.fast), ("slow", topology.vehicles.slow)):
        vtype = types[name]
        assert vtype["length"] + vtype["minGap"] == pytest.approx(7.5)
        assert vtype["maxSpeed"] == pytest.approx(ca.vmax_km_h / 3.6)
        assert vtype["speedDev"] == 0.0
        assert vtype["speedFactor"] == 1.0
        assert vtype["tau"] == 1.0
        assert vtype["accel"] == pytest.approx(7.5)  # one cell per step per step
    assert types["slow"]["probability"] == pytest.approx(topology.vehicles.slow_share)
    assert types["fast"]["maxSpeed"] == pytest.approx(37.5)
    assert types["slow"]["maxSpeed"] == pytest.approx(22.5)


@pytest.mark.parametrize("R", [0.0, 0.2, 0.45])
def test_dawdling_mapping_from_r(R: float) -> None:
    # Krauss dawdles sigma * accel * U(0,1) every step; the CA one cell (= accel * 1 s)
    # with probability R. Equal mean slowdowns: sigma * accel / 2 = R * accel.
    sigma = dawdle_sigma(R, "krauss")
    assert sigma is not None
    assert sigma / 2 == pytest.approx(R)
    assert dawdle_sigma(R, "nasch") == pytest.approx(R)
    assert dawdle_sigma(R, "idm") is None
    assert dawdle_sigma(0.8, "krauss") == 1.0  # SUMO's sigma cannot exceed 1


def test_flows_cover_the_schedule_with_its_rates(topology: Topology, tmp_path: Path) -> None:
    layout = road_layout(topology)
    path = write_routes(topology, layout, tmp_path / "r.rou.xml", car_following="nasch")
    flows = ET.parse(path).getroot().findall("flow")
    rate: dict[tuple[int, int], float] = {}
    for flow in flows:
        key = (int(flow.get("begin", "")), int(flow.get("end", "")))
        rate[key] = rate.get(key, 0.0) + float(flow.get("probability", "")) * 3600
    t = 0
    for minutes, inflow in PERIODS:
        end = t + round(minutes * 60)
        if inflow > 0:
            ramp_share = sum(r.share for r in topology.on_ramps)
            assert rate[(t, end)] == pytest.approx(inflow * (1 + ramp_share))
        t = end
    routes = ET.parse(path).getroot().find("routeDistribution")
    assert routes is not None
    probabilities = {r.get("id"): float(r.get("probability", "")) for r in routes}
    assert probabilities["entrance_to_offramp_0"] == pytest.approx(0.2)
    assert sum(probabilities.values()) == pytest.approx(1.0)


def _binomial_sigma(
    topology: Topology, ramp_share: float, off_share: float = 0.0
) -> tuple[float, float]:
    """Mean and standard deviation of the vehicles the schedule asks for (Bernoulli
    trials every second on each entry lane, and on the ramp)."""
    mean = var = 0.0
    lanes = topology.entry_lanes
    for minutes, inflow in PERIODS:
        steps = minutes * 60
        for p, n in ((inflow / 3600 / lanes, lanes), (ramp_share * inflow / 3600, 1)):
            mean += n * steps * p * (1 - off_share)
            var += n * steps * p * (1 - p)
    return mean, math.sqrt(var)


@pytest.mark.sumo
def test_inserted_demand_matches_the_schedule(topology: Topology, run_dir: Path) -> None:
    info = json.loads((run_dir / "run.json").read_text())
    mean, sigma = _binomial_sigma(topology, topology.on_ramps[0].share)
    assert info["backlog_at_end"] == 0
    assert abs(info["inserted"] - mean) < 4 * sigma
    assert info["inserted"] == info["inserted_entrance"] + info["inserted_on_ramps"]
    assert info["present_at_end"] == 0  # the empty last period lets every vehicle out
    assert info["exited"] == info["inserted"]


@pytest.mark.sumo
def test_entrance_flow_per_period_matches_the_schedule(run_dir: Path) -> None:
    table = pd.read_csv(run_dir / "detectors.csv")
    at_entrance = table[table["detector"] == "entrance"]
    t = 0.0
    for minutes, inflow in PERIODS:
        rows = at_entrance[
            (at_entrance["t_start_min"] >= t) & (at_entrance["t_end_min"] <= t + minutes)
        ]
        count = float((rows["flow_veh_h"] * (rows["t_end_min"] - rows["t_start_min"]) / 60).sum())
        expected = inflow * minutes / 60
        p = inflow / 3600 / 2
        sigma = math.sqrt(2 * minutes * 60 * p * (1 - p))
        assert abs(count - expected) <= 4 * sigma + 2  # +2: vehicles in transit at the edges
        t += minutes


@pytest.mark.sumo
def test_off_ramp_takes_its_share(topology: Topology, run_dir: Path) -> None:
    info = json.loads((run_dir / "run.json").read_text())
    share = topology.off_ramps[0].share
    n = info["inserted_entrance"]
    sigma = math.sqrt(n * share * (1 - share))
    assert abs(info["exited_off_ramps"] - share * n) < 4 * sigma
    assert info["exited_end"] + info["exited_off_ramps"] == info["exited"]


@pytest.mark.sumo
def test_dropped_inflow_is_counted_not_queued(tmp_path: Path) -> None:
    data = _free_road(blocked_inflow="drop")
    data["sections"][0]["lanes"] = 1
    data["demand"]["periods"] = [{"duration_min": 5.0, "inflow_veh_h": 3600.0}]
    info_dir = run_sumo_study(topology_from_dict(data), tmp_path / "drop")
    info = json.loads((info_dir / "run.json").read_text())
    assert info["backlog_at_end"] <= 2  # at most the last step's vehicle of each flow
    assert info["dropped"] > 0
    assert info["dropped"] + info["inserted"] > 0.9 * 3600 * 5 / 60


def test_unknown_car_following_model_is_refused(topology: Topology, tmp_path: Path) -> None:
    with pytest.raises(OptionError, match="krauss, nasch, idm"):
        write_routes(topology, road_layout(topology), tmp_path / "r.xml", car_following="wiedemann")


def test_tuning_replaces_tau_and_adds_vehicle_type_attributes(topology: Topology) -> None:
    tuning = TwinTuning(step_length_s=0.5, tau_s=0.7, vtype=(("lcAssertive", 1.5),))
    literal = vehicle_types(topology, "krauss")
    tuned = vehicle_types(topology, "krauss", tuning)
    for name in ("fast", "slow"):
        assert tuned[name]["tau"] == 0.7
        assert tuned[name]["lcAssertive"] == 1.5
        # Krauss's dawdling per step follows the step: the same mean slowdown per second.
        assert tuned[name]["sigma"] == pytest.approx(min(1.0, 2 * topology.model.R / 0.5))
        changed = ("tau", "lcAssertive", "sigma")
        rest = {k: v for k, v in tuned[name].items() if k not in changed}
        assert rest == {k: v for k, v in literal[name].items() if k not in changed}


@pytest.mark.sumo
def test_half_second_step_inserts_the_same_demand(
    topology: Topology, run_dir: Path, tmp_path: Path
) -> None:
    """SUMO's flow probability is per second: the same files give the same veh/h at 0.5 s."""
    run = run_sumo_study(topology, tmp_path / "half", seed=3, tuning=TwinTuning(0.5, 0.5))
    info = json.loads((run / "run.json").read_text())
    mean, sigma = _binomial_sigma(topology, topology.on_ramps[0].share)
    assert info["step_length_s"] == 0.5
    assert abs(info["inserted"] - mean) < 4 * sigma
    assert info["exited"] == info["inserted"]
    assert info["collisions"] == info["teleports"] == 0
    # vehicle_updates stay vehicle-seconds (counted once per second, not per step): per
    # vehicle about what the 1 s run counts (free flow, same road).
    whole = json.loads((run_dir / "run.json").read_text())
    per_vehicle = info["vehicle_updates"] / info["inserted"]
    assert per_vehicle == pytest.approx(whole["vehicle_updates"] / whole["inserted"], rel=0.15)
