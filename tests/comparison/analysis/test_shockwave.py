"""Shock-wave check and event expectations on synthetic queues whose fronts obey the
theory exactly."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import pytest
from synthetic import lwr_queue_table

from comparison import JamCriteria
from comparison.analysis.align import align
from comparison.analysis.jams import detector_jams, find_queues, main_queue
from comparison.analysis.shockwave import (
    MeasuredFront,
    TrafficState,
    check_front,
    lanes_from_table,
    predicted_speed,
    queue_checks,
    report_rows,
    shockwave_rows,
)
from comparison.judging.event_verdicts import queue_clears, queue_forms, tail_reaches

if TYPE_CHECKING:
    import pandas as pd

POSITIONS = {f"D{i:02d}": 250.0 * i for i in range(1, 20)}
ARRIVING, QUEUED, DISCHARGE = (1500.0, 20.0), (1000.0, 70.0), (1800.0, 28.0)
LANES = 2


def _tail(jams: pd.DataFrame, interval_min: float) -> MeasuredFront:
    """The main queue's tail as measured: the one call into the jam finder's front fit."""
    queue = main_queue(find_queues(jams, interval_min))
    assert queue is not None
    return MeasuredFront.of_queue(queue)


def _checks(table: pd.DataFrame, lanes: int = LANES) -> list[Any]:
    aligned = align({"s": table})
    jams = detector_jams(aligned, "s", JamCriteria())
    return queue_checks(
        aligned.table("s"),
        jams,
        _tail(jams, aligned.interval_min),
        lambda _x: float(lanes),
        interval_min=aligned.interval_min,
    )


def _theory(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Upstream speed of the front between states a and b (km/h)."""
    return -(b[0] - a[0]) / (b[1] - a[1])


def _table(**kw: float) -> pd.DataFrame:
    args = {"bottleneck_m": 4500.0, "onset_min": 10.0, "end_min": 40.0} | kw
    return lwr_queue_table(
        POSITIONS, arriving=ARRIVING, queued=QUEUED, discharge=DISCHARGE, lanes=LANES, **args
    )


def test_the_states_either_side_of_the_tail_are_the_queue_and_the_arriving_traffic() -> None:
    tail, settled, _ = _checks(_table())
    assert settled.wave == "queue tail, settled queue"
    assert settled.after.flow_veh_h_lane == pytest.approx(QUEUED[0])
    assert settled.after.samples > tail.after.samples  # the whole jammed period
    assert tail.before.flow_veh_h_lane == pytest.approx(ARRIVING[0])
    assert tail.before.density_veh_km_lane == pytest.approx(ARRIVING[1])
    assert tail.after.flow_veh_h_lane == pytest.approx(QUEUED[0])
    assert tail.after.density_veh_km_lane == pytest.approx(QUEUED[1])


def test_the_predicted_tail_speed_is_the_theory_and_the_fit_finds_it() -> None:
    tail, _, _ = _checks(_table())
    exact = _theory(ARRIVING, QUEUED)
    assert tail.predicted_km_h == pytest.approx(exact)
    assert tail.measured_km_h == pytest.approx(exact, rel=0.02)
    assert tail.agrees
    assert tail.within_errors


def test_the_recovery_wave_after_the_bottleneck_goes_is_predicted_too() -> None:
    _, _, recovery = _checks(_table())
    exact = _theory(QUEUED, DISCHARGE)
    assert recovery.wave == "recovery"
    assert recovery.before.density_veh_km_lane == pytest.approx(QUEUED[1])
    assert recovery.after.density_veh_km_lane == pytest.approx(DISCHARGE[1])
    assert recovery.predicted_km_h == pytest.approx(exact)
    assert recovery.measured_km_h == pytest.approx(exact, rel=0.03)
    assert recovery.agrees


def test_flow_per_lane_uses_the_lanes_so_a_wrong_count_breaks_the_agreement() -> None:
    tail, _, _ = _checks(_table(), lanes=1)  # flows read as twice what they are per lane
    assert tail.predicted_km_h == pytest.approx(2 * _theory(ARRIVING, QUEUED))
    assert not tail.agrees


def test_lanes_can_be_read_off_the_table_itself() -> None:
    table = _table()
    lanes_at = lanes_from_table(table)
    assert {lanes_at(x) for x in POSITIONS.values()} == {float(LANES)}


def test_a_front_that_does_not_match_its_states_is_flagged() -> None:
    table = _table()
    aligned = align({"s": table})
    jams = detector_jams(aligned, "s", JamCriteria())
    front = _tail(jams, aligned.interval_min)
    wrong = MeasuredFront(
        front.detectors, front.positions_m, front.times_min, 2 * front.speed_km_h, 0.1
    )
    check = check_front(
        aligned.table("s"), wrong, lambda _x: 2.0, wave="queue tail", interval_min=1.0
    )
    assert not check.agrees
    assert "DISAGREE" in shockwave_rows({("s", "q"): [check]})[0]["verdict"]


