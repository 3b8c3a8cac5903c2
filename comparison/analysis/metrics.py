"""Agreement between two aligned sources, per detector and overall (formulas in docs/report.md).

The first source of a pair is the *reference* (``ref``); differences are other - ref.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import pandas as pd

if TYPE_CHECKING:
    from comparison.analysis.align import Aligned
    from comparison.analysis.jams import FrontFit

FloatArray = npt.NDArray[np.float64]

GEH_GOOD = 5.0
"""GEH below this is the usual acceptance threshold for an hourly flow."""

MAX_LAG_MIN = 60.0
"""Cross-correlation lags are searched within +- this many minutes."""

_MIN_POINTS = 3


def geh(model_veh_h: FloatArray, count_veh_h: FloatArray) -> FloatArray:
    """GEH = sqrt(2 (M - C)^2 / (M + C)) of hourly flows M, C (veh/h); 0 where both are 0."""
    m = np.asarray(model_veh_h, dtype=float)
    c = np.asarray(count_veh_h, dtype=float)
    total = m + c
    with np.errstate(divide="ignore", invalid="ignore"):
        value = np.sqrt(2.0 * (m - c) ** 2 / total)
    result: FloatArray = np.where(total > 0, value, 0.0)
    return result


def hourly_flows(
    flow_veh_h: FloatArray, t_start_min: FloatArray, t_end_min: FloatArray
) -> FloatArray:
    """Hourly flows (veh/h) per detector from interval flows (detectors, intervals).

    Hour h covers [60 h, 60 (h + 1)) min from time 0; only hours the intervals fill
    completely are kept. The hourly flow is the vehicle count of that hour.
    """
    flows = np.atleast_2d(np.asarray(flow_veh_h, dtype=float))
    length_h = (t_end_min - t_start_min) / 60.0
    hour = np.floor(t_start_min / 60.0 + 1e-9).astype(int)
    inside = np.floor((t_end_min - 1e-9) / 60.0).astype(int) == hour
    hours = sorted({int(h) for h in hour[inside]})
    columns = []
    for h in hours:
        mask = inside & (hour == h)
        if not math.isclose(float(length_h[mask].sum()), 1.0, abs_tol=1e-6):
            continue
        columns.append((flows[:, mask] * length_h[mask]).sum(axis=1))
    if not columns:
        return np.empty((flows.shape[0], 0))
    return np.stack(columns, axis=1)


def _finite_pairs(a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray]:
    x = np.asarray(a, dtype=float).reshape(-1)
    y = np.asarray(b, dtype=float).reshape(-1)
    keep = np.isfinite(x) & np.isfinite(y)
    return x[keep], y[keep]


def rmse(a: FloatArray, b: FloatArray) -> float:
    """Root-mean-square difference over the pairs where both are finite (NaN if none)."""
    x, y = _finite_pairs(a, b)
    if x.size == 0:
        return math.nan
    return float(np.sqrt(np.mean((x - y) ** 2)))


def theil_u(a: FloatArray, b: FloatArray) -> float:
    """Theil's inequality coefficient U = RMSE / (RMS(a) + RMS(b)), 0 (equal) to 1."""
    x, y = _finite_pairs(a, b)
    if x.size == 0:
        return math.nan
    denominator = float(np.sqrt(np.mean(x**2)) + np.sqrt(np.mean(y**2)))
    if denominator == 0:
        return 0.0
    return float(np.sqrt(np.mean((x - y) ** 2))) / denominator


def lagged_correlation(a: FloatArray, b: FloatArray, lag: int) -> float:
    """Pearson correlation of a(t) with b(t + lag) over the overlap (NaN if undefined)."""
    x = np.asarray(a, dtype=float)
    y = np.asarray(b, dtype=float)
    if abs(lag) > x.size - _MIN_POINTS:
        return math.nan
    if lag >= 0:
        x, y = x[: x.size - lag], y[lag:]
    else:
        x, y = x[-lag:], y[: y.size + lag]
    x, y = _finite_pairs(x, y)
    if x.size < _MIN_POINTS or np.std(x) == 0 or np.std(y) == 0:
        return math.nan
    return float(np.corrcoef(x, y)[0, 1])


def best_lag(a: FloatArray, b: FloatArray, max_lag: int) -> tuple[int | None, float]:
    """Return the lag (intervals; > 0 when b runs behind a) of best correlation, and it.

    ``a`` and ``b`` may be 2-D (detectors, intervals): then the lag that maximises the mean
    correlation over detectors is returned. (None, NaN) if no lag gives a correlation.
    """
    xs = np.atleast_2d(a)
    ys = np.atleast_2d(b)
    best: tuple[int | None, float] = (None, math.nan)
    for lag in range(-max_lag, max_lag + 1):
        values = [lagged_correlation(x, y, lag) for x, y in zip(xs, ys, strict=True)]
        finite = [v for v in values if np.isfinite(v)]
        if not finite:
            continue
        score = float(np.mean(finite))
        current = best[1]
        if best[0] is None or score > current or (score == current and abs(lag) < abs(best[0])):
            best = (lag, score)
    return best


