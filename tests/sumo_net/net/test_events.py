"""Events in the SUMO twin (real SUMO runs): a lane closure builds a queue that clears,
limits and ramp closures act at their seconds, with no collision and no teleport."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
from roads import LONG_CLOSURE, long_closure_road

from comparison.analysis.align import align
from comparison.analysis.jams import detector_jams, find_queues, main_queue
from comparison.analysis.shockwave import MeasuredFront, queue_checks
from mchca import JamCriteria, read_run, topology_from_dict
from mchca.units import min_to_steps
from sumo_net import road_layout, run_sumo_study
from sumo_net.net.events import event_plan

if TYPE_CHECKING:
    from mchca import RunRecord, Topology

CLOSURE = LONG_CLOSURE


def closure_topology() -> Topology:
    """Two lanes, 5 km; the left lane closed at 4.0-4.2 km for 15 min under 3200 veh/h."""
    topology: Topology = long_closure_road(3200.0)
    return topology


@pytest.fixture(scope="module")
def closure_run(tmp_path_factory: pytest.TempPathFactory) -> RunRecord:
    out = tmp_path_factory.mktemp("sumo_closure") / "run"
    run_sumo_study(closure_topology(), out, seed=3)
    return read_run(out)


def test_the_network_is_split_at_the_closure_so_it_covers_exactly_its_range() -> None:
    layout = road_layout(closure_topology())
    starts = {e.start_m for e in layout.edges}
    ends = {e.end_m for e in layout.edges}
    assert CLOSURE["from_m"] in starts
    assert CLOSURE["to_m"] in ends
    plan = event_plan(closure_topology(), layout, schedule_start_s=300)
    closed = {e.id for e in layout.edges if e.start_m >= 4000.0 and e.end_m <= 4200.0}
    close, reopen = plan.lane_actions
    assert {lane.rsplit("_", 1)[0] for lane in close.lanes} == closed
    assert {lane.rsplit("_", 1)[1] for lane in close.lanes} == {"1"}
    assert (close.second, reopen.second) == (300 + min_to_steps(5.0), 300 + min_to_steps(20.0))


@pytest.mark.sumo
def test_the_closure_runs_without_collision_or_teleport(closure_run: RunRecord) -> None:
    extras = closure_run.metadata.extras
    assert extras["teleports"] == 0
    assert extras["collisions"] == 0
    assert closure_run.metadata.backlog_at_end == 0


@pytest.mark.sumo
def test_metadata_say_what_was_applied_when(closure_run: RunRecord) -> None:
    applied = closure_run.metadata.extras["events"]["applied"]
    start = closure_run.metadata.warmup_steps
    assert [(a["action"], a["second"] - start) for a in applied] == [
        ("close", min_to_steps(5.0)),
        ("open", min_to_steps(20.0)),
    ]
    # by the time the lane opens again, everyone has left it (merged or driven out)
    assert applied[1]["vehicles_on_them"] == 0


def _jams(record: RunRecord) -> tuple[Any, Any, MeasuredFront]:
    """Aligned table, jams and the main queue's tail (the one call into the front fit)."""
    aligned = align({"sumo": record.detectors})
    jams = detector_jams(aligned, "sumo", JamCriteria())
    queue = main_queue(find_queues(jams, aligned.interval_min))
    assert queue is not None
    tail = MeasuredFront.of_queue(queue)
    return aligned, jams, tail


@pytest.mark.sumo
def test_a_queue_forms_behind_the_closure_and_clears_after_it(closure_run: RunRecord) -> None:
    _, jams, fit = _jams(closure_run)
    downstream = jams[jams["position_m"] >= CLOSURE["from_m"]]
    assert downstream["onset_min"].isna().all()  # nothing jams past the closure
    chain = jams.set_index("detector").loc[list(fit.detectors)]
    assert len(chain) >= 4
    assert chain["position_m"].max() < CLOSURE["from_m"]
    assert (chain["onset_min"] >= CLOSURE["start_min"]).all()
    assert chain["dissolution_min"].notna().all()  # the whole queue clears
    # the head clears once the lane opens, not before
    head = chain.loc[chain["position_m"].idxmax()]
    assert CLOSURE["end_min"] - 1.0 <= head["dissolution_min"] <= CLOSURE["end_min"] + 3.0
    assert fit.speed_km_h > 0  # the tail moves upstream


