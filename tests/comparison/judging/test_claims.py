"""The claims table judges a topology's expectations on synthetic sources with known
behaviour: the default's come from its file, a road without expectations gets none."""

from __future__ import annotations

import numpy as np
import pytest
from roads import CLOSURE, closure_road
from synthetic import queue_table

from comparison import JamCriteria, analyse
from comparison.analysis.align import Source, check_table, source_from_record
from comparison.judging.verdicts import (
    _MEASURES,
    FAILS,
    HOLDS,
    NOT_APPLICABLE,
    demand_delay_min,
    scheduled_inflow,
)
from mchca import load_topology, run_study, topology_from_dict
from mchca.topology.expectations import KINDS
from mchca.topology.load import read_topology_dict

TODAYS_CLAIMS = (
    "D1 / D2 never jam under Table 1",
    "D10 never jams under Table 1",
    "D10 sees the inflow rise about 15 min after D1",
    "D17 is free before minute 135 and jammed by minute 140",
    "The jam spreads upstream and reaches D15 at about minute 155",
    "Without the toll booth the road stays in free flow",
    "Extra lanes do not remove the jam",
)
"""The claims the suite checked in code before they moved into mexico_cuernavaca.toml."""
INCIDENT_CLAIMS = (
    "Under incident a queue forms behind the closure while it lasts",
    "Under incident the closure's queue is gone within 30 min of the lanes reopening",
)
"""What the incident variant is built to show (the project's design, not the paper's)."""
VARIANT_CLAIMS = {
    TODAYS_CLAIMS[5]: "no_toll",
    TODAYS_CLAIMS[6]: "extra_lane",
    **dict.fromkeys(INCIDENT_CLAIMS, "incident"),
}


@pytest.fixture(scope="module")
def topology():
    return load_topology()


def _positions(topology):
    return {d.id: d.position_m for d in topology.detectors}


def _with_inflow_rise(table, topology, delay_min_per_km=0.5):
    """Make each detector's flow the entrance inflow, arriving after a delay."""
    table = table.copy()
    for _, rows in table.groupby("detector"):
        delay = float(rows["position_m"].iloc[0]) / 1000.0 * delay_min_per_km
        table.loc[rows.index, "flow_veh_h"] = scheduled_inflow(
            rows["t_start_min"].to_numpy(), rows["t_end_min"].to_numpy(), topology, delay
        )
    return table


def _source(name, table, topology, variant=None):
    run = {"source": name, "options": {"variant": variant}}
    return Source(name, check_table(table, name), run=run, topology=topology)


def test_the_default_topology_carries_the_same_claims_as_before(topology):
    claims = (*TODAYS_CLAIMS, *INCIDENT_CLAIMS)
    assert tuple(e.statement() for e in topology.expectations) == claims
    assert {e.statement(): e.under_variant for e in topology.expectations} == {
        text: VARIANT_CLAIMS.get(text) for text in claims
    }
    sources = {e.statement(): e.source for e in topology.expectations}
    assert all(sources[c].startswith("[paper]") for c in TODAYS_CLAIMS)
    assert all(sources[c].startswith("[mchca]") for c in INCIDENT_CLAIMS)


def test_paper_like_source_satisfies_the_default_claims(topology):
    # D17 (63.4 km) jams at 135 min; a 12 km/h front reaches D15 (60.5 km) 14.5 min later.
    table = queue_table(
        _positions(topology),
        bottleneck_m=63_400.0,
        onset_min=135.0,
        front_speed_km_h=12.0,
        reach_m=40_000.0,
    )
    table = _with_inflow_rise(table, topology)
    analysis = analyse([_source("paperlike", table, topology)], topology=topology)
    verdicts = dict(
        zip(analysis.verdicts["claim"], analysis.verdicts["paperlike_verdict"], strict=True)
    )
    assert list(analysis.verdicts["claim"]) == [*TODAYS_CLAIMS, *INCIDENT_CLAIMS]
    for text in (*TODAYS_CLAIMS, *INCIDENT_CLAIMS):
        expected = NOT_APPLICABLE if text in VARIANT_CLAIMS else HOLDS
        assert verdicts[text] == expected, text
    measured = dict(
        zip(analysis.verdicts["claim"], analysis.verdicts["paperlike_measured"], strict=True)
    )
    lag = float(measured[TODAYS_CLAIMS[2]].split()[0])
    assert lag == pytest.approx(15.25, abs=0.5)  # built with 0.5 min/km: 30.5 km, 15.25 min


