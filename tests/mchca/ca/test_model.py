"""Open-road dynamics: invariants checked every step, lane-change rules, ramps, detectors."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from roads import SMALL_TOLL_TOML

from mchca import ModelParams, RoadLayout, Simulation, topology_from_dict
from mchca.ca.study import toll_q_out

PAPER = ModelParams(vmax=(5, 3), alpha=(0.75, 0.75), R=0.2, slow_share=0.2)


def small_sim(seed: int = 1, **model: object) -> tuple[Simulation, dict]:
    data = tomllib.loads(SMALL_TOLL_TOML)
    data.setdefault("model", {}).update(model)
    topo = topology_from_dict(data)
    layout = RoadLayout.from_topology(topo)
    params = ModelParams.from_topology(topo)
    sim = Simulation(layout, params, seed, q_out=toll_q_out(topo, params, layout))
    return sim, {"topology": topo}


def assert_invariants(sim: Simulation) -> None:
    """No two vehicles in one cell, every vehicle on a cell that exists, no vehicle lost."""
    veh = sim.vehicles()
    cells = sim.layout.cells
    assert np.all((veh["x"] >= 0) & (veh["x"] < cells))
    key = veh["lane"] * cells + veh["x"]
    assert np.unique(key).size == key.size, "two vehicles share a cell"
    assert np.unique(veh["id"]).size == veh["id"].size
    lane_ok = sim.layout.lane_ok()
    assert np.all(lane_ok[veh["lane"], veh["x"]] == 1), "vehicle on a missing lane or lane end"
    assert np.all((veh["v"] >= 0) & (veh["v"] <= np.array(sim.params.vmax)[veh["type"]]))
    c = sim.counter
    inserted = c("INSERTED_ENTRANCE") + c("INSERTED_RAMPS")
    exited = c("EXITED_END") + c("EXITED_RAMPS")
    assert inserted + c("PLACED") == exited + sim.present
    arrived = c("ARRIVED_ENTRANCE") + c("ARRIVED_RAMPS")
    dropped = c("DROPPED_ENTRANCE") + c("DROPPED_RAMPS")
    backlog = int(sim.entry_backlog.sum() + sim.on_backlog.sum())
    assert arrived == inserted + dropped + backlog
    if sim.params.blocked_inflow == "queue":
        assert dropped == 0


@pytest.mark.slow
@pytest.mark.parametrize("update", ["ordered", "parallel"])
@pytest.mark.parametrize("blocked_inflow", ["queue", "drop"])
def test_conservation_and_one_vehicle_per_cell_every_step(update, blocked_inflow):
    sim, _ = small_sim(seed=4, update=update, blocked_inflow=blocked_inflow)
    q_on = np.array([0.08])
    q_off = np.array([0.03])
    for step in range(1500):
        q_in = 0.6 if step < 900 else 0.2  # over capacity first: queues, backlog, drops
        sim.advance(1, q_in=q_in, q_on=q_on, q_off=q_off)
        assert_invariants(sim)
    assert sim.counter("EXITED_END") > 100
    assert sim.counter("INSERTED_RAMPS") > 20
    assert sim.counter("EXITED_RAMPS") > 10
    assert sim.counter("CHANGES_LEFT") > 0
    assert sim.counter("CHANGES_RIGHT") > 0
    if blocked_inflow == "drop":
        assert sim.counter("DROPPED_ENTRANCE") > 0
    else:
        assert sim.counter("DROPPED_ENTRANCE") == 0


def test_lane_changes_only_into_empty_cells_of_existing_lanes():
    sim, _ = small_sim(seed=8)
    lane_ok = sim.layout.lane_ok()
    changes = 0
    for _ in range(800):
        before = sim.vehicles()
        occupied = set(zip(before["lane"].tolist(), before["x"].tolist(), strict=True))
        sim.lane_change_substep()
        after = sim.vehicles()
        order_b = np.argsort(before["id"])
        order_a = np.argsort(after["id"])
        assert np.array_equal(before["id"][order_b], after["id"][order_a])
        assert np.array_equal(before["x"][order_b], after["x"][order_a]), "moved in sub-step 1"
        lane_b = before["lane"][order_b]
        lane_a = after["lane"][order_a]
        assert np.all(np.abs(lane_a - lane_b) <= 1)
        moved = lane_a != lane_b
        for lane, x in zip(lane_a[moved], after["x"][order_a][moved], strict=True):
            assert (int(lane), int(x)) not in occupied
            assert lane_ok[lane, x] == 1
        changes += int(moved.sum())
        sim.advance(1, q_in=0.45, q_on=np.array([0.08]), q_off=np.array([0.03]), lane_changes=False)
    assert changes > 50


def test_most_vehicles_drive_in_the_right_lane_at_low_density():
    sim = Simulation(RoadLayout.uniform(2000, 3), PAPER, 3)
    shares = np.zeros(3)
    sim.advance(3000, q_in=0.04)
    for _ in range(50):
        sim.advance(40, q_in=0.04)
        veh = sim.vehicles()
        far = veh["x"] > 1000  # away from the entrance, where all lanes are fed
        shares += np.bincount(veh["lane"][far], minlength=3)
    shares /= shares.sum()
    assert shares[0] > 0.6
    assert shares[0] > shares[1] > shares[2]


def _passing_violations(sim: Simulation, steps: int, q_in: float, ban_min: int) -> int:
    violations = 0
    for _ in range(steps):
        sim.lane_change_substep()
        s1 = sim.vehicles()
        sim.advance(1, q_in=q_in, lane_changes=False)
        s2 = sim.vehicles()
        new_x = dict(zip(s2["id"].tolist(), s2["x"].tolist(), strict=True))
        new_v = dict(zip(s2["id"].tolist(), s2["v"].tolist(), strict=True))
        for lane in range(sim.layout.lanes - 1):
            mine = s1["lane"] == lane
            left = s1["lane"] == lane + 1
            left_x = s1["x"][left]
            left_id = s1["id"][left]
            order = np.argsort(left_x)
            left_x, left_id = left_x[order], left_id[order]
            for vid, x in zip(s1["id"][mine].tolist(), s1["x"][mine].tolist(), strict=True):
                k = np.searchsorted(left_x, x, side="left")  # nearest at or ahead of x
                if k == left_x.size or vid not in new_x:
                    continue
                other = int(left_id[k])
                if other in new_x and new_v[other] >= ban_min and new_x[vid] > new_x[other]:
                    violations += 1
    return violations


@pytest.mark.slow
@pytest.mark.parametrize("ban", [True, False])
def test_overtaking_ban_stops_passing_on_the_right(ban):
    params = ModelParams(vmax=(5, 3), alpha=(0.75, 0.75), R=0.2, slow_share=0.5, overtaking_ban=ban)
    sim = Simulation(RoadLayout.uniform(600, 2), params, 12)
    sim.advance(500, q_in=0.25)
    violations = _passing_violations(sim, 600, 0.25, params.ban_min_speed)
    if ban:
        assert violations == 0
        assert sim.counter("BAN_INTERVENTIONS") > 0
    else:
        assert violations > 0  # the check can fail: without the ban vehicles pass right


def test_nobody_passes_a_lane_end_and_traffic_still_merges():
    lanes = np.array([3] * 300 + [2] * 200 + [3] * 100, np.int64)
    layout = RoadLayout(cells=600, lane_count=lanes, vlimit=np.full(600, 99, np.int64))
    sim = Simulation(layout, PAPER, 21)
    obstacle = 299  # last cell of lane 2 before the narrowing
    for _ in range(1500):
        sim.advance(1, q_in=0.3)
        veh = sim.vehicles()
        in_lane2 = veh["lane"] == 2
        assert not np.any(in_lane2 & (veh["x"] >= obstacle) & (veh["x"] < 500))
    assert sim.counter("EXITED_END") > 500
    assert sim.counter("CHANGES_RIGHT") > 100


def test_ramps_add_and_remove_their_share():
    layout = RoadLayout(
        cells=400,
        lane_count=np.full(400, 1, np.int64),
        vlimit=np.full(400, 99, np.int64),
        on_ramps=np.array([[0, 250, 270]]),
        off_ramps=np.array([[0, 100, 120]]),
    )
    sim = Simulation(layout, PAPER, 5)
    steps, q_in, q_on, q_off = 20_000, 0.25, 0.05, 0.02
    sim.advance(steps, q_in=q_in, q_on=np.array([q_on]), q_off=np.array([q_off]))
    # Binomial counts: mean n q, sd sqrt(n q (1 - q)); 4.5 sd covers chance
    for count, q in (
        (sim.counter("ARRIVED_RAMPS"), q_on),
        (sim.counter("EXITED_RAMPS") + sim.counter("OFFRAMP_MISSED"), q_off),
    ):
        assert abs(count - steps * q) < 4.5 * np.sqrt(steps * q * (1 - q))
    # queued ramp demand all got in (free flow): inserted = arrived - what still waits
    assert sim.counter("INSERTED_RAMPS") == sim.counter("ARRIVED_RAMPS") - sim.on_backlog[0]
    assert sim.on_backlog[0] <= 3


@pytest.mark.slow
def test_detector_counts_every_vehicle_that_crossed_it():
    sim, _ = small_sim(seed=6)
    starts = sim.layout.detector_start
    tracked: dict[int, int] = {}
    crossed = np.zeros(starts.size, np.int64)
    occupancy = np.zeros(starts.size, np.int64)
    cells = sim.layout.detector_cells
    for _ in range(1200):
        sim.advance(1, q_in=0.3, q_on=np.array([0.05]), q_off=np.array([0.02]))
        veh = sim.vehicles()
        now = dict(zip(veh["id"].tolist(), veh["x"].tolist(), strict=True))
        for vid, x in now.items():
            # a new vehicle came from the mini-system (x < 0), unless it first shows up
            # beyond what one step from there reaches: then it came in by the on-ramp
            before = tracked.get(vid, -10 if x <= sim.params.vmax_all else x)
            crossed += (before < starts) & (starts <= x)
        for d, (s, c) in enumerate(zip(starts, cells, strict=True)):
            occupancy[d] += int(((veh["x"] >= s) & (veh["x"] < s + c)).sum())
        tracked = now
    assert np.array_equal(sim.det_crossings, crossed)
    assert np.array_equal(sim.det_occupancy, occupancy)
    assert crossed.min() > 50


@pytest.mark.slow
@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    lanes=st.lists(st.integers(1, 3), min_size=1, max_size=4),
    section_cells=st.integers(15, 60),
    q_in=st.floats(0.05, 0.9),
    update=st.sampled_from(["ordered", "parallel"]),
    ban=st.booleans(),
    q_out=st.floats(0.0, 0.9),
    seed=st.integers(0, 2**31),
)
def test_random_small_roads_keep_every_invariant(
    lanes, section_cells, q_in, update, ban, q_out, seed
):
    lane_count = np.repeat(np.array(lanes, np.int64), section_cells)
    layout = RoadLayout(
        cells=lane_count.size, lane_count=lane_count, vlimit=np.full(lane_count.size, 99, np.int64)
    )
    params = ModelParams(
        vmax=(5, 3), alpha=(0.6, 0.9), R=0.3, slow_share=0.3, update=update, overtaking_ban=ban
    )
    sim = Simulation(layout, params, seed, q_out=q_out)
    for _ in range(150):
        sim.advance(1, q_in=q_in)
        assert_invariants(sim)


def test_placed_vehicles_move_and_keep_their_order():
    sim = Simulation(RoadLayout.uniform(300, 2), PAPER, 17)
    sim.place(0, np.array([10, 50, 30]), np.array([2, 5, 3]), np.array([0, 0, 1]))
    with pytest.raises(ValueError, match="empty lane"):
        sim.place(0, np.array([5]), np.array([0]), np.array([0]))
    ids = sorted(sim.vehicles()["id"].tolist())
    sim.advance(5, q_in=0.0)
    assert_invariants(sim)
    assert sorted(sim.vehicles()["id"].tolist()) == ids  # nobody left or came in 5 steps
    assert sim.vehicles()["x"].min() > 10


@pytest.mark.parametrize(
    ("x", "v", "vtype"), [(-1, 0, 0), (300, 0, 0), (10, 6, 0), (10, -1, 0), (10, 0, 2)]
)
def test_placing_off_the_road_or_beyond_the_speeds_and_types_is_refused(x, v, vtype):
    sim = Simulation(RoadLayout.uniform(300, 2), PAPER, 17)
    with pytest.raises(ValueError, match="cells on the road"):
        sim.place(1, np.array([10, x]), np.array([0, v]), np.array([0, vtype]))
    assert sim.present == 0