@pytest.mark.sumo
def test_the_queue_tail_moves_as_shock_wave_theory_predicts(closure_run: RunRecord) -> None:
    aligned, jams, fit = _jams(closure_run)
    topology = closure_run.topology()
    assert topology is not None
    tail = queue_checks(
        aligned.table("sumo"), jams, fit, topology.lanes_at, interval_min=aligned.interval_min
    )[0]
    assert tail.wave == "queue tail"
    assert tail.before.density_veh_km_lane < tail.after.density_veh_km_lane
    assert tail.agrees, (tail.predicted_km_h, tail.measured_km_h, tail.combined_se_km_h)


def _ramp_topology() -> Topology:
    length = 3000.0
    data: dict[str, Any] = {
        "road": {"name": "ramps and limits", "length_m": length},
        "sections": [{"start_m": 0.0, "end_m": length, "lanes": 2}],
        "on_ramps": [{"id": "in", "position_m": 500.0, "share": 0.2}],
        "off_ramps": [{"id": "out", "position_m": 2200.0, "share": 0.2}],
        "detection": {"interval_s": 60.0},
        "detectors": [{"id": "L", "position_m": 1300.0}, {"id": "E", "position_m": 2700.0}],
        "demand": {"warmup": 0, "periods": [{"duration_min": 10.0, "inflow_veh_h": 1500.0}]},
        "events": [
            {"kind": "speed_limit", "from_m": 1000.0, "to_m": 1600.0, "speed_limit_km_h": 60.0}
            | {"start_min": 4.0, "end_min": 8.0},
            {"kind": "ramp_closure", "ramp": "in", "start_min": 0.0, "end_min": 10.0},
            {"kind": "ramp_closure", "ramp": "out", "start_min": 0.0, "end_min": 10.0},
        ],
    }
    return topology_from_dict(data, "ramps and limits")


@pytest.fixture(scope="module")
def ramp_run(tmp_path_factory: pytest.TempPathFactory) -> RunRecord:
    out = tmp_path_factory.mktemp("sumo_ramps") / "run"
    run_sumo_study(_ramp_topology(), out, seed=5)
    return read_run(out)


@pytest.mark.sumo
def test_closed_ramps_let_no_vehicle_on_or_off(ramp_run: RunRecord) -> None:
    meta = ramp_run.metadata
    events = meta.extras["events"]
    assert meta.extras["teleports"] == 0
    assert meta.extras["collisions"] == 0
    assert meta.inserted_on_ramps == 0
    assert events["removed_at_closed_on_ramps"] > 0
    assert meta.exited_off_ramps == 0
    assert events["rerouted_from_closed_off_ramps"] > 0
    # every vehicle that entered and left, left at the road end
    assert meta.exited_end == meta.inserted - meta.present_at_end


@pytest.mark.sumo
def test_a_temporary_limit_holds_speeds_down_only_while_it_lasts(ramp_run: RunRecord) -> None:
    table = ramp_run.detectors
    limited = table[table["detector"] == "L"].set_index("t_start_min")["speed_km_h"]
    during = limited.loc[5.0:7.0].to_numpy(dtype=float)  # a minute after it starts
    before = limited.loc[2.0:3.0].to_numpy(dtype=float)
    assert np.nanmax(during) <= 60.0 + 1e-6
    assert np.nanmin(before) > 60.0


def test_a_run_without_events_has_no_actions_and_fewer_edges() -> None:
    topology = _ramp_topology()
    plain = topology.model_copy(update={"events": ()})
    layout = road_layout(plain)
    assert event_plan(plain, layout, 0).actions == ()
    assert len(road_layout(topology).edges) > len(layout.edges)
