"""The toll booth realises its capacity: one booth lane, and whole plazas."""

import dataclasses
import json
import tomllib

import numpy as np
import pytest
from roads import SMALL_TOLL_TOML

from mchca import ModelParams, RoadLayout, load_topology, topology_from_dict
from mchca.ca import toll as _toll
from mchca.ca.study import toll_q_out
from mchca.ca.toll import calibrate_q_out, plaza_outflow, saturated_outflow_per_lane

PAPER = ModelParams(vmax=(5, 3), alpha=(0.75, 0.75), R=0.2, slow_share=0.2)


@pytest.mark.slow
@pytest.mark.parametrize("capacity", [214.0, 600.0, 1000.0])
def test_one_booth_lane_discharges_its_capacity(capacity):
    q_out = calibrate_q_out(capacity, PAPER, 3)
    assert 0.0 < q_out < 1.0
    # measured again with fresh random numbers, not the calibration's
    measured = saturated_outflow_per_lane(q_out, PAPER, 3, steps=60_000, seed=99)
    assert abs(measured - capacity) < 0.05 * capacity


def test_outflow_falls_as_the_booth_is_blocked_more_often():
    flows = [saturated_outflow_per_lane(q, PAPER, 3, steps=20_000) for q in (0.0, 0.4, 0.8)]
    assert flows[0] > flows[1] > flows[2]


def _plaza(topology, stretch_cells: int) -> RoadLayout:
    full = RoadLayout.from_topology(topology)
    return RoadLayout(
        cells=stretch_cells,
        lane_count=full.lane_count[-stretch_cells:],
        vlimit=full.vlimit[-stretch_cells:],
        keep_lane=full.keep_lane[-stretch_cells:],
    )


@pytest.mark.slow
@pytest.mark.parametrize("which", ["small", "mexico_cuernavaca"])
def test_saturated_plaza_discharges_the_toll_capacity(which):
    if which == "small":
        topology = topology_from_dict(tomllib.loads(SMALL_TOLL_TOML))
    else:
        topology = load_topology()
    params = ModelParams.from_topology(topology)
    q_out = toll_q_out(topology, params, RoadLayout.from_topology(topology))
    measured = plaza_outflow(_plaza(topology, 120), params, q_out, seed=4242)
    capacity = topology.toll.capacity_veh_h
    assert abs(measured - capacity) < 0.05 * capacity, measured


def test_without_the_plaza_rule_right_lane_preference_starves_booths():
    topology = load_topology(overrides={"model.plaza_keep_right": "true"})
    params = ModelParams.from_topology(topology)
    q_out = toll_q_out(topology, params, RoadLayout.from_topology(topology))
    measured = plaza_outflow(_plaza(topology, 120), params, q_out, seed=4242)
    assert measured < 0.9 * topology.toll.capacity_veh_h
    assert np.isfinite(measured)


@pytest.fixture
def toll_cache(monkeypatch: pytest.MonkeyPatch, tmp_path):
    """The calibration's disk cache in a fresh directory, the in-memory cache emptied."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    calibrate_q_out.cache_clear()
    yield tmp_path / "mchca" / _toll.TOLL_CACHE
    calibrate_q_out.cache_clear()


@pytest.mark.slow
def test_a_stored_calibration_is_the_one_computed(toll_cache):
    fresh = _toll.calibrate_q_out_uncached(600.0, PAPER, 3)
    assert calibrate_q_out(600.0, PAPER, 3) == fresh
    (entry,) = toll_cache.glob("*.json")
    calibrate_q_out.cache_clear()
    assert calibrate_q_out(600.0, PAPER, 3) == fresh  # read back, bit for bit
    entry.write_text('{"q_out": 0.5')  # damaged: ignored, computed again and rewritten
    calibrate_q_out.cache_clear()
    assert calibrate_q_out(600.0, PAPER, 3) == fresh
    assert json.loads(entry.read_text())["q_out"] == fresh


@pytest.mark.slow
def test_other_inputs_are_other_entries(toll_cache):
    q_600 = calibrate_q_out(600.0, PAPER, 3)
    q_slow = calibrate_q_out(600.0, dataclasses.replace(PAPER, R=0.3), 3)
    assert len(list(toll_cache.glob("*.json"))) == 2
    assert q_slow != q_600