def test_a_source_that_jams_too_early_and_too_far_fails(topology):
    table = queue_table(
        _positions(topology), bottleneck_m=63_400.0, onset_min=100.0, front_speed_km_h=30.0
    )
    analysis = analyse([_source("early", table, topology)], topology=topology)
    verdicts = dict(
        zip(analysis.verdicts["claim"], analysis.verdicts["early_verdict"], strict=True)
    )
    assert verdicts["D17 is free before minute 135 and jammed by minute 140"] == FAILS
    assert verdicts["D10 never jams under Table 1"] == FAILS
    assert verdicts["D1 / D2 never jam under Table 1"] == FAILS


def test_variant_claims_are_judged_on_their_variant_only(topology):
    free = queue_table(_positions(topology), bottleneck_m=0.0, onset_min=1e9, front_speed_km_h=12.0)
    jam = queue_table(
        _positions(topology), bottleneck_m=63_400.0, onset_min=135.0, front_speed_km_h=12.0
    )
    analysis = analyse(
        [_source("free", free, topology, "no_toll"), _source("jam", jam, topology, "extra_lane")],
        topology=topology,
    )
    claims = analysis.verdicts.set_index("claim")
    assert claims.loc["Without the toll booth the road stays in free flow", "free_verdict"] == HOLDS
    assert claims.loc["Extra lanes do not remove the jam", "jam_verdict"] == HOLDS
    assert claims.loc["Extra lanes do not remove the jam", "free_verdict"] == NOT_APPLICABLE
    assert (
        claims.loc["D17 is free before minute 135 and jammed by minute 140", "jam_verdict"]
        == NOT_APPLICABLE
    )


def test_demand_delay_recovers_a_known_delay(topology):
    rng = np.random.default_rng(4)
    t_start = np.arange(0.0, 360.0, 5.0)
    t_end = t_start + 5.0
    flow = 1.1 * scheduled_inflow(t_start, t_end, topology, 16.0) + 100.0
    noisy = flow * (1 + 0.2 * rng.standard_normal(flow.size))  # platoon-like scatter
    delay, error = demand_delay_min(flow, t_start, t_end, topology)
    assert delay == pytest.approx(16.0, abs=0.25)
    assert error == pytest.approx(0.0, abs=0.25)
    delay, error = demand_delay_min(noisy, t_start, t_end, topology)
    assert 0.5 < error < 10.0
    assert abs(delay - 16.0) <= 3 * error


def test_scheduled_inflow_averages_the_step_over_each_interval(topology):
    # the first step (2000 -> 2500 veh/h at 60 min), delayed by 2.5 min
    averaged = scheduled_inflow(
        np.array([55.0, 60.0, 65.0]), np.array([60.0, 65.0, 70.0]), topology, 2.5
    )
    np.testing.assert_allclose(averaged, [2000.0, 2250.0, 2500.0])


def test_a_road_without_expectations_gets_no_claims_and_no_variant_verdict():
    data, _ = read_topology_dict()
    data.pop("toll")
    data.pop("expectations")
    no_toll = topology_from_dict(data)
    free = queue_table(_positions(no_toll), bottleneck_m=0.0, onset_min=1e9, front_speed_km_h=12.0)
    source = Source("free", check_table(free, "free"), run={"source": "ca", "options": {}})
    analysis = analyse([source], topology=no_toll)
    assert analysis.verdicts.empty
    assert analysis.variants == {"free": None}  # the road as given, not "no_toll"


def test_the_speed_rule_leaves_a_dense_moving_state_out_of_the_claims(topology):
    # D10 (31 km, just past the two-lane stretch) carries 56 veh/km/lane at 60 km/h from
    # minute 90 on: moving high flow. The old rule (speed or density) called it a jam.
    table = queue_table(
        _positions(topology), bottleneck_m=63_400.0, onset_min=135.0, front_speed_km_h=12.0
    )
    dense = (table["detector"] == "D10") & (table["t_start_min"] >= 90.0)
    table.loc[dense, ["density_veh_km_lane", "speed_km_h"]] = (56.0, 60.0)
    source = _source("dense", table, topology)
    analysis = analyse([source], topology=topology)
    verdicts = analysis.verdicts.set_index("claim")["dense_verdict"]
    assert verdicts[TODAYS_CLAIMS[1]] == HOLDS
    assert analysis.rule_moves == (
        (
            "D10 never jams under Table 1 (dense): holds by speed (D10: no jam); does not hold "
            "by speed or density (D10 jams at 90 min)"
        ),
    )
    old = analyse([source], topology=topology, criteria=JamCriteria(rule="speed_or_density"))
    assert old.verdicts.set_index("claim").loc[TODAYS_CLAIMS[1], "dense_verdict"] == FAILS


