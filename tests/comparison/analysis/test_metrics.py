"""The agreement metrics match values computed by hand on tiny tables."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from synthetic import queue_table

from comparison import align, analyse, best_lag, geh, hourly_flows, rmse, theil_u
from comparison.analysis.align import Source, check_table
from mchca.record.detectors import DETECTOR_COLUMNS


def test_geh_by_hand():
    # sqrt(2 * 100^2 / 2100) = 3.0861
    assert geh(np.array([1100.0]), np.array([1000.0]))[0] == pytest.approx(3.08607, abs=1e-5)
    assert geh(np.array([0.0]), np.array([0.0]))[0] == 0.0
    assert geh(np.array([500.0]), np.array([0.0]))[0] == pytest.approx(math.sqrt(1000.0))


def test_hourly_flows_sum_whole_hours_only():
    starts = np.arange(0.0, 90.0, 5.0)  # one full hour, then half an hour
    flows = np.where(starts < 30, 1000.0, 2000.0)[None, :]
    hourly = hourly_flows(flows, starts, starts + 5.0)
    assert hourly.shape == (1, 1)
    assert hourly[0, 0] == pytest.approx(1500.0)  # 30 min at 1000 + 30 min at 2000


def test_rmse_and_theil_u_by_hand():
    a = np.array([1.0, 2.0, 3.0])
    b = np.array([1.0, 2.0, 5.0])
    assert rmse(a, b) == pytest.approx(math.sqrt(4.0 / 3.0))
    expected_u = math.sqrt(4 / 3) / (math.sqrt(14 / 3) + math.sqrt(30 / 3))
    assert theil_u(a, b) == pytest.approx(expected_u)
    assert theil_u(a, a) == 0.0


def test_missing_speeds_are_left_out_of_the_pairs():
    a = np.array([1.0, np.nan, 3.0, 4.0])
    b = np.array([2.0, 9.0, np.nan, 4.0])
    assert rmse(a, b) == pytest.approx(math.sqrt(1.0 / 2.0))
    assert math.isnan(rmse(np.array([np.nan]), np.array([1.0])))


def test_best_lag_finds_a_known_shift():
    rng = np.random.default_rng(1)
    a = rng.normal(size=60)
    b = np.roll(a, 3)  # b(t) = a(t - 3): b runs 3 intervals behind
    lag, corr = best_lag(a, b, 6)
    assert lag == 3
    assert corr == pytest.approx(1.0)
    lag, _ = best_lag(b, a, 6)
    assert lag == -3


def _tiny(values: dict[str, tuple[list[float], list[float], list[float]]]) -> pd.DataFrame:
    """12 five-minute intervals (one hour) per detector: (density, flow, speed) lists."""
    positions = {"A": 1000.0, "B": 2000.0}
    rows = [
        (d, positions[d], 5.0 * i, 5.0 * i + 5.0, density[i], flow[i], speed[i])
        for d, (density, flow, speed) in values.items()
        for i in range(12)
    ]
    return pd.DataFrame(rows, columns=list(DETECTOR_COLUMNS))


def test_pair_metrics_on_a_tiny_table_by_hand():
    free, jam = [10.0] * 12, [10.0] * 6 + [60.0] * 6
    fast, slow = [100.0] * 12, [100.0] * 6 + [10.0] * 6
    ref = _tiny({"A": (free, [1000.0] * 12, fast), "B": (jam, [1000.0] * 12, slow)})
    other_jam = [10.0] * 8 + [60.0] * 4
    other_slow = [100.0] * 8 + [10.0] * 4
    other = _tiny({"A": (free, [1100.0] * 12, fast), "B": (other_jam, [1400.0] * 12, other_slow)})
    analysis = analyse(
        [Source("ref", check_table(ref, "ref")), Source("other", check_table(other, "other"))]
    )
    pair = analysis.pairs[0]
    rows = pair.per_detector.set_index("detector")
    # onset: B jams from 30 min in ref, 40 min in other; A never
    assert rows.loc["B", "onset_ref_min"] == 30.0
    assert rows.loc["B", "onset_other_min"] == 40.0
    assert rows.loc["B", "onset_diff_min"] == 10.0
    assert math.isnan(rows.loc["A", "onset_diff_min"])
    # GEH: A 1100 vs 1000 -> 3.09 < 5; B 1400 vs 1000 -> 11.5
    assert rows.loc["A", "geh_share_lt5"] == 1.0
    assert rows.loc["B", "geh_share_lt5"] == 0.0
    assert pair.overall["geh_share_lt5"] == 0.5
    # density at B differs by 50 in 2 of 12 intervals
    assert rows.loc["B", "rmse_density"] == pytest.approx(math.sqrt(2 * 50.0**2 / 12))
    assert rows.loc["A", "rmse_density"] == 0.0
    assert pair.overall["rmse_density"] == pytest.approx(math.sqrt(2 * 50.0**2 / 24))
    # speed: 2 intervals of 100 vs 10 at B
    a_speed, b_speed = np.array(slow), np.array(other_slow)
    expected_u = math.sqrt(np.mean((a_speed - b_speed) ** 2)) / (
        math.sqrt(np.mean(a_speed**2)) + math.sqrt(np.mean(b_speed**2))
    )
    assert rows.loc["B", "theil_u_speed"] == pytest.approx(expected_u)
    # the other source's density step comes 2 intervals (10 min) later
    assert rows.loc["B", "lag_density_min"] == 10.0
    assert pair.overall["detectors_jammed_both"] == 1
    assert pair.overall["onset_diff_mean_min"] == 10.0


def test_front_speed_ratio_of_two_sources():
    positions = {f"D{i}": 55_000.0 + 1000.0 * i for i in range(9)}
    a = queue_table(positions, bottleneck_m=63_000.0, onset_min=100.0, front_speed_km_h=12.0)
    b = queue_table(
        positions, bottleneck_m=63_000.0, onset_min=100.0, front_speed_km_h=6.0, duration_min=360.0
    )
    analysis = analyse([Source("a", check_table(a, "a")), Source("b", check_table(b, "b"))])
    assert analysis.pairs[0].overall["front_speed_ratio"] == pytest.approx(0.5)
    assert analysis.pairs[0].overall["front_speed_ratio_se"] > 0


def test_aligned_values_sit_by_detector_and_interval():
    table = _tiny(
        {"A": ([1.0] * 12, [2.0] * 12, [3.0] * 12), "B": ([4.0] * 12, [5.0] * 12, [6.0] * 12)}
    )
    aligned = align({"x": check_table(table.sample(frac=1.0, random_state=1), "x")})
    assert aligned.detectors == ("A", "B")
    assert aligned.series("x", "flow_veh_h", "B")[0] == 5.0
    pd.testing.assert_frame_equal(aligned.table("x"), check_table(table, "x"), check_dtype=False)
