"""Congested regions: known head, tail, duration and delay; real jams where they stand."""

from __future__ import annotations

import numpy as np
import pytest

from comparison.analysis.regions import find_regions, match_regions

BIN = 100.0
X = np.arange(300) * BIN  # 30 km of bin starts
T = np.arange(300.0)  # 5 h of minutes


def growing_queue(head_m=20000.0, start=60.0, grow_until=120.0, end=180.0, tail_speed=10.0):
    """Free flow at 100 km/h with a queue at 20 km/h: its head stands at ``head_m``, its
    tail grows upstream at ``tail_speed`` km/h until ``grow_until``, then holds."""
    speed = np.full((T.size, X.size), 100.0)
    for i, t in enumerate(T):
        if start <= t < end:
            reach = tail_speed * (min(t, grow_until) - start + 1) / 60.0 * 1000.0
            speed[i, (head_m - reach <= X) & (head_m > X)] = 20.0
    return speed


def test_a_growing_queue_has_its_head_tail_duration_speed_and_delay():
    speed = growing_queue()
    density = np.full_like(speed, 50.0)  # veh/km/lane
    (region,) = find_regions(speed, X, T, density_veh_km_lane=density, lanes=2)
    assert region.head_m == 20000.0
    assert region.tail_min_m == pytest.approx(10000.0, abs=BIN)
    assert region.start_min == 60
    assert region.end_min == 180
    assert region.duration_min == 120
    assert region.extent_max_m == pytest.approx(10000.0, abs=BIN)
    assert region.tail_speed_km_h == pytest.approx(10.0, rel=0.02)
    assert region.tail_m[0] > region.tail_m[-1]
    # Area: a triangle (60 min growing to 10 km) and a rectangle (60 min x 10 km).
    area = 0.5 * 60 * 10 + 60 * 10
    assert region.area_km_min == pytest.approx(area, rel=0.02)
    # 50 veh/km/lane x 2 lanes over the area, each losing 1 - 20/100 of its time.
    assert region.delay_veh_h == pytest.approx(50 * 2 * area / 60 * 0.8, rel=0.02)


def test_lanes_per_bin_weigh_the_delay():
    speed = growing_queue()
    density = np.full_like(speed, 50.0)
    one = find_regions(speed, X, T, density_veh_km_lane=density, lanes=1)[0]
    lanes = np.where(X < 15000, 1.0, 3.0)
    mixed = find_regions(speed, X, T, density_veh_km_lane=density, lanes=lanes)[0]
    assert one.delay_veh_h < mixed.delay_veh_h < 3 * one.delay_veh_h


def test_two_queues_are_two_regions_and_a_dip_is_none():
    speed = np.minimum(
        growing_queue(head_m=20000.0),
        growing_queue(head_m=8000.0, start=150, end=250, grow_until=170),
    )
    speed[10:12, 250:253] = 10.0  # 2 min x 300 m: 0.6 km.min, below the minimum area
    regions = find_regions(speed, X, T)
    assert [r.head_m for r in regions] == [20000.0, 8000.0]
    assert regions[1].duration_min == 100


def test_waves_of_one_jam_are_bridged_into_one_region():
    speed = growing_queue()
    # Free-flowing gaps of 2 min every 10 min cut the jam into bands.
    for start in range(65, 180, 10):
        speed[start : start + 2] = 100.0
    assert len(find_regions(speed, X, T)) == 1
    assert len(find_regions(speed, X, T, bridge_m=0, bridge_min=0)) > 5


def test_four_connectivity_does_not_join_cells_touching_at_a_corner():
    speed = np.full((40, 40), 100.0)
    speed[0:20, 0:20] = 10.0
    speed[20:40, 20:40] = 10.0
    x, t = np.arange(40) * BIN, np.arange(40.0)
    assert len(find_regions(speed, x, t, bridge_m=0, bridge_min=0)) == 2
    assert len(find_regions(speed, x, t, bridge_m=0, bridge_min=0, connectivity=8)) == 1


def test_regions_match_by_head_and_only_when_they_overlap_in_time():
    a = find_regions(np.minimum(growing_queue(20000.0), growing_queue(8000.0, 200, 230, 280)), X, T)
    b = find_regions(growing_queue(20600.0), X, T)
    late = find_regions(growing_queue(20000.0, start=200, grow_until=220, end=280), X, T)
    pairs = match_regions(a, b)
    assert [(ra.head_m, rb.head_m) for ra, rb in pairs] == [(20000.0, 20600.0)]
    assert match_regions(a, b, tolerance_m=500) == []
    assert match_regions(a[:1], late) == []


def morning(region):
    return region.start_min < 12 * 60


def test_a9_has_one_morning_queue_with_its_head_between_km_520_and_525_6(a9):
    heads = [a9.km(r.head_m) for r in a9.regions if morning(r)]
    near = [h for h in heads if 520.0 <= h <= 525.6]
    assert len(near) == 1, heads
    (main,) = [r for r in a9.regions if 520.0 <= a9.km(r.head_m) <= 525.6]
    # The README: forms about 06:35, reaches about km 502 (here: its own tail at km 512-514
    # and the second queue's upstream), gone by about 10:15.
    assert 6 * 60 + 20 <= main.start_min <= 6 * 60 + 50
    assert 9 * 60 + 30 <= main.end_min <= 10 * 60 + 30
    assert min(a9.km(r.tail_min_m) for r in a9.regions if morning(r)) < 503.0


@pytest.mark.slow
def test_a5_has_morning_queues_at_km_470_7_and_481_3_and_a_midday_one_at_482_487(a5):
    morning_heads = [a5.km(r.head_m) for r in a5.regions if r.start_min < 11 * 60]
    assert any(abs(h - 470.7) <= 0.5 for h in morning_heads), morning_heads
    assert any(abs(h - 481.3) <= 0.5 for h in morning_heads), morning_heads
    midday = [
        r
        for r in a5.regions
        if 11 * 60 <= r.start_min < 14 * 60 and 482.0 <= a5.km(r.head_m) <= 487.0
    ]
    assert midday, [(a5.km(r.head_m), r.start_min) for r in a5.regions]
    assert max(r.duration_min for r in midday) >= 90  # 11:15-14:10 in the README
    assert all(r.start_min >= 6 * 60 + 30 and r.end_min <= 14 * 60 + 30 for r in a5.regions)
