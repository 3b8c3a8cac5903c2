"""The claims table judges the paper's statements on synthetic sources with known behaviour."""

from __future__ import annotations

import numpy as np
import pytest

from comparison import CLAIMS, analyse
from comparison._align import Source, check_table
from comparison._claims import FAILS, HOLDS, NOT_APPLICABLE, rise_time_min
from comparison._synthetic import queue_table
from mchca import load_topology


@pytest.fixture(scope="module")
def topology():
    return load_topology()


def _positions(topology):
    return {d.id: d.position_m for d in topology.detectors}


def _with_inflow_rise(table, topology, delay_min_per_km=0.5):
    """Scale each detector's flow with the entrance inflow, arriving after a delay."""
    starts = np.cumsum([0.0] + [p.duration_min for p in topology.demand.periods])
    flows = [p.inflow_veh_h for p in topology.demand.periods]
    t_mid = (table["t_start_min"] + table["t_end_min"]) / 2
    arrival = t_mid - table["position_m"] / 1000.0 * delay_min_per_km
    index = np.clip(np.searchsorted(starts, arrival, side="right") - 1, 0, len(flows) - 1)
    table = table.copy()
    table["flow_veh_h"] = np.asarray(flows)[index]
    return table


def _source(name, table, topology, variant=None):
    run = {"source": name, "options": {"variant": variant}}
    return Source(name, check_table(table, name), run=run, topology=topology)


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
        zip(analysis.claims["claim"], analysis.claims["paperlike_verdict"], strict=True)
    )
    for claim in CLAIMS:
        expected = HOLDS if claim.scenario == "default" else NOT_APPLICABLE
        assert verdicts[claim.text] == expected, claim.text
    measured = dict(
        zip(analysis.claims["claim"], analysis.claims["paperlike_measured"], strict=True)
    )
    lag = float(measured["D10 sees the inflow rise about 15 min after D1"].split()[0])
    # built with a 15.25 min delay, resolved to within half a 5-min interval
    assert lag == pytest.approx(15.25, abs=2.5)


def test_a_source_that_jams_too_early_and_too_far_fails(topology):
    table = queue_table(
        _positions(topology), bottleneck_m=63_400.0, onset_min=100.0, front_speed_km_h=30.0
    )
    analysis = analyse([_source("early", table, topology)], topology=topology)
    verdicts = dict(zip(analysis.claims["claim"], analysis.claims["early_verdict"], strict=True))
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
    claims = analysis.claims.set_index("claim")
    assert claims.loc["Without the toll booth the road stays in free flow", "free_verdict"] == HOLDS
    assert claims.loc["Extra lanes do not remove the jam", "jam_verdict"] == HOLDS
    assert claims.loc["Extra lanes do not remove the jam", "free_verdict"] == NOT_APPLICABLE
    assert (
        claims.loc["D17 is free before minute 135 and jammed by minute 140", "jam_verdict"]
        == NOT_APPLICABLE
    )


def test_rise_time_is_the_halfway_crossing(topology):
    t_mid = np.arange(2.5, 360.0, 5.0)
    flow = np.where(t_mid < 80.0, 2000.0, 3500.0)  # one step at 80 min
    # the halfway level is crossed between the midpoints 77.5 and 82.5
    assert rise_time_min(flow, t_mid, topology) == pytest.approx(80.0)
