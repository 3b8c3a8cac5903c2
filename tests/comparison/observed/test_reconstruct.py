"""Adaptive smoothing: the formula of the papers, a known field recovered, real days."""

from __future__ import annotations

import math

import numpy as np
import pytest

from comparison.observed.reconstruct import SmoothingParams, reconstruct

C_WAVE = -15.0  # km/h, the congested characteristic


def direct_asm(x_st, t_st, v, x_grid, t_grid, p):
    """The papers' formula evaluated point by point (slow; a reference for small grids)."""
    out = np.empty((t_grid.size, x_grid.size))
    for a, t in enumerate(t_grid):
        for b, x in enumerate(x_grid):
            fields = []
            for c in (p.c_free_km_h, p.c_cong_km_h):
                dx = (x - x_st[None, :]) / 1000.0
                dt = t - t_st[:, None] - dx / c * 60.0
                phi = np.exp(-np.abs(dx) / p.sigma_km - np.abs(dt) / p.tau_min)
                ok = np.isfinite(v)
                fields.append(np.sum(phi * np.where(ok, v, 0)) / np.sum(phi * ok))
            v_free, v_cong = fields
            w = 0.5 * (1 + math.tanh((p.v_crit_km_h - min(v_free, v_cong)) / p.dv_km_h))
            out[a, b] = w * v_cong + (1 - w) * v_free
    return out


def test_the_fast_evaluation_is_the_papers_formula():
    rng = np.random.default_rng(7)
    x_st = np.array([0.0, 1300.0, 2100.0, 4000.0])
    t_st = np.arange(40.0)
    v = rng.uniform(10, 120, (t_st.size, x_st.size))
    v[5:9, 2] = np.nan  # missing data carry no weight
    p = SmoothingParams(cutoff_sigmas=1e6)  # no cut-off: the formula exactly
    field = reconstruct(x_st, t_st, v, params=p, bin_m=250.0, step_min=1.0)
    centres = field.positions_m + 125.0
    expected = direct_asm(x_st, t_st, v, centres, field.times_min, p)
    np.testing.assert_allclose(field.speed_km_h, expected, rtol=1e-4, atol=1e-3)


def test_grid_is_t_by_x_with_bin_starts_and_interval_starts():
    x_st = np.array([0.0, 2000.0, 4950.0])
    t_st = 300.0 + np.arange(30.0)
    v = np.full((30, 3), 100.0)
    field = reconstruct(x_st, t_st, v, 2000.0 * np.ones((30, 3)))
    assert field.speed_km_h.shape == (30, 50)
    assert field.positions_m[0] == 0
    assert field.positions_m[1] == 100.0
    assert field.times_min[0] == 300.0
    assert field.times_min[-1] == 329.0
    np.testing.assert_allclose(field.speed_km_h, 100.0, rtol=1e-5)
    np.testing.assert_allclose(field.flow_veh_h, 2000.0, rtol=1e-5)
    np.testing.assert_allclose(field.density_veh_km, 20.0, rtol=1e-5)


def stop_and_go(x_m, t_min):
    """Free flow at 110 km/h around a congested region (6-16 km, 60-180 min) whose speed
    oscillates with waves of 18-min period moving upstream at 15 km/h."""
    x = np.asarray(x_m)[None, :] / 1000.0
    t = np.asarray(t_min)[:, None]
    wave = 35.0 - 25.0 * np.cos(2 * np.pi * (t - x / C_WAVE * 60.0) / 18.0)
    inside = (x >= 6) & (x < 16) & (t >= 60) & (t < 180)
    return np.where(inside, wave, 110.0)


def test_stop_and_go_is_reconstructed_far_better_than_a_step_fill():
    rng = np.random.default_rng(3)
    stations = np.cumsum(np.r_[0.0, rng.uniform(1000, 2000, 14)])  # 1-2 km apart
    times = np.arange(240.0)
    observed = stop_and_go(stations, times)
    field = reconstruct(stations, times, observed, bin_m=100.0)
    centres = field.positions_m + 50.0
    truth = stop_and_go(centres, field.times_min)
    # Step fill: each station's speed over the stretch to the next station downstream.
    owner = np.searchsorted(stations, centres, side="right") - 1
    step = observed[:, owner]
    inside = centres <= stations[-1]
    err_asm = np.sqrt(np.nanmean((field.speed_km_h - truth)[:, inside] ** 2))
    err_step = np.sqrt(np.mean((step - truth)[:, inside] ** 2))
    assert err_asm <= 0.7 * err_step, (err_asm, err_step)


def test_a_silent_station_is_bridged_by_its_neighbours():
    stations = np.array([0.0, 1000.0, 2000.0, 3000.0])
    times = np.arange(60.0)
    v = np.full((60, 4), 100.0)
    v[:, 1] = np.nan
    field = reconstruct(stations, times, v)
    assert np.isfinite(field.speed_km_h).all()
    np.testing.assert_allclose(field.speed_km_h, 100.0, rtol=1e-5)


def test_the_reconstruction_passes_through_the_real_data(real):
    # At each station's bin the field should stay close to what the station measured.
    bins = (real.positions_m // real.field.bin_m).astype(int)
    here = real.field.speed_km_h[:, bins]
    gap = np.abs(here - real.speed)
    assert np.nanmedian(gap) < 5.0
    assert np.isfinite(real.field.speed_km_h).all()


@pytest.mark.parametrize("bad", ["shape", "positions"])
def test_inconsistent_inputs_are_refused(bad):
    x = np.array([0.0, 1000.0])
    v = np.ones((5, 2))
    if bad == "shape":
        with pytest.raises(ValueError, match=r"\[t, station\]"):
            reconstruct(x, np.arange(5.0), np.ones((5, 3)))
    else:
        with pytest.raises(ValueError, match="increasing"):
            reconstruct(x[::-1], np.arange(5.0), v)
