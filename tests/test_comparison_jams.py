"""Jam onset, dissolution and the front-speed fit recover what synthetic tables were built with."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import pytest

from comparison import JamCriteria, align, detector_jams, fit_front
from comparison._align import check_table
from comparison._jams import first_run, jam_chain
from comparison._synthetic import jam_onset_min, queue_table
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


def test_either_threshold_makes_an_interval_jammed_and_empty_intervals_are_free():
    table = _free_one_detector_hour()
    table.loc[2:3, "density_veh_km_lane"] = 45.0  # dense but fast
    table.loc[6:7, "speed_km_h"] = 30.0  # slow but sparse
    table.loc[9:11, ["speed_km_h", "density_veh_km_lane"]] = (np.nan, 0.0)  # empty
    _, jams = _jams(table)
    assert jams["onset_min"].iloc[0] == 10.0
    assert jams["jammed_min"].iloc[0] == 20.0


def test_first_run_finds_the_first_long_enough_run():
    flags = np.array([True, False, True, True, False, True, True, True])
    assert first_run(flags, 1) == 0
    assert first_run(flags, 2) == 2
    assert first_run(flags, 3) == 5
    assert first_run(flags, 4) == -1
    assert first_run(flags, 2, start=4) == 5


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
    fit = fit_front(jams, aligned.interval_min)
    assert len(fit.detectors) == 10
    assert abs(fit.speed_km_h - speed) <= 3 * fit.speed_se_km_h
    assert fit.speed_km_h == pytest.approx(speed, rel=0.1)
    assert 0 < fit.speed_se_km_h < 0.1 * speed
    assert fit.queue_tail_m == pytest.approx(min(positions.values()))


def test_fitted_line_passes_through_the_onsets():
    positions = {f"D{i}": 58_000.0 + 1000.0 * i for i in range(6)}
    table = queue_table(
        positions, bottleneck_m=BOTTLENECK_M, onset_min=135.0, front_speed_km_h=12.0
    )
    aligned, jams = _jams(table)
    fit = fit_front(jams, aligned.interval_min)
    assert fit.speed_km_h == pytest.approx(12.0)
    x = jams["position_m"].to_numpy()
    np.testing.assert_allclose(fit.onset_at(x), jams["onset_min"].to_numpy())
    # the timing error can never be smaller than reading onsets off 5-min intervals
    slope_se = (5.0 / math.sqrt(12)) / math.sqrt(((x - x.mean()) ** 2).sum())
    assert fit.speed_se_km_h == pytest.approx(0.06 * slope_se / fit.slope_min_per_m**2)
    assert fit.queue_length_m == pytest.approx(5000.0)
    assert fit.queue_tail_reached_min == pytest.approx(160.0)


def test_an_unrelated_earlier_jam_upstream_stays_out_of_the_front():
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
    chain = jam_chain(jams, aligned.interval_min)
    assert [jams["detector"].iloc[i] for i in chain] == ["c", "b", "a"]
    fit = fit_front(jams, aligned.interval_min)
    assert fit.detectors == ("c", "b", "a")
    assert fit.speed_km_h == pytest.approx(12.0)


def test_no_or_one_jammed_detector_gives_no_front_speed():
    positions = {"a": 1000.0, "b": 2000.0}
    table = queue_table(positions, bottleneck_m=1500.0, onset_min=100.0, front_speed_km_h=12.0)
    aligned, jams = _jams(table)
    fit = fit_front(jams, aligned.interval_min)
    assert fit.detectors == ("a",)
    assert math.isnan(fit.speed_km_h)
    assert fit.queue_tail_m == 1000.0


def test_jam_onset_formula():
    assert jam_onset_min(
        62_000.0, bottleneck_m=63_000.0, onset_min=10.0, front_speed_km_h=6.0
    ) == pytest.approx(20.0)


def test_criteria_refuse_nonsense():
    with pytest.raises(OptionError, match="min_intervals"):
        JamCriteria(min_intervals=0)


def test_a_detector_jammed_from_the_start_is_left_out_of_the_front():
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
    fit = fit_front(jams, aligned.interval_min)
    assert fit.detectors == ("c", "b", "a")
    assert fit.speed_km_h == pytest.approx(12.0)
