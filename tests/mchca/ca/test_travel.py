"""The CA's trips (kernel trip events -> mchca.record.travel): a lone vehicle's travel time,
every inserted vehicle either left once or is still on the road, and the run directory's
travel_times.csv and run.json travel figures."""

from __future__ import annotations

import shutil
import tomllib
from typing import TYPE_CHECKING

import numpy as np
import pytest
from roads import SMALL_TOLL_TOML

from mchca import ModelParams, RoadLayout, Simulation, read_run, run_study, topology_from_dict
from mchca.ca.study import toll_q_out
from mchca.errors import RunDirError
from mchca.record.travel import (
    TRAVEL_COLUMNS,
    TRAVEL_CSV,
    ca_trips_from_events,
    free_flow_table,
    read_travel_times,
)

if TYPE_CHECKING:
    from pathlib import Path

TOPOLOGY = topology_from_dict(tomllib.loads(SMALL_TOLL_TOML))


def test_a_lone_vehicle_takes_between_l_over_vmax_and_l_over_vmax_minus_one() -> None:
    cells, vmax = 2000, 5
    params = ModelParams(vmax=(vmax, 3), alpha=(0.75, 0.75), R=0.3, slow_share=0.0)
    for seed in range(5):
        sim = Simulation(RoadLayout.uniform(cells, 1), params, seed)
        sim.advance(1, q_in=1.0)  # one vehicle into the entrance's mini-system
        sim.advance(2 * cells // (vmax - 1), q_in=0.0)
        events = sim.trip_events()
        assert events.shape[0] == 2  # entered once, left once
        entry, leave = events[events[:, 0] == 0][0], events[events[:, 0] == 1][0]
        steps = leave[2] - entry[2]
        # It enters within its first vmax cells and leaves from the last vmax - 1 cells;
        # it moves at vmax or vmax - 1 every step once on the road.
        assert cells / vmax - 1 <= steps <= cells / (vmax - 1) + 1


def test_every_inserted_vehicle_left_once_or_is_still_on_the_road() -> None:
    layout = RoadLayout.from_topology(TOPOLOGY)
    params = ModelParams.from_topology(TOPOLOGY)
    sim = Simulation(layout, params, 4, q_out=toll_q_out(TOPOLOGY, params, layout))
    q_on, q_off = np.array([0.05]), np.array([0.02])
    warmup, steps = 300, 1200
    sim.advance(warmup, q_in=0.25, q_on=q_on, q_off=q_off)
    sim.advance(steps, q_in=0.25, q_on=q_on, q_off=q_off)
    events = sim.trip_events()
    entries, exits = events[events[:, 0] == 0], events[events[:, 0] == 1]
    inserted = sim.counter("INSERTED_ENTRANCE") + sim.counter("INSERTED_RAMPS")
    exited = sim.counter("EXITED_END") + sim.counter("EXITED_RAMPS")
    assert entries.shape[0] == inserted
    assert exits.shape[0] == exited
    assert inserted == exited + sim.present
    assert len(set(entries[:, 1])) == inserted  # each vehicle enters once
    assert set(exits[:, 1]) <= set(entries[:, 1])
    on_road = set(sim.vehicles()["id"])
    assert on_road == set(entries[:, 1]) - set(exits[:, 1])
    assert (exits[:, 3] == 1).sum() == sim.counter("EXITED_RAMPS")
    trips = ca_trips_from_events(
        events, schedule_start_step=warmup, end_step=warmup + steps, topology=TOPOLOGY
    )
    left = np.isfinite(trips["exit_min"].to_numpy())
    assert left.sum() == exited
    assert (~left).sum() == sim.present
    assert (trips["travel_time_min"] > 0).all()
    assert set(trips.loc[left, "exit"]) <= {"end", "out"}
    assert set(trips["entry"]) <= {"entrance", "in"}


@pytest.fixture(scope="module")
def ca_run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return run_study(TOPOLOGY, seed=5).write(tmp_path_factory.mktemp("ca") / "run")


def test_a_ca_run_directory_has_a_travel_row_for_every_vehicle_that_left(
    ca_run_dir: Path,
) -> None:
    out = ca_run_dir
    meta = read_run(out).metadata
    trips = read_travel_times(out / TRAVEL_CSV)
    assert list(trips.columns[: len(TRAVEL_COLUMNS)]) == list(TRAVEL_COLUMNS)
    assert meta.inserted == meta.exited + meta.present_at_end
    assert len(trips) == meta.exited  # a row for every vehicle that left
    assert trips["vehicle"].is_unique
    assert (trips["exit"] == "out").sum() == meta.exited_off_ramps
    assert (trips["entry"] == "in").sum() <= meta.inserted_on_ramps
    travel = meta["travel"]
    assert travel["still_on_road"] == meta.present_at_end
    assert travel["vehicles_counted"] + travel["entered_during_warmup_exited"] == meta.exited
    scheduled = trips[trips["entry_min"] >= 0]
    assert travel["total_travel_time_veh_h"] == pytest.approx(
        scheduled["travel_time_min"].sum() / 60.0
    )
    assert np.allclose(trips["exit_min"] - trips["entry_min"], trips["travel_time_min"])
    # nobody beats its free-flow time (one step of slack: entry and exit mid-cell)
    free = free_flow_table(TOPOLOGY)
    floor = [free[key] for key in zip(trips["type"], trips["entry"], trips["exit"], strict=True)]
    assert (trips["travel_time_min"].to_numpy() >= np.array(floor) - 1.0 / 60.0).all()
    assert travel["total_delay_veh_h"] >= 0.0
    assert [p["period"] for p in travel["periods"]] == [1, 2]
    assert travel["longest_queue_km"] >= 0.0
    back = read_run(out).tables[TRAVEL_CSV]
    assert len(back) == len(trips)


def test_a_missing_or_altered_travel_table_makes_the_run_directory_unreadable(
    ca_run_dir: Path, tmp_path: Path
) -> None:
    damaged = shutil.copytree(ca_run_dir, tmp_path / "damaged")
    with (damaged / TRAVEL_CSV).open("a") as table:
        table.write("1,fast,entrance,0,1,1,end\n")
    with pytest.raises(RunDirError, match=r"travel_times\.csv: damaged"):
        read_run(damaged)
    (damaged / TRAVEL_CSV).unlink()
    with pytest.raises(RunDirError, match=r"travel_times\.csv: missing"):
        read_run(damaged)