def test_a_jam_cut_off_by_the_end_of_the_data_counts_and_says_so(topology):
    table = queue_table(
        _positions(topology), bottleneck_m=0.0, onset_min=1e9, front_speed_km_h=12.0
    )
    last = (table["detector"] == "D10") & (table["t_start_min"] == table["t_start_min"].max())
    table.loc[last, "speed_km_h"] = 10.0
    analysis = analyse([_source("late", table, topology)], topology=topology)
    row = analysis.verdicts.set_index("claim").loc[TODAYS_CLAIMS[1]]
    assert row["late_verdict"] == FAILS
    assert row["late_measured"] == (
        "D10 jams at 355 min (starts in the last interval(s): cut off by the end of the data)"
    )


def test_jam_reaches_judges_the_delay_between_two_onsets():
    data, _ = read_topology_dict()
    data["expectations"] = [
        {
            "kind": "jam_reaches",
            "from_detector": "D17",
            "to_detector": "D15",
            "after_min": 15.0,
            "source": "test",
        },
        {"kind": "never_jams", "detectors": "D1", "source": "test"},
    ]
    road = topology_from_dict(data)
    # D17 at 63.4 km jams at 135 min; 12 km/h = 200 m/min reaches D15 (60.5 km) 14.5 min on
    table = queue_table(
        _positions(road),
        bottleneck_m=63_400.0,
        onset_min=135.0,
        front_speed_km_h=12.0,
        reach_m=40_000.0,
    )
    slow = queue_table(
        _positions(road),
        bottleneck_m=63_400.0,
        onset_min=135.0,
        front_speed_km_h=4.0,
        reach_m=40_000.0,
    )
    analysis = analyse([_source("fast", table, road), _source("slow", slow, road)], topology=road)
    claims = analysis.verdicts.set_index("claim")
    reach = "The jam reaches D15 about 15 min after D17"
    assert claims.loc[reach, "expected"] == "15 ± 5 min"
    assert claims.loc[reach, "fast_verdict"] == HOLDS
    assert claims.loc[reach, "fast_measured"] == "+15 min (D17 at 135 min, D15 at 150 min)"
    assert claims.loc[reach, "slow_verdict"] == FAILS
    assert claims.loc["D1 never jams", "fast_verdict"] == HOLDS


def test_slowing_at_the_booths_alone_is_not_a_jam_that_remains(topology):
    table = queue_table(
        _positions(topology), bottleneck_m=0.0, onset_min=1e9, front_speed_km_h=12.0
    )
    booths = table["detector"] == "D18"
    table.loc[booths, ["speed_km_h", "density_veh_km_lane"]] = (20.0, 50.0)
    analysis = analyse([_source("wide", table, topology, "extra_lane")], topology=topology)
    claims = analysis.verdicts.set_index("claim")
    row = claims.loc[TODAYS_CLAIMS[6]]
    assert row["wide_verdict"] == FAILS
    assert row["wide_measured"] == "D18 slow from the start"


CRASH = {**CLOSURE, "name": "crash"}
EVENT_EXPECTATIONS = (
    {"kind": "event_queue_forms", "event": "crash", "within_min": 5.0, "source": "s"},
    {"kind": "event_queue_clears", "event": "crash", "within_min": 10.0, "source": "s"},
    {"kind": "event_tail_reaches", "event": "crash", "position_m": 2400.0, "source": "s"},
    {"kind": "event_tail_reaches", "event": "crash", "position_m": 2000.0, "source": "s"},
    {"kind": "event_queue_forms", "event": "incident", "variant": "incident",
     "within_min": 5.0, "source": "s"},
)  # fmt: skip


@pytest.fixture(scope="module")
def closure_claims():
    """A real CA run of a one-lane closure, judged on the event expectations."""
    topology = closure_road([CRASH], EVENT_EXPECTATIONS)
    record = run_study(topology, seed=3)
    return analyse([source_from_record(record)]).verdicts


@pytest.mark.slow
def test_a_closure_queue_forms_reaches_back_and_clears_as_its_expectations_say(closure_claims):
    # 3600 veh/h into the one lane left (it passes about 2700): U1, 125 m upstream, jams
    # within minutes; by the end (15 min) the queue reaches U3 at 2375 m, not 2000 m; the
    # demand falls to 1000 veh/h then and the queue is gone within 10 min
    verdicts = list(closure_claims["ca_verdict"])
    assert verdicts[:4] == [HOLDS, HOLDS, HOLDS, FAILS]
    measured = list(closure_claims["ca_measured"])
    assert measured[0].startswith("first jam at U1")
    assert "furthest jammed detector at 2375 m" in measured[3]


def test_an_event_of_a_variant_is_not_judged_on_the_road_as_given(closure_claims):
    # the incident is what the variant adds: this road (as given) does not have it
    last = closure_claims.iloc[-1]
    assert last["scenario"] == "variant incident"
    assert last["ca_verdict"] == NOT_APPLICABLE
    assert last["ca_measured"] == "no event 'incident' on this road"


def test_every_kind_of_expectation_has_a_measurement():
    assert set(_MEASURES) == set(KINDS.values())
