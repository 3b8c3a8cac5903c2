"""Stylized facts of congested regions: the speed of their waves and the capacity drop.

(a) Congested waves. Inside a region, stop-and-go waves pass each detector in turn moving
upstream, so the speed series of an upstream station repeats its downstream neighbour's
with a lag of distance / wave speed. For each pair of neighbouring stations both inside a
region (between its tail and its head) the two 1-min speed series over the region's span,
each only while congested where ``congested_below_km_h`` is given (the report passes the
regions' threshold: the step of the queue's tail passing a station would otherwise lock the
lag to the tail's speed), are
cross-correlated (Pearson's r at each whole-minute lag, over the overlapping samples,
each de-meaned); the best lag is sought among those of physically plausible upstream wave
speeds (5-40 km/h by default), must be a local peak (else the true peak lies outside the
plausible range) with r >= 0.5 (a weaker peak is noise more often than a wave), and is
refined below the data's minute by a parabola through the peak and its two neighbours, so
the speed is not resolution-limited (at 400 m and 15 km/h the lag is 1.6 min). The pair's
speed is distance / lag. The summary is the median over pairs (robust to the odd pair
locked to a wrong wave), with the large-sample standard error of a median,
sqrt(pi/2) * std / sqrt(n) = 1.2533 std / sqrt(n).

(b) Discharge and capacity drop. While a region stands, the flow at the first station
downstream of its head is the queue's discharge (mean over the region's span). The capacity
before the breakdown is the highest sustained flow there: the maximum of a 15-min rolling
mean over the hour before the onset. The drop is capacity - discharge (veh/h and percent
of the capacity); typical motorway values are 5-30 %.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import pandas as pd

from mchca.units import M_PER_KM, MIN_PER_H

if TYPE_CHECKING:
    from collections.abc import Sequence

    from comparison.analysis.regions import CongestedRegion

FloatArray = npt.NDArray[np.float64]

MEDIAN_SE_FACTOR = math.sqrt(math.pi / 2.0)
"""Standard error of a median over that of a mean, for normal data (1.2533)."""


@dataclass(frozen=True, eq=False)
class WaveSpeeds:
    """Wave speeds (km/h, positive upstream) over station pairs.

    The median, its standard error, the number of pairs, and the pairs (``region, upstream,
    downstream, distance_m, lag_min, r, speed_km_h``).
    """

    median_km_h: float
    stderr_km_h: float
    n_pairs: int
    pairs: pd.DataFrame = field(repr=False)

    def for_region(self, region: int) -> WaveSpeeds:
        """The summary over one region's pairs (index into the regions given)."""
        return _summary(self.pairs[self.pairs["region"] == region].reset_index(drop=True))


PAIR_COLUMNS = ("region", "upstream", "downstream", "distance_m", "lag_min", "r", "speed_km_h")


