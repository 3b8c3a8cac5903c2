"""The CA's trips (kernel trip events -> mchca._travel): a lone vehicle's travel time, and
every inserted vehicle either left once or is still on the road."""

from __future__ import annotations

import tomllib

import numpy as np
from conftest import SMALL_TOLL_TOML

from mchca import ModelParams, RoadLayout, Simulation, topology_from_dict
from mchca._study import toll_q_out
from mchca._travel import ca_trips_from_events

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
