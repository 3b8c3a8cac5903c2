"""A model run sampled at stations is an observation whose truth is known: the model's grid.

The CA's own 100 m x 1 min speed grid of a queue at a lane drop is read at stations 1-2 km
apart, as loops would see it, reconstructed by adaptive smoothing, and held against the
whole grid; the old step fill (each station's speed over the stretch to the next one) is
held against it too.
"""

from __future__ import annotations

import numpy as np
import pytest

from comparison.observed.reconstruct import reconstruct
from mchca import run_study, topology_from_dict

STATION_GAPS_M = (1000.0, 2000.0)
"""Stations 1-2 km apart, as on the motorways the method was made for."""


@pytest.fixture(scope="module")
def queue_grid():
    """A three-lane road that drops to two at km 11, loaded past the drop's capacity."""
    topology = topology_from_dict(
        {
            "road": {"name": "lane drop", "length_m": 14_000.0},
            "sections": [
                {"start_m": 0.0, "end_m": 11_000.0, "lanes": 3},
                {"start_m": 11_000.0, "end_m": 14_000.0, "lanes": 2},
            ],
            "detectors": [{"id": "D1", "position_m": 500.0}],
            "demand": {
                "warmup": 300,
                "periods": [
                    {"duration_min": 20.0, "inflow_veh_h": 3000.0},
                    {"duration_min": 50.0, "inflow_veh_h": 6600.0},
                ],
            },
        },
        "queue grid",
    )
    return run_study(topology, seed=3).spacetime


def test_a_sampled_model_grid_is_reconstructed_better_than_a_step_fill(queue_grid):
    grid = queue_grid
    speed = grid.speed_km_h
    assert np.nanmin(speed) < 20.0  # the drop does queue: there is something to reconstruct
    rng = np.random.default_rng(7)
    gaps = rng.uniform(*STATION_GAPS_M, size=12)
    stations = np.cumsum(np.r_[50.0, gaps])
    stations = stations[stations < grid.position_m[-1]]
    columns = np.searchsorted(grid.position_m, stations, side="right") - 1
    observed = speed[:, columns]
    field = reconstruct(
        grid.position_m[columns],
        grid.t_start_min,
        observed,
        bin_m=grid.bin_m,
        length_m=float(grid.position_m[-1] + grid.bin_m),
    )
    inside = (grid.position_m >= stations[0]) & (grid.position_m <= stations[-1])
    truth = speed[:, inside]
    known = np.isfinite(truth)
    owner = np.searchsorted(stations, grid.position_m[inside], side="right") - 1
    step = observed[:, owner]
    smooth = field.speed_km_h[:, inside]
    err_smooth = np.sqrt(np.nanmean((smooth - truth)[known] ** 2))
    err_step = np.sqrt(np.nanmean((step - truth)[known] ** 2))
    assert err_smooth <= 0.7 * err_step, (err_smooth, err_step)