def _summary(pairs: pd.DataFrame) -> WaveSpeeds:
    speeds = pairs["speed_km_h"].to_numpy(dtype=np.float64)
    n = speeds.size
    median = float(np.median(speeds)) if n else math.nan
    stderr = float(MEDIAN_SE_FACTOR * np.std(speeds, ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return WaveSpeeds(median, stderr, n, pairs)


def lagged_correlation(down: FloatArray, up: FloatArray, lag: int) -> tuple[float, int]:
    """Pearson's r of ``down[t]`` with ``up[t + lag]``, and the number of samples.

    Over the samples finite in both; r is NaN when either is constant or under 3 samples.
    """
    if abs(lag) >= min(down.size, up.size):
        return math.nan, 0
    if lag >= 0:
        a, b = down[: down.size - lag], up[lag:]
    else:
        a, b = down[-lag:], up[: up.size + lag]
    ok = np.isfinite(a) & np.isfinite(b)
    a, b = a[ok], b[ok]
    if a.size < 3:  # noqa: PLR2004 - a correlation needs a few samples
        return math.nan, int(a.size)
    a = a - a.mean()
    b = b - b.mean()
    den = math.sqrt(float(a @ a) * float(b @ b))
    return (float(a @ b) / den if den > 0 else math.nan), int(a.size)


def pair_lag(
    down: FloatArray,
    up: FloatArray,
    lag_min: float,
    lag_max: float,
    *,
    min_r: float = 0.5,
    min_samples: int = 20,
) -> tuple[float, float] | None:
    """Refined lag (samples) and peak r of ``up`` lagging ``down``, or None.

    The best correlation within [lag_min, lag_max] samples; None when it is no valid peak.
    """
    lo, hi = math.floor(lag_min), math.ceil(lag_max)
    lags = range(lo - 1, hi + 2)
    rs = {}
    for lag in lags:
        r, n = lagged_correlation(down, up, lag)
        rs[lag] = r if n >= min_samples else math.nan
    candidates = [lag for lag in range(lo, hi + 1) if math.isfinite(rs[lag])]
    if not candidates:
        return None
    best = max(candidates, key=lambda lag: rs[lag])
    r0, r_prev, r_next = rs[best], rs[best - 1], rs[best + 1]
    if r0 < min_r or not (math.isfinite(r_prev) and math.isfinite(r_next)):
        return None
    if r_prev > r0 or r_next > r0:
        return None  # the peak lies beyond the plausible range
    curvature = r_prev - 2.0 * r0 + r_next
    offset = 0.5 * (r_prev - r_next) / curvature if curvature < 0 else 0.0
    refined = best + offset
    if not lag_min <= refined <= lag_max:
        return None
    return refined, r0


def wave_speeds(
    positions_m: npt.ArrayLike,
    times_min: npt.ArrayLike,
    speed_km_h: npt.ArrayLike,
    regions: Sequence[CongestedRegion],
    *,
    names: Sequence[str] | None = None,
    min_r: float = 0.5,
    min_speed_km_h: float = 5.0,
    max_speed_km_h: float = 40.0,
    min_samples: int = 20,
    congested_below_km_h: float | None = None,
) -> WaveSpeeds:
    """Upstream wave speeds (km/h) from station speed series ``[t, station]``.

    Times regular (min); over neighbouring station pairs inside each region (see the
    module's notes). ``congested_below_km_h`` None: every sample of the span counts.
    """
    x = np.asarray(positions_m, dtype=np.float64)
    t = np.asarray(times_min, dtype=np.float64)
    v = np.asarray(speed_km_h, dtype=np.float64)
    if congested_below_km_h is not None:
        with np.errstate(invalid="ignore"):
            v = np.where(v < congested_below_km_h, v, np.nan)
    dt = float(t[1] - t[0])
    labels = list(names) if names is not None else [str(i) for i in range(x.size)]
    rows: list[dict[str, object]] = []
    for k, region in enumerate(regions):
        inside = np.flatnonzero((x >= region.tail_min_m) & (x <= region.head_m))
        span = (t >= region.start_min) & (t < region.end_min)
        for up, down in itertools.pairwise(inside):
            distance_km = (x[down] - x[up]) / M_PER_KM
            # Lags (samples) of the plausible wave speeds: slow waves take long.
            lag_lo = distance_km / max_speed_km_h * MIN_PER_H / dt
            lag_hi = distance_km / min_speed_km_h * MIN_PER_H / dt
            found = pair_lag(
                v[span, down], v[span, up], lag_lo, lag_hi, min_r=min_r, min_samples=min_samples
            )
            if found is None:
                continue
            lag, r = found
            rows.append(
                {
                    "region": k,
                    "upstream": labels[up],
                    "downstream": labels[down],
                    "distance_m": float(x[down] - x[up]),
                    "lag_min": lag * dt,
                    "r": r,
                    "speed_km_h": distance_km / (lag * dt / MIN_PER_H),
                }
            )
    return _summary(pd.DataFrame(rows, columns=list(PAIR_COLUMNS)))


@dataclass(frozen=True)
class Discharge:
    """A region's discharge and capacity drop at the first station downstream of its head.

    Flows in veh/h (all lanes), the drop also in percent of the capacity.
    """

    region: int
    station: str
    position_m: float
    discharge_veh_h: float
    capacity_veh_h: float
    drop_veh_h: float
    drop_pct: float


def capacity_drops(
    positions_m: npt.ArrayLike,
    times_min: npt.ArrayLike,
    flow_veh_h: npt.ArrayLike,
    regions: Sequence[CongestedRegion],
    *,
    names: Sequence[str] | None = None,
    window_min: float = 15.0,
    before_min: float = 60.0,
) -> list[Discharge]:
    """Discharge and capacity drop of each region, from station flows ``[t, station]``.

    See the module's notes. Regions with no station downstream of their head are left
    out; the capacity is NaN when the hour before the onset has under ``window_min`` of data.
    """
    x = np.asarray(positions_m, dtype=np.float64)
    t = np.asarray(times_min, dtype=np.float64)
    q = np.asarray(flow_veh_h, dtype=np.float64)
    dt = float(t[1] - t[0])
    width = max(1, round(window_min / dt))
    labels = list(names) if names is not None else [str(i) for i in range(x.size)]
    out: list[Discharge] = []
    for k, region in enumerate(regions):
        below = np.flatnonzero(x >= region.head_m)
        if below.size == 0:
            continue
        s = int(below[0])
        during = q[(t >= region.start_min) & (t < region.end_min), s]
        discharge = float(np.nanmean(during)) if np.isfinite(during).any() else math.nan
        before = q[(t >= region.start_min - before_min) & (t < region.start_min), s]
        rolling = (
            pd.Series(before).rolling(width, min_periods=width).mean().to_numpy(dtype=np.float64)
        )
        capacity = float(np.nanmax(rolling)) if np.isfinite(rolling).any() else math.nan
        drop = capacity - discharge
        out.append(
            Discharge(
                k,
                labels[s],
                float(x[s]),
                discharge,
                capacity,
                drop,
                100.0 * drop / capacity if capacity > 0 else math.nan,
            )
        )
    return out