@dataclass(frozen=True)
class PairResult:
    """The agreement of ``other`` with ``ref``: ``per_detector`` rows and ``overall`` figures."""

    ref: str
    other: str
    per_detector: pd.DataFrame
    overall: dict[str, Any]

    @property
    def label(self) -> str:
        """``other vs ref``."""
        return f"{self.other} vs {self.ref}"


def compare_pair(
    aligned: Aligned,
    ref: str,
    other: str,
    jams: dict[str, pd.DataFrame],
    fronts: dict[str, FrontFit],
    *,
    max_lag_min: float = MAX_LAG_MIN,
) -> PairResult:
    """All agreement metrics of ``other`` against ``ref``."""
    a, b = aligned.grids[ref], aligned.grids[other]
    interval = aligned.interval_min
    max_lag = max(0, round(max_lag_min / interval))
    hourly_a = hourly_flows(a["flow_veh_h"], aligned.t_start_min, aligned.t_end_min)
    hourly_b = hourly_flows(b["flow_veh_h"], aligned.t_start_min, aligned.t_end_min)
    geh_values = geh(hourly_b, hourly_a)
    onset_a = jams[ref]["onset_min"].to_numpy(dtype=float)
    onset_b = jams[other]["onset_min"].to_numpy(dtype=float)
    rows = []
    for index, detector in enumerate(aligned.detectors):
        lag, corr = best_lag(
            a["density_veh_km_lane"][index], b["density_veh_km_lane"][index], max_lag
        )
        hours = geh_values[index]
        rows.append(
            {
                "detector": detector,
                "position_m": float(aligned.positions_m[index]),
                f"onset_{ref}_min": onset_a[index],
                f"onset_{other}_min": onset_b[index],
                "onset_diff_min": onset_b[index] - onset_a[index],
                "geh_share_lt5": float(np.mean(hours < GEH_GOOD)) if hours.size else math.nan,
                "rmse_density": rmse(
                    b["density_veh_km_lane"][index], a["density_veh_km_lane"][index]
                ),
                "theil_u_density": theil_u(
                    b["density_veh_km_lane"][index], a["density_veh_km_lane"][index]
                ),
                "rmse_speed": rmse(b["speed_km_h"][index], a["speed_km_h"][index]),
                "theil_u_speed": theil_u(b["speed_km_h"][index], a["speed_km_h"][index]),
                "lag_density_min": math.nan if lag is None else lag * interval,
                "lag_density_corr": corr,
            }
        )
    per_detector = pd.DataFrame(rows)
    both = np.isfinite(onset_a) & np.isfinite(onset_b)
    diffs = (onset_b - onset_a)[both]
    lag, corr = best_lag(a["density_veh_km_lane"], b["density_veh_km_lane"], max_lag)
    front_a, front_b = fronts[ref], fronts[other]
    ratio, ratio_se = _ratio(
        front_b.speed_km_h, front_b.speed_se_km_h, front_a.speed_km_h, front_a.speed_se_km_h
    )
    overall: dict[str, Any] = {
        "reference": ref,
        "compared": other,
        "detectors_jammed_both": int(both.sum()),
        f"detectors_jammed_only_{ref}": int((np.isfinite(onset_a) & ~both).sum()),
        f"detectors_jammed_only_{other}": int((np.isfinite(onset_b) & ~both).sum()),
        "onset_diff_mean_min": float(diffs.mean()) if diffs.size else math.nan,
        "onset_diff_mean_abs_min": float(np.abs(diffs).mean()) if diffs.size else math.nan,
        f"front_speed_{ref}_km_h": front_a.speed_km_h,
        f"front_speed_{other}_km_h": front_b.speed_km_h,
        "front_speed_ratio": ratio,
        "front_speed_ratio_se": ratio_se,
        "geh_share_lt5": float(np.mean(geh_values < GEH_GOOD)) if geh_values.size else math.nan,
        "detector_hours": int(geh_values.size),
        "rmse_density": rmse(b["density_veh_km_lane"], a["density_veh_km_lane"]),
        "theil_u_density": theil_u(b["density_veh_km_lane"], a["density_veh_km_lane"]),
        "rmse_speed": rmse(b["speed_km_h"], a["speed_km_h"]),
        "theil_u_speed": theil_u(b["speed_km_h"], a["speed_km_h"]),
        "lag_density_min": math.nan if lag is None else lag * interval,
        "lag_density_corr": corr,
    }
    return PairResult(ref, other, per_detector, overall)


def _ratio(top: float, top_se: float, bottom: float, bottom_se: float) -> tuple[float, float]:
    """Top / bottom with its first-order standard error (NaN where undefined)."""
    if not (np.isfinite(top) and np.isfinite(bottom)) or bottom == 0:
        return math.nan, math.nan
    ratio = top / bottom
    if top == 0:
        return ratio, math.nan
    relative = math.hypot(top_se / top, bottom_se / bottom)
    return ratio, abs(ratio) * relative
