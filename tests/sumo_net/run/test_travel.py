"""The SUMO twin's trips (sumo_net/output/trips.py): every vehicle accounted for, none too fast."""

from __future__ import annotations

import json
import tomllib
from typing import TYPE_CHECKING

import numpy as np
import pytest
from roads import SMALL_TOLL_TOML

from mchca import topology_from_dict
from mchca.record.travel import TRAVEL_COLUMNS, free_flow_table, read_travel_times
from sumo_net import run_sumo_study

if TYPE_CHECKING:
    from pathlib import Path

TOPOLOGY = topology_from_dict(tomllib.loads(SMALL_TOLL_TOML))


@pytest.fixture(scope="module")
def sumo_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return run_sumo_study(TOPOLOGY, tmp_path_factory.mktemp("sumo") / "run", seed=3)


@pytest.mark.sumo
def test_inserted_vehicles_have_left_or_are_still_on_the_road(sumo_run: Path) -> None:
    meta = json.loads((sumo_run / "run.json").read_text())
    trips = read_travel_times(sumo_run / "travel_times.csv")
    assert list(trips.columns[: len(TRAVEL_COLUMNS)]) == list(TRAVEL_COLUMNS)
    assert meta["inserted"] == meta["exited"] + meta["present_at_end"]
    assert len(trips) == meta["exited"]  # a row for every vehicle that left
    assert trips["vehicle"].is_unique
    assert meta["travel"]["still_on_road"] == meta["present_at_end"]
    assert (trips["exit"] == "out").sum() == meta["exited_off_ramps"]
    entered = (trips["entry"] != "entrance").sum()
    assert entered <= meta["inserted_on_ramps"]
    counted = meta["travel"]["vehicles_counted"] + meta["travel"]["entered_during_warmup_exited"]
    assert counted == meta["exited"]


@pytest.mark.sumo
def test_no_vehicle_beats_its_free_flow_time_and_times_add_up(sumo_run: Path) -> None:
    trips = read_travel_times(sumo_run / "travel_times.csv")
    exited = trips["exit_min"] - trips["entry_min"]
    assert np.allclose(exited, trips["travel_time_min"], atol=1e-6)
    free = free_flow_table(TOPOLOGY)
    floor = np.array(
        [
            free[(t, e, x)]
            for t, e, x in zip(trips["type"], trips["entry"], trips["exit"], strict=True)
        ]
    )
    # One step of slack: SUMO counts whole steps from insertion to arrival.
    assert (trips["travel_time_min"].to_numpy() >= floor - 1.0 / 60.0).all()
    meta = json.loads((sumo_run / "run.json").read_text())
    schedule = trips[trips["entry_min"] >= 0]
    assert meta["travel"]["total_travel_time_veh_h"] == pytest.approx(
        schedule["travel_time_min"].sum() / 60.0
    )
    assert meta["travel"]["total_delay_veh_h"] >= 0.0
    assert len(meta["travel"]["periods"]) == len(TOPOLOGY.demand.periods)
