"""Space-time fields of speed, flow and density from stationary detectors: adaptive smoothing.

The method is Treiber and Helbing's adaptive smoothing method (ASM): M. Treiber and
D. Helbing, "Reconstructing the spatio-temporal traffic dynamics from stationary detector
data", Cooper@Rutgers 1(3) (2002); in the form of M. Treiber, A. Kesting and R. E. Wilson,
"Reconstructing the traffic state by fusion of heterogeneous data", Computer-Aided Civil
and Infrastructure Engineering 26 (2011) 408-419.

Why it works: perturbations in traffic travel along characteristics. In free flow they
move downstream at about the speed of the cars (c_free ~ 80 km/h); in congestion upstream
at an almost universal c_cong ~ -15 km/h. A plain isotropic smoothing between detectors
1-3 km apart smears a stop-and-go wave over the gap; smoothing *along* the characteristic
lines ``t - x/c`` instead carries each wave from one detector to the next at the right
speed. Two fields are made, one per characteristic speed::

    V_c(x, t) = sum_ij phi(x - x_i, t - t_j - (x - x_i)/c) v_ij / sum_ij phi(...)
    phi(x, t) = exp(-|x|/sigma - |t|/tau)

(sums over the non-missing data only), and blended by how congested the place is::

    w = 0.5 * (1 + tanh((V_crit - min(V_free, V_cong)) / dV))
    V = w V_cong + (1 - w) V_free

Flow is blended with the same weight w; the density is then flow / speed (veh/km over all
lanes), the hydrodynamic relation, rather than a third smoothing.

Speed: for station i and grid column x the kernel's space factor is one number and its time
factor is the exponential kernel shifted by s = (x - x_i)/c, a fraction of a data interval
in general. Writing the shifted lattice index as p = n + f (n whole, 0 <= f < 1)::

    sum_j exp(-|p - j| a) z_j = exp(-f a) C[n] + exp(f a) D[n],   a = dt / tau
    C[n] = sum_{j <= n} exp(-(n - j) a) z_j,   D[n] = sum_{j > n} exp(-(j - n) a) z_j

C and D are one causal and one anti-causal first-order recursion per station (exact, no
truncation in time), so the whole grid is a gather of C and D at n plus two weights: a few
array operations per station, none per grid point. Stations farther than ``cutoff_sigmas``
space widths from a column are skipped there (their weight is below exp(-cutoff)); the
source implementation cuts at 10 widths as well.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from mchca.units import M_PER_KM, MIN_PER_H

if TYPE_CHECKING:
    import pandas as pd

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class SmoothingParams:
    """Parameters of the adaptive smoothing method (the 2011 paper's values).

    ``c_free_km_h`` and ``c_cong_km_h``: characteristic speeds of free and congested
    traffic (positive downstream); ``sigma_km`` and ``tau_min``: the kernel's widths in space
    and time; ``v_crit_km_h`` and ``dv_km_h``: the crossover speed of the congested weight
    and the width of its transition; ``cutoff_sigmas``: stations farther than this many
    ``sigma_km`` from a position are ignored there.
    """

    c_free_km_h: float = 80.0
    c_cong_km_h: float = -15.0
    sigma_km: float = 0.6
    tau_min: float = 1.1
    v_crit_km_h: float = 80.0
    dv_km_h: float = 10.0
    cutoff_sigmas: float = 10.0


@dataclass(frozen=True)
class Reconstruction:
    """Fields on a regular grid, arrays ``[t, x]`` like the project's ``spacetime.npz``.

    ``positions_m`` are bin starts from 0 m (values are for the bin's centre), ``times_min``
    interval starts; speed in km/h, flow in veh/h over all lanes, density in veh/km over
    all lanes (flow / speed); ``congested_weight`` is the blend weight w (1: congested).
    NaN where no data lie within the cut-off.
    """

    positions_m: FloatArray
    times_min: FloatArray
    speed_km_h: FloatArray
    flow_veh_h: FloatArray
    density_veh_km: FloatArray
    congested_weight: FloatArray
    bin_m: float
    step_min: float


def _recursions(z: FloatArray, decay: float) -> tuple[FloatArray, FloatArray]:
    """C (causal, inclusive) and D (anti-causal, exclusive) of ``z[n, ...]`` along axis 0."""
    causal = np.empty_like(z)
    anti = np.empty_like(z)
    causal[0] = z[0]
    # A first-order recursion: a Python loop over time, vectorised over stations and
    # channels (about 1,700 steps of a few microseconds for a day).
    for n in range(1, z.shape[0]):
        causal[n] = z[n] + decay * causal[n - 1]
    anti[-1] = 0.0
    for n in range(z.shape[0] - 2, -1, -1):
        anti[n] = decay * (z[n + 1] + anti[n + 1])
    return causal, anti


def _check_inputs(
    positions_m: FloatArray, times_min: FloatArray, speed: FloatArray, flow: FloatArray
) -> float:
    """The data interval (min); shapes agree, positions increase, times are regular."""
    if speed.shape != (times_min.size, positions_m.size) or flow.shape != speed.shape:
        msg = (
            f"speed {speed.shape} and flow {flow.shape} must be [t, station] ="
            f" ({times_min.size}, {positions_m.size})"
        )
        raise ValueError(msg)
    if positions_m.size == 0 or np.any(np.diff(positions_m) <= 0):
        raise ValueError("station positions must be given and strictly increasing")
    if times_min.size < 2:  # noqa: PLR2004 - an interval needs two times
        raise ValueError("at least two times are needed")
    steps = np.diff(times_min)
    if not np.allclose(steps, steps[0]) or steps[0] <= 0:
        raise ValueError("times must be regular and increasing (fill gaps with NaN rows)")
    return float(steps[0])


def _kernel_sums(
    x_st: FloatArray,
    t_data: FloatArray,
    z: FloatArray,
    *,
    x_mid_km: FloatArray,
    t_grid: FloatArray,
    p: SmoothingParams,
) -> tuple[FloatArray, FloatArray]:
    """Kernel-weighted sums of channels ``z[t, station, channel]`` on the grid ``[t, x, ch]``.

    One along the free, one along the congested characteristics (see the module's notes).
    """
    dt = float(t_data[1] - t_data[0])
    ch = z.shape[-1]
    cutoff_km = p.cutoff_sigmas * p.sigma_km
    farthest_km = float(np.max(np.abs(x_mid_km[:, None] - x_st[None, :] / M_PER_KM)))
    reach_km = min(cutoff_km, farthest_km)
    max_shift = reach_km / min(abs(p.c_free_km_h), abs(p.c_cong_km_h)) * MIN_PER_H
    # Lattice padding so that every shifted index stays inside C and D.
    lead = math.ceil((max_shift + max(0.0, t_data[0] - t_grid[0])) / dt) + 2
    tail = math.ceil((max_shift + max(0.0, t_grid[-1] - t_data[-1])) / dt) + 2
    padded = np.concatenate([np.zeros((lead, *z.shape[1:])), z, np.zeros((tail, *z.shape[1:]))])
    a = dt / p.tau_min
    causal, anti = _recursions(padded, math.exp(-a))
    # Channel-major, one contiguous series per (station, channel): numpy's take on these
    # is several times faster than a fancy index over a short trailing channel axis.
    # float32 halves the memory traffic of the gathers, which are the whole cost (sums stay
    # accurate to about 1e-6 relative, far below the data's resolution).
    c_series = np.ascontiguousarray(np.moveaxis(causal, 0, -1), dtype=np.float32)
    d_series = np.ascontiguousarray(np.moveaxis(anti, 0, -1), dtype=np.float32)
    # Lattice coordinate of each grid time, before the shift.
    base = (t_grid - t_data[0]) / dt + lead

    fields: list[FloatArray] = []
    for c in (p.c_free_km_h, p.c_cong_km_h):
        acc = np.zeros((ch, t_grid.size, x_mid_km.size), dtype=np.float32)
        for i, xi in enumerate(x_st / M_PER_KM):
            dx = x_mid_km - xi
            inside = np.flatnonzero(np.abs(dx) <= cutoff_km)
            if inside.size == 0:
                continue
            cols = slice(int(inside[0]), int(inside[-1]) + 1)  # contiguous: |dx| is convex
            space = np.exp(-np.abs(dx[cols]) / p.sigma_km)
            shift = dx[cols] / c * MIN_PER_H / dt  # lattice units
            pos = base[:, None] - shift[None, :]
            n = np.floor(pos)
            f = pos - n
            idx = n.astype(np.intp)
            w_c = (np.exp(-f * a) * space).astype(np.float32)
            w_d = (np.exp(f * a) * space).astype(np.float32)
            for k in range(ch):
                target = acc[k, :, cols]
                target += w_c * np.take(c_series[i, k], idx)
                target += w_d * np.take(d_series[i, k], idx)
        fields.append(np.moveaxis(acc, 0, -1).astype(np.float64))
    return fields[0], fields[1]


def reconstruct(
    positions_m: npt.ArrayLike,
    times_min: npt.ArrayLike,
    speed_km_h: npt.ArrayLike,
    flow_veh_h: npt.ArrayLike | None = None,
    *,
    params: SmoothingParams | None = None,
    bin_m: float = 100.0,
    step_min: float = 1.0,
    length_m: float | None = None,
    start_min: float | None = None,
    end_min: float | None = None,
) -> Reconstruction:
    """Speed, flow and density fields ``[t, x]`` from station series ``[t, station]``.

    ``positions_m``: stations (m, increasing); ``times_min``: regular interval starts (min);
    NaN marks missing data. The grid covers [0, ``length_m``) (default: the last station,
    rounded up to a bin) and [``start_min``, ``end_min``) (default: the data's span).
    Without ``flow_veh_h`` the flow and density fields are NaN.
    """
    p = params or SmoothingParams()
    x_st = np.asarray(positions_m, dtype=np.float64)
    t_data = np.asarray(times_min, dtype=np.float64)
    v_data = np.asarray(speed_km_h, dtype=np.float64)
    q_data = (
        np.full_like(v_data, np.nan)
        if flow_veh_h is None
        else np.asarray(flow_veh_h, dtype=np.float64)
    )
    dt = _check_inputs(x_st, t_data, v_data, q_data)
    length = float(x_st[-1]) if length_m is None else length_m
    n_x = max(1, math.ceil(length / bin_m - 1e-9))
    start = float(t_data[0]) if start_min is None else start_min
    end = float(t_data[-1] + dt) if end_min is None else end_min
    n_t = max(1, math.ceil((end - start) / step_min - 1e-9))
    x_grid = np.arange(n_x, dtype=np.float64) * bin_m
    t_grid = start + np.arange(n_t, dtype=np.float64) * step_min
    x_mid_km = (x_grid + 0.5 * bin_m) / M_PER_KM

    # Channels: speed mask, masked speed, flow mask, masked flow (NaN = missing = weight 0);
    # one mask serves both where speed and flow are missing together (the usual case).
    v_ok = np.isfinite(v_data)
    q_ok = np.isfinite(q_data)
    shared_mask = bool(np.array_equal(v_ok, q_ok))
    planes = [v_ok, np.where(v_ok, v_data, 0.0)]
    planes += [np.where(q_ok, q_data, 0.0)] if shared_mask else [q_ok, np.where(q_ok, q_data, 0.0)]
    z = np.stack(planes, axis=-1).astype(np.float64)
    free, cong = _kernel_sums(x_st, t_data, z, x_mid_km=x_mid_km, t_grid=t_grid, p=p)

    def ratio(num: FloatArray, den: FloatArray) -> FloatArray:
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(den > 1e-12, num / den, np.nan)  # noqa: PLR2004 - no data

    v_free, v_cong = ratio(free[..., 1], free[..., 0]), ratio(cong[..., 1], cong[..., 0])
    qi, qm = (2, 0) if shared_mask else (3, 2)
    q_free, q_cong = ratio(free[..., qi], free[..., qm]), ratio(cong[..., qi], cong[..., qm])
    w = 0.5 * (1.0 + np.tanh((p.v_crit_km_h - np.fmin(v_free, v_cong)) / p.dv_km_h))
    speed = w * v_cong + (1.0 - w) * v_free
    flow = w * q_cong + (1.0 - w) * q_free
    with np.errstate(invalid="ignore", divide="ignore"):
        density = np.where(speed > 0, flow / speed, np.nan)
    return Reconstruction(x_grid, t_grid, speed, flow, density, w, bin_m, step_min)


def station_matrices(table: pd.DataFrame) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """A detector table as (positions_m, times_min, speed [t, station], flow [t, station]).

    Stations in order of position; times every interval from the first to the last start,
    NaN where a station has no row.
    """
    order = (
        table[["detector", "position_m"]].drop_duplicates().sort_values("position_m", kind="stable")
    )
    widths = (table["t_end_min"] - table["t_start_min"]).to_numpy(dtype=np.float64)
    dt = float(np.median(widths))
    t0 = float(table["t_start_min"].min())
    n_t = round((float(table["t_start_min"].max()) - t0) / dt) + 1
    times = t0 + np.arange(n_t, dtype=np.float64) * dt

    def wide(column: str) -> FloatArray:
        frame = table.pivot_table(
            index="t_start_min", columns="detector", values=column, dropna=False
        )
        frame = frame.reindex(index=times, columns=order["detector"])
        values: FloatArray = frame.to_numpy(dtype=np.float64)
        return values

    positions: FloatArray = order["position_m"].to_numpy(dtype=np.float64)
    return positions, times, wide("speed_km_h"), wide("flow_veh_h")
