"""Wave speeds and capacity drops: known waves recovered, real roads' 15 km/h."""

from __future__ import annotations

import numpy as np
import pytest

from comparison.analysis.regions import CongestedRegion
from comparison.analysis.waves import capacity_drops, pair_lag, wave_speeds


def region(head_m, tail_m, start, end):
    return CongestedRegion(
        head_m=head_m,
        tail_min_m=tail_m,
        start_min=start,
        end_min=end,
        duration_min=end - start,
        extent_max_m=head_m - tail_m,
        tail_speed_km_h=np.nan,
        delay_veh_h=np.nan,
        area_km_min=0.0,
        tail_times_min=(),
        tail_m=(),
    )


def station_waves(positions_m, wave_km_h, seed=0, period=(9.0, 17.0), noise=3.0):
    """1-min speeds of stop-and-go moving upstream at ``wave_km_h``: a sum of two waves of
    incommensurate periods (one alone would alias lags by a period), plus noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(240.0)[:, None]
    x = np.asarray(positions_m)[None, :] / 1000.0
    phase = t + x / wave_km_h * 60.0  # upstream = later: t - x / c with c = -wave
    v = 30 - 12 * np.cos(2 * np.pi * phase / period[0]) - 8 * np.cos(2 * np.pi * phase / period[1])
    return t[:, 0], v + rng.normal(0, noise, v.shape)


@pytest.mark.parametrize("truth", [12.0, 15.0, 18.5])
def test_waves_of_a_known_speed_are_recovered_within_1_km_h(truth):
    rng = np.random.default_rng(int(truth))
    positions = np.cumsum(np.r_[0.0, rng.uniform(300, 1500, 12)])
    times, speed = station_waves(positions, truth, seed=int(truth))
    result = wave_speeds(positions, times, speed, [region(positions[-1], 0.0, 20, 220)])
    assert result.n_pairs >= 9
    assert abs(result.median_km_h - truth) <= 1.0, result.pairs
    assert result.stderr_km_h < 1.0


def test_the_lag_is_refined_below_the_minute():
    # Upstream repeats downstream 2.4 samples later: a smooth wave, so the parabola holds.
    t = np.arange(200.0)
    down = np.sin(2 * np.pi * t / 30.0)
    up = np.sin(2 * np.pi * (t - 2.4) / 30.0)
    lag, r = pair_lag(down, up, 1.0, 6.0)
    assert lag == pytest.approx(2.4, abs=0.1)
    assert r > 0.95


def test_uncorrelated_stations_give_no_wave():
    rng = np.random.default_rng(1)
    positions = np.arange(8) * 1000.0
    speed = 30 + rng.normal(0, 5, (200, 8))
    result = wave_speeds(positions, np.arange(200.0), speed, [region(7000.0, 0.0, 0, 200)])
    assert result.n_pairs <= 1  # r >= 0.5 by chance is rare


def test_waves_beyond_the_plausible_range_are_not_taken():
    positions = np.arange(6) * 1000.0
    times, speed = station_waves(positions, 60.0, noise=0.5)  # 60 km/h: no congested wave
    result = wave_speeds(positions, times, speed, [region(5000.0, 0.0, 20, 220)])
    assert all(5.0 <= s <= 40.0 for s in result.pairs["speed_km_h"])
    assert result.n_pairs <= 1


def test_stations_outside_the_region_are_left_out():
    positions = np.arange(10) * 1000.0
    times, speed = station_waves(positions, 15.0)
    result = wave_speeds(
        positions,
        times,
        speed,
        [region(4000.0, 1000.0, 20, 220)],
        names=[f"D{i}" for i in range(10)],
    )
    assert set(result.pairs["upstream"]) <= {"D1", "D2", "D3"}
    assert set(result.pairs["downstream"]) <= {"D2", "D3", "D4"}


def test_capacity_drop_is_the_best_quarter_hour_before_minus_the_discharge():
    t = np.arange(300.0)
    flow = np.full((300, 3), 3000.0)
    flow[60:75, 2] = 4000.0  # 15 min at capacity before the breakdown
    flow[100:200, 2] = 3400.0  # the queue's discharge
    flow[100:200, 1] = 1000.0  # inside the queue
    (drop,) = capacity_drops(
        [0.0, 5000.0, 10000.0], t, flow, [region(9000.0, 2000.0, 100, 200)], names=["A", "B", "C"]
    )
    assert drop.station == "C"
    assert drop.capacity_veh_h == pytest.approx(4000.0)
    assert drop.discharge_veh_h == pytest.approx(3400.0)
    assert drop.drop_veh_h == pytest.approx(600.0)
    assert drop.drop_pct == pytest.approx(15.0)


def test_real_congested_waves_move_upstream_at_about_15_km_h(real):
    result = wave_speeds(
        real.positions_m, real.times_min, real.speed, real.regions, names=real.names
    )
    # The README's medians over neighbouring stations (integer lags, the whole window).
    readme = {"A9South_1998_10_29": 14.3, "A5S_2001_06_11": 16.5}[real.name]
    assert result.n_pairs >= 13
    assert abs(result.median_km_h - readme) <= max(1.5, 3 * result.stderr_km_h)
    for k in range(len(real.regions)):
        mine = result.for_region(k)
        if mine.n_pairs >= 3:
            assert 12.0 <= mine.median_km_h <= 20.0, (k, mine.pairs)


def test_real_queues_discharge_below_the_flow_before_the_breakdown(real):
    drops = capacity_drops(
        real.positions_m, real.times_min, real.flow, real.regions, names=real.names
    )
    main = max(drops, key=lambda d: real.regions[d.region].area_km_min)
    # The largest jam of each road discharges below the best flow before it broke down
    # (the capacity drop; motorways show some 5-30 %, more where an incident narrows it).
    assert 3.0 <= main.drop_pct <= 50.0
