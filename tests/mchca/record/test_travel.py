"""Travel time, delay and queues from a trip table (mchca/record/travel.py), checked by hand."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pandas as pd
import pytest
from roads import SMALL_TOLL_TOML

from mchca import topology_from_dict
from mchca.record.travel import (
    QUEUE_MIN_KM,
    TRIP_COLUMNS,
    ca_trip_columns,
    ca_trips,
    delays_min,
    free_flow_min,
    queue_metrics,
    read_travel_times,
    travel_metrics,
    travel_times_columns,
    travel_times_table,
    write_travel_times,
)

TOPOLOGY = topology_from_dict(tomllib.loads(SMALL_TOLL_TOML))


def test_free_flow_time_is_length_over_speed_section_by_section() -> None:
    # 0-2700 m at 135 km/h (5 cells/s), 2700-3000 m under the 81 km/h limit (3 cells/s).
    fast = (2700.0 / (5 * 7.5) + 300.0 / (3 * 7.5)) / 60.0
    assert free_flow_min(TOPOLOGY, "fast", 0.0, 3000.0) == pytest.approx(fast)
    # Slow vehicles (81 km/h) never feel the limit.
    assert free_flow_min(TOPOLOGY, "slow", 0.0, 3000.0) == pytest.approx(3000.0 / 22.5 / 60.0)
    # From the on-ramp (600 m) to the end, and up to the off-ramp (300 m).
    assert free_flow_min(TOPOLOGY, "fast", 600.0, 3000.0) == pytest.approx(
        fast - 600.0 / 37.5 / 60.0
    )
    assert free_flow_min(TOPOLOGY, "slow", 0.0, 300.0) == pytest.approx(300.0 / 22.5 / 60.0)


def _trips(rows: list[tuple[object, ...]]) -> pd.DataFrame:
    return pd.DataFrame(rows, columns=list(TRIP_COLUMNS))


def test_totals_count_the_schedule_and_keep_vehicles_on_the_road_apart() -> None:
    free_slow = free_flow_min(TOPOLOGY, "slow", 0.0, 3000.0)
    trips = _trips(
        [
            ("a", "slow", "entrance", -1.0, 2.0, 3.0, "end"),  # entered in the warm-up
            ("b", "slow", "entrance", 0.5, 0.5 + free_slow, free_slow, "end"),  # no delay
            ("c", "slow", "entrance", 12.0, 12.0 + free_slow + 6.0, free_slow + 6.0, "end"),
            ("d", "fast", "in", 15.0, math.nan, 5.0, ""),  # still on the road at 20 min
        ]
    )
    metrics = travel_metrics(trips, TOPOLOGY)
    assert metrics["vehicles_exited"] == 3
    assert metrics["vehicles_counted"] == 2
    assert metrics["entered_during_warmup_exited"] == 1
    assert metrics["still_on_road"] == 1
    assert metrics["still_on_road_time_veh_h"] == pytest.approx(5.0 / 60.0)
    assert metrics["total_travel_time_veh_h"] == pytest.approx((2 * free_slow + 6.0) / 60.0)
    assert metrics["total_delay_veh_h"] == pytest.approx(6.0 / 60.0)
    first, second = metrics["periods"]
    assert (first["entered"], first["exited"], second["entered"], second["exited"]) == (1, 1, 2, 1)
    assert first["mean_delay_min"] == pytest.approx(0.0, abs=1e-12)
    assert second["mean_travel_time_min"] == pytest.approx(free_slow + 6.0)
    assert np.isnan(delays_min(trips, TOPOLOGY).iloc[3])


def test_queues_are_runs_of_jammed_bins_and_short_ones_do_not_make_a_jam() -> None:
    position = np.arange(30) * 100.0
    speed = np.full((10, 30), 100.0)
    density = np.full((10, 30), 10.0)
    speed[2:6, 10:17] = 10.0  # 0.7 km slow for 4 min
    density[7, 20:23] = 80.0  # 0.3 km dense for 1 min: shorter than a jam
    speed[8, 5] = np.nan  # an empty bin is free
    result = queue_metrics(
        {
            "position_m": position,
            "t_start_min": np.arange(10.0),
            "density_veh_km_lane": density,
            "speed_km_h": speed,
        }
    )
    assert result["longest_queue_km"] == pytest.approx(0.7)
    assert 0.3 < QUEUE_MIN_KM <= 0.7
    assert result["jam_duration_min"] == pytest.approx(4.0)


def test_ca_trip_interface_turns_vehicle_arrays_into_the_table(tmp_path: object) -> None:
    table = ca_trips(
        vehicle_type=np.array([0, 1, 0, 0]),
        entry_point=np.array([0, 1, 0, -1]),  # id 3 never used
        entry_step=np.array([-60, 30, 600, 0]),
        exit_point=np.array([0, 0, -1, -1]),
        exit_step=np.array([120, 300, -1, -1]),
        end_step=1200,
        topology=TOPOLOGY,
    )
    assert list(table["vehicle"]) == ["0", "1", "2"]
    assert list(table["entry"]) == ["entrance", "in", "entrance"]
    assert list(table["type"]) == ["fast", "slow", "fast"]
    assert table["travel_time_min"].tolist() == pytest.approx([3.0, 4.5, 10.0])
    assert np.isnan(table["exit_min"].iloc[2])
    path = tmp_path / "travel_times.csv"  # type: ignore[operator]
    write_travel_times(table, path)
    written = read_travel_times(path)
    assert len(written) == 2  # only the vehicles that left
    assert list(written.columns[:6]) == [
        "vehicle",
        "type",
        "entry",
        "entry_min",
        "exit_min",
        "travel_time_min",
    ]


def test_trip_columns_give_the_travel_table_and_figures_the_dataframe_gives() -> None:
    # 30 vehicles leaving in 7 distinct seconds: ties in exit time are ordered by the id as
    # text ("10" before "9"), as pandas' stable sort orders them; five stay on the road.
    rng = np.random.default_rng(3)
    ids = 30
    exit_step = rng.integers(300, 307, size=ids)
    exit_step[rng.choice(ids, 5, replace=False)] = -1
    columns = ca_trip_columns(
        vehicle_type=rng.integers(0, 2, size=ids),
        entry_point=rng.integers(0, 2, size=ids),
        entry_step=rng.integers(-100, 200, size=ids),
        exit_point=np.where(exit_step >= 0, 0, -1),
        exit_step=exit_step,
        end_step=1200,
        topology=TOPOLOGY,
    )
    frame = pd.DataFrame(columns)
    table = pd.DataFrame(travel_times_columns(columns))
    left = frame[np.isfinite(frame["exit_min"])]
    by_pandas = left.sort_values(["exit_min", "vehicle"], kind="stable")
    pd.testing.assert_frame_equal(
        table, by_pandas.loc[:, list(TRIP_COLUMNS)].reset_index(drop=True)
    )
    pd.testing.assert_frame_equal(table, travel_times_table(frame))
    assert len(table) == ids - 5
    assert travel_metrics(columns, TOPOLOGY) == travel_metrics(frame, TOPOLOGY)
