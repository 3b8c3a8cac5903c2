"""Jam onset, dissolution, censoring, queues and front speeds recover what synthetic tables
were built with."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import pytest
from synthetic import FREE_DENSITY, FREE_SPEED, jam_onset_min, queue_table

from comparison import JamCriteria, align, detector_jams, find_queues, main_queue
from comparison.analysis.align import check_table
from comparison.analysis.jams import first_run, fit_front
from mchca import OptionError

if TYPE_CHECKING:
    import pandas as pd

BOTTLENECK_M = 63_000.0


def _jams(table, criteria=None):
    aligned = align({"s": check_table(table, "synthetic")})
    return aligned, detector_jams(aligned, "s", criteria or JamCriteria())


def test_onsets_on_interval_boundaries_are_recovered_exactly():
    # 12 km/h = 200 m/min: one detector per km, so the front crosses one every 5 min.
    positions = {f"D{i}": 55_000.0 + 1000.0 * i for i in range(9)}  # 55 .. 63 km
    table = queue_table(
        positions, bottleneck_m=BOTTLENECK_M, onset_min=135.0, front_speed_km_h=12.0
    )
    _, jams = _jams(table)
    for row in jams.itertuples():
        expected = 135.0 + (BOTTLENECK_M - row.position_m) / 200.0
        assert row.onset_min == pytest.approx(expected)
        assert math.isnan(row.dissolution_min)


def test_detector_downstream_of_the_bottleneck_never_jams():
    positions = {"up": 62_000.0, "down": 63_500.0}
    table = queue_table(
        positions, bottleneck_m=BOTTLENECK_M, onset_min=100.0, front_speed_km_h=12.0
    )
    _, jams = _jams(table)
    assert jams.set_index("detector").loc["up", "onset_min"] == pytest.approx(105.0)
    assert math.isnan(jams.set_index("detector").loc["down", "onset_min"])
    assert jams.set_index("detector").loc["down", "jammed_min"] == 0.0


def test_dissolution_is_the_first_free_interval_after_the_jam():
    positions = {"a": 60_000.0, "b": 62_000.0}
    table = queue_table(
        positions,
        bottleneck_m=BOTTLENECK_M,
        onset_min=120.0,
        front_speed_km_h=12.0,
        dissolve_min=250.0,
    )
    _, jams = _jams(table)
    assert list(jams["dissolution_min"]) == [250.0, 250.0]
    # a jams from 135 min, b from 125 min, both until 250 min
    assert list(jams["jammed_min"]) == [115.0, 125.0]


def _free_one_detector_hour() -> pd.DataFrame:
    """One detector, one hour, never reached by the queue (its onset is at infinity)."""
    return queue_table(
        {"a": 1000.0},
        bottleneck_m=BOTTLENECK_M,
        onset_min=1e9,
        front_speed_km_h=12.0,
        duration_min=60.0,
    )


def test_a_single_slow_interval_is_not_an_onset_unless_one_interval_is_enough():
    table = _free_one_detector_hour()
    table.loc[4, ["speed_km_h", "density_veh_km_lane"]] = (10.0, 30.0)
    _, jams = _jams(table)
    assert math.isnan(jams["onset_min"].iloc[0])
    _, jams = _jams(table, JamCriteria(min_intervals=1))
    assert jams["onset_min"].iloc[0] == 20.0
    assert jams["dissolution_min"].iloc[0] == 25.0


def test_only_slow_intervals_jam_by_default_and_density_is_a_named_rule():
    table = _free_one_detector_hour()
    table.loc[2:3, "density_veh_km_lane"] = 45.0  # dense but fast: moving high flow
    table.loc[6:7, "speed_km_h"] = 30.0  # slow but sparse
    table.loc[9:11, ["speed_km_h", "density_veh_km_lane"]] = (np.nan, 0.0)  # empty
    _, jams = _jams(table)
    assert jams["onset_min"].iloc[0] == 30.0
    assert jams["jammed_min"].iloc[0] == 10.0
    _, jams = _jams(table, JamCriteria(rule="density"))
    assert jams["onset_min"].iloc[0] == 10.0
    assert jams["jammed_min"].iloc[0] == 10.0
    _, jams = _jams(table, JamCriteria(rule="speed_or_density"))
    assert jams["onset_min"].iloc[0] == 10.0
    assert jams["jammed_min"].iloc[0] == 20.0


def test_a_jam_starting_in_the_last_interval_is_reported_as_censored():
    table = _free_one_detector_hour()
    table.loc[11, "speed_km_h"] = 8.0  # the last 5 min: too short for 2 intervals
    _, jams = _jams(table)
    row = jams.iloc[0]
    assert row["onset_min"] == 55.0
    assert bool(row["onset_censored"])
    assert bool(row["ongoing_at_end"])
    assert not bool(row["jammed_from_start"])


def test_a_jam_still_on_at_the_end_is_ongoing_but_its_onset_is_not_censored():
    table = _free_one_detector_hour()
    table.loc[6:, "speed_km_h"] = 8.0
    _, jams = _jams(table)
    row = jams.iloc[0]
    assert row["onset_min"] == 30.0
    assert bool(row["ongoing_at_end"])
    assert not bool(row["onset_censored"])


def test_first_run_finds_the_first_long_enough_run():
    flags = np.array([True, False, True, True, False, True, True, True])
    assert first_run(flags, 1) == 0
    assert first_run(flags, 2) == 2
    assert first_run(flags, 3) == 5
    assert first_run(flags, 4) == -1
    assert first_run(flags, 4, to_end=True) == 5  # cut off by the end
    assert first_run(flags[:-3], 2, start=4, to_end=True) == -1
    assert first_run(flags, 2, start=4) == 5


def _main(jams, interval_min):
    queue = main_queue(find_queues(jams, interval_min))
    assert queue is not None
    return queue


@pytest.mark.parametrize("speed", [4.0, 9.3, 17.0])
def test_front_speed_fit_recovers_a_known_speed_within_its_uncertainty(speed):
    rng = np.random.default_rng(7)
    positions = {
        f"D{i}": float(x) for i, x in enumerate(np.sort(rng.uniform(40_000.0, BOTTLENECK_M, 10)))
    }
    table = queue_table(
        positions,
        bottleneck_m=BOTTLENECK_M,
        onset_min=130.0,
        front_speed_km_h=speed,
        duration_min=2000.0,
        noise=0.03,
        seed=3,
    )
    aligned, jams = _jams(table)
    queue = _main(jams, aligned.interval_min)
    assert len(queue.detectors) == 10
    assert queue.front is not None
    assert abs(queue.front.speed_km_h - speed) <= 3 * queue.front.speed_se_km_h
    assert queue.front.speed_km_h == pytest.approx(speed, rel=0.1)
    assert 0 < queue.front.speed_se_km_h < 0.1 * speed
    assert queue.tail_m == pytest.approx(min(positions.values()))


def test_fitted_line_passes_through_the_onsets():
    positions = {f"D{i}": 58_000.0 + 1000.0 * i for i in range(6)}
    table = queue_table(
        positions, bottleneck_m=BOTTLENECK_M, onset_min=135.0, front_speed_km_h=12.0
    )
    aligned, jams = _jams(table)
    queue = _main(jams, aligned.interval_min)
    fit = queue.front
    assert fit is not None
    assert fit.speed_km_h == pytest.approx(12.0)
    x = jams["position_m"].to_numpy()
    np.testing.assert_allclose(fit.onset_at(x), jams["onset_min"].to_numpy())
    # the timing error can never be smaller than reading onsets off 5-min intervals
    slope_se = (5.0 / math.sqrt(12)) / math.sqrt(((x - x.mean()) ** 2).sum())
    assert fit.speed_se_km_h == pytest.approx(0.06 * slope_se / fit.slope_min_per_m**2)
    assert queue.length_m == pytest.approx(5000.0)
    assert queue.tail_reached_min == pytest.approx(160.0)


def test_an_unrelated_earlier_jam_upstream_is_a_queue_of_its_own():
    positions = {"far": 10_000.0, "gap": 30_000.0, "a": 61_000.0, "b": 62_000.0, "c": 63_000.0}
    table = queue_table(
        positions,
        bottleneck_m=BOTTLENECK_M,
        onset_min=135.0,
        front_speed_km_h=12.0,
        reach_m=60_000.0,
    )
    far = table["detector"] == "far"
    table.loc[far & (table["t_start_min"] >= 50), ["speed_km_h", "density_veh_km_lane"]] = (
        10.0,
        90.0,
    )
    aligned, jams = _jams(table)
    queues = find_queues(jams, aligned.interval_min)
    assert [q.detectors for q in queues] == [("c", "b", "a"), ("far",)]
    assert queues[0].front is not None
    assert queues[0].front.speed_km_h == pytest.approx(12.0)
    assert queues[1].front is None
    assert "at least 3" in queues[1].no_front


def test_two_bottlenecks_give_one_front_per_queue():
    # queue 1 grows from 63 km at 12 km/h from minute 100; queue 2 from 40 km at 6 km/h
    # from minute 60 and meets queue 1's detectors with earlier onsets.
    positions = {f"U{i}": 33_000.0 + 1000.0 * i for i in range(8)}  # 33 .. 40 km
    positions |= {f"L{i}": 55_000.0 + 1000.0 * i for i in range(9)}  # 55 .. 63 km
    lower = queue_table(
        positions,
        bottleneck_m=BOTTLENECK_M,
        onset_min=100.0,
        front_speed_km_h=12.0,
        reach_m=50_000.0,
    )
    upper = queue_table(positions, bottleneck_m=40_000.0, onset_min=60.0, front_speed_km_h=6.0)
    table = lower.copy()
    in_upper = table["position_m"] <= 40_000.0
    table.loc[in_upper] = upper.loc[in_upper]
    aligned, jams = _jams(table)
    queues = find_queues(jams, aligned.interval_min)
    assert [q.detectors[0] for q in queues] == ["L8", "U7"]
    speeds = [q.front.speed_km_h for q in queues if q.front is not None]
    assert speeds == pytest.approx([12.0, 6.0])


def test_no_or_too_few_jammed_detectors_give_no_front_and_say_why():
    positions = {"a": 1000.0, "b": 2000.0, "c": 3000.0}
    table = queue_table(positions, bottleneck_m=2500.0, onset_min=100.0, front_speed_km_h=12.0)
    aligned, jams = _jams(table)
    queues = find_queues(jams, aligned.interval_min)
    assert [q.detectors for q in queues] == [("b", "a")]
    assert queues[0].front is None
    assert queues[0].no_front == "2 detector(s) in the queue; a front needs at least 3"
    assert queues[0].tail_m == 1000.0
    free = queue_table(positions, bottleneck_m=0.0, onset_min=1e9, front_speed_km_h=12.0)
    aligned, jams = _jams(free)
    assert find_queues(jams, aligned.interval_min) == ()
    assert main_queue(()) is None


def test_a_front_whose_uncertainty_exceeds_its_value_is_not_stated():
    # the head jams, then 5 min later two detectors 0.1 and 2 km upstream at once: a line
    # through them claims 43.5 km/h, but 5-min onsets cannot pin it down
    front, reason = fit_front(
        np.array([63_000.0, 62_900.0, 61_000.0]), np.array([100.0, 105.0, 105.0]), 5.0
    )
    assert front is None
    assert reason == "the fit gives 43.5 ± 68.2 km/h: its uncertainty is not below its value"


def test_a_chain_that_jams_at_once_has_no_front():
    # a 60 km/h front crosses 2 km within the first interval: every onset reads 100 min
    positions = {"a": 61_000.0, "b": 62_000.0, "c": 63_000.0}
    table = queue_table(
        positions, bottleneck_m=BOTTLENECK_M, onset_min=100.0, front_speed_km_h=60.0
    )
    aligned, jams = _jams(table)
    assert list(jams["onset_min"]) == [100.0, 100.0, 100.0]
    (queue,) = find_queues(jams, aligned.interval_min)
    assert queue.front is None
    assert "do not grow upstream" in queue.no_front


def test_jam_onset_formula():
    assert jam_onset_min(
        62_000.0, bottleneck_m=63_000.0, onset_min=10.0, front_speed_km_h=6.0
    ) == pytest.approx(20.0)


def test_criteria_refuse_nonsense():
    with pytest.raises(OptionError, match="min_intervals"):
        JamCriteria(min_intervals=0)
    with pytest.raises(OptionError, match="known ones: speed, density, speed_or_density"):
        JamCriteria(rule="occupancy")  # type: ignore[arg-type]


def test_a_detector_jammed_from_the_start_is_left_out_of_the_queues():
    positions = {"a": 61_000.0, "b": 62_000.0, "c": 63_000.0, "booth": 63_800.0}
    table = queue_table(
        positions, bottleneck_m=BOTTLENECK_M, onset_min=135.0, front_speed_km_h=12.0
    )
    booth = table["detector"] == "booth"
    table.loc[booth, ["speed_km_h", "density_veh_km_lane"]] = (15.0, 50.0)
    aligned, jams = _jams(table)
    rows = jams.set_index("detector")
    assert rows.loc["booth", "onset_min"] == 0.0
    assert bool(rows.loc["booth", "jammed_from_start"])
    assert not rows.loc["a", "jammed_from_start"]
    (queue,) = find_queues(jams, aligned.interval_min)
    assert queue.detectors == ("c", "b", "a")
    assert queue.front is not None
    assert queue.front.speed_km_h == pytest.approx(12.0)


def test_a_dense_moving_state_downstream_is_not_a_jam_and_the_queue_front_is_found():
    """The CA's two-lane high-flow state (56 veh/km/lane at 60 km/h) below a bottleneck.

    Upstream of the bottleneck at 40 km a real queue grows at 9 km/h from minute 120,
    read at irregularly spaced detectors; downstream, three detectors carry the dense
    moving state from minute 100 on. Only the queue jams, and its front speed is found
    within 5 % of the truth.
    """
    rng = np.random.default_rng(11)
    upstream = np.sort(rng.uniform(28_000.0, 39_500.0, 8))
    positions = {f"Q{i}": float(x) for i, x in enumerate(upstream)}
    positions |= {"M1": 41_000.0, "M2": 42_500.0, "M3": 44_000.0}
    table = queue_table(
        positions,
        bottleneck_m=40_000.0,
        onset_min=120.0,
        front_speed_km_h=9.0,
        duration_min=360.0,
    )
    moving = table["detector"].str.startswith("M") & (table["t_start_min"] >= 100.0)
    table.loc[moving, ["density_veh_km_lane", "speed_km_h"]] = (56.0, 60.0)
    table.loc[moving, "flow_veh_h"] = 56.0 * 60.0 * 2
    assert FREE_DENSITY * FREE_SPEED < 56.0 * 60.0  # the moving state carries more flow
    aligned, jams = _jams(table)
    rows = jams.set_index("detector")
    assert rows.loc[["M1", "M2", "M3"], "onset_min"].isna().all()
    assert rows.loc[list(positions)[:8], "onset_min"].notna().all()
    (queue,) = find_queues(jams, aligned.interval_min)
    assert queue.detectors == tuple(reversed(list(positions)[:8]))
    assert queue.front is not None
    assert queue.front.speed_km_h == pytest.approx(9.0, rel=0.05)
    # the old rule (density > 40 veh/km/lane as well) took the moving state for a jam
    _, old = _jams(table, JamCriteria(rule="speed_or_density"))
    assert old.set_index("detector").loc[["M1", "M2", "M3"], "onset_min"].eq(100.0).all()