def test_a_queue_that_settles_slowly_fails_the_jump_condition_but_not_the_settled_one() -> None:
    # behind the tail the queue first carries the arriving flow at the queue's density
    # (it is still compressing), then settles: the front moves as the settled states say
    table = _table()
    aligned = align({"s": table})
    onsets = detector_jams(aligned, "s", JamCriteria()).set_index("detector")["onset_min"]
    crossing = table["detector"].map(onsets)
    behind = (table["t_start_min"] >= crossing + 1.0) & (table["t_start_min"] < crossing + 4.0)
    table.loc[behind, "flow_veh_h"] = ARRIVING[0] * LANES
    table.loc[behind, "speed_km_h"] = ARRIVING[0] / QUEUED[1]
    tail, settled, _ = _checks(table)
    assert tail.predicted_km_h == pytest.approx(0.0, abs=0.5)
    assert not tail.agrees
    assert settled.predicted_km_h == pytest.approx(_theory(ARRIVING, QUEUED), rel=0.05)
    assert settled.agrees


def test_the_prediction_error_grows_with_noisy_states() -> None:
    up = TrafficState(1500.0, 30.0, 20.0, 1.0, 10)
    down = TrafficState(1000.0, 30.0, 70.0, 2.0, 10)
    speed, se = predicted_speed(up, down)
    assert speed == pytest.approx(10.0)
    # first-order propagation by hand: var = (2 * 30^2) / 50^2 + 500^2 (1 + 4) / 50^4
    assert se == pytest.approx(math.sqrt(2 * 900 / 2500 + 250000 * 5 / 50**4))
    sharp = TrafficState(1500.0, 3.0, 20.0, 0.1, 10)
    assert predicted_speed(sharp, down)[1] < se


def test_report_rows_name_each_wave_and_agree() -> None:
    checks = _checks(_table())
    rows = shockwave_rows({("CA", "closure"): checks})
    assert [r["wave"] for r in rows] == ["queue tail", "queue tail, settled queue", "recovery"]
    assert [(r["source"], r["queue"]) for r in rows] == [("CA", "closure")] * len(rows)
    assert not [r for r in rows if r["verdict"].startswith("DISAGREE")]


# -- expectations for events (comparison/judging/event_verdicts.py) --------------------------------


def _event_jams() -> pd.DataFrame:
    aligned = align({"s": _table()})
    return detector_jams(aligned, "s", JamCriteria())


def test_a_queue_that_forms_and_clears_passes_the_event_expectations() -> None:
    jams = _event_jams()
    where = {"from_m": 4600.0, "start_min": 10.0}
    forms = queue_forms(jams, within_min=2.0, **where)
    assert forms.passed
    assert 0.0 <= forms.measured <= 2.0
    assert not queue_forms(jams, within_min=0.0, **where).passed or forms.measured == 0.0
    clears = queue_clears(jams, end_min=40.0, within_min=30.0, **where)
    assert clears.passed
    # the recovery wave reaches the furthest detector last: (4500 - 250) m at its speed
    recovery_km_h = _theory(QUEUED, DISCHARGE)
    tail_reached = 40.0 + 60.0 * 4.25 / recovery_km_h - 40.0
    assert clears.measured == pytest.approx(tail_reached, abs=2.0)
    assert not queue_clears(jams, end_min=40.0, within_min=5.0, **where).passed
    assert tail_reaches(jams, position_m=1000.0, **where).passed
    assert not tail_reaches(jams, position_m=100.0, **where).passed


def test_no_queue_fails_every_event_expectation() -> None:
    jams = _event_jams()
    elsewhere = {"from_m": 4600.0, "start_min": 100.0}  # after everything happened
    assert not queue_forms(jams, within_min=10.0, **elsewhere).passed
    assert not queue_clears(jams, end_min=110.0, within_min=10.0, **elsewhere).passed
    assert math.isnan(tail_reaches(jams, position_m=4000.0, **elsewhere).measured)


def test_report_rows_come_in_one_call_for_every_source() -> None:
    aligned = align({"CA": _table(), "SUMO": _table(onset_min=12.0)})
    jams = {s: detector_jams(aligned, s, JamCriteria()) for s in aligned.sources}
    tails = {s: {"main queue": _tail(jams[s], aligned.interval_min)} for s in aligned.sources}
    rows = report_rows(aligned, jams, tails, None)
    waves = ("queue tail", "queue tail, settled queue", "recovery")
    assert [(r["source"], r["wave"]) for r in rows] == [
        (s, w) for s in ("CA", "SUMO") for w in waves
    ]
    assert all(r["verdict"] == "agree within errors" for r in rows)
