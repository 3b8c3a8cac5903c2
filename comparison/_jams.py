"""Jam onset and dissolution per detector; the upstream speed of the jam front per source.

An interval is *jammed* when its mean speed is below ``speed_below_km_h`` or its density
above ``density_above_veh_km_lane`` (an interval with no vehicle counts as free by speed).
A detector's *onset* is the start of the first interval of a run of at least
``min_intervals`` jammed intervals; its *dissolution* the start of the first interval of
the next run of at least ``min_intervals`` free ones (NaN if the jam outlasts the data).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import pandas as pd

from mchca._errors import OptionError
from mchca._units import km_h_to_m_s

if TYPE_CHECKING:
    from comparison._align import Aligned

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

_M_PER_MIN_TO_KM_H = 1.0 / (60.0 * km_h_to_m_s(1.0))
"""1 m/min in km/h (0.06), by way of the one conversion module."""


@dataclass(frozen=True)
class JamCriteria:
    """When a detector interval counts as jammed (defaults in docs/report.md)."""

    speed_below_km_h: float = 40.0
    density_above_veh_km_lane: float = 40.0
    min_intervals: int = 2

    def __post_init__(self) -> None:
        """Refuse criteria that cannot describe a jam."""
        if self.min_intervals < 1:
            msg = f"jam criteria: min_intervals must be >= 1, got {self.min_intervals}"
            raise OptionError(msg)
        if self.speed_below_km_h <= 0 or self.density_above_veh_km_lane <= 0:
            msg = "jam criteria: the speed and density thresholds must be positive"
            raise OptionError(msg)

    def describe(self) -> str:
        """One line for reports."""
        return (
            f"speed < {self.speed_below_km_h:g} km/h or density > "
            f"{self.density_above_veh_km_lane:g} veh/km/lane for at least "
            f"{self.min_intervals} consecutive intervals"
        )


def jammed_intervals(density: FloatArray, speed: FloatArray, criteria: JamCriteria) -> BoolArray:
    """Element-wise: is the interval jammed? (NaN speed = no vehicle = free by speed)."""
    slow = np.nan_to_num(speed, nan=np.inf) < criteria.speed_below_km_h
    dense = np.nan_to_num(density, nan=0.0) > criteria.density_above_veh_km_lane
    result: BoolArray = slow | dense
    return result


def first_run(flags: BoolArray, length: int, start: int = 0) -> int:
    """Return where the first run of ``length`` True values at or after ``start`` begins.

    -1 if there is none.
    """
    run = 0
    for index in range(start, flags.size):
        run = run + 1 if flags[index] else 0
        if run >= length:
            return index - length + 1
    return -1


def detector_jams(aligned: Aligned, source: str, criteria: JamCriteria) -> pd.DataFrame:
    """Find each detector's jam in one source of ``aligned``.

    Returns one row per detector: ``detector``, ``position_m``, ``onset_min``,
    ``dissolution_min`` (NaN if none), ``jammed_min`` (total jammed time, min) and
    ``jammed_from_start`` (jammed in the first interval already: a standing bottleneck, such
    as the booths themselves, rather than a queue that arrived).
    """
    grid = aligned.grids[source]
    t_start_min = aligned.t_start_min
    flags = jammed_intervals(grid["density_veh_km_lane"], grid["speed_km_h"], criteria)
    rows = []
    for index, detector in enumerate(aligned.detectors):
        row = flags[index]
        onset_index = first_run(row, criteria.min_intervals)
        onset = dissolution = math.nan
        if onset_index >= 0:
            onset = float(t_start_min[onset_index])
            clear_index = first_run(~row, criteria.min_intervals, onset_index)
            if clear_index >= 0:
                dissolution = float(t_start_min[clear_index])
        rows.append(
            {
                "detector": detector,
                "position_m": float(aligned.positions_m[index]),
                "onset_min": onset,
                "dissolution_min": dissolution,
                "jammed_min": float(row.sum()) * aligned.interval_min,
                "jammed_from_start": onset_index == 0,
            }
        )
    return pd.DataFrame(rows)


@dataclass(frozen=True)
class FrontFit:
    """The jam front of one source: a straight line of onset time against position.

    ``speed_km_h`` is positive for a front moving upstream; ``speed_se_km_h`` its standard
    error. ``queue_tail_m`` is the furthest upstream detector the jam reached,
    ``queue_length_m`` its distance from the jam's most downstream detector.
    """

    detectors: tuple[str, ...]
    speed_km_h: float
    speed_se_km_h: float
    intercept_min: float
    slope_min_per_m: float
    queue_tail_m: float
    queue_head_m: float
    queue_tail_reached_min: float

    @property
    def queue_length_m(self) -> float:
        """Distance from the most downstream to the most upstream jammed detector (m)."""
        return self.queue_head_m - self.queue_tail_m

    def onset_at(self, position_m: FloatArray) -> FloatArray:
        """Fitted onset times (min) at ``position_m``."""
        result: FloatArray = self.intercept_min + self.slope_min_per_m * position_m
        return result


NO_FRONT = FrontFit((), math.nan, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan)
"""The fit of a source in which fewer than two detectors jam."""


def jam_chain(jams: pd.DataFrame, tolerance_min: float) -> list[int]:
    """Return the row indices (downstream first) of the detectors of the main jam.

    That is the longest run of neighbouring detectors that all jam, with onsets that do not
    get earlier going upstream (within ``tolerance_min``).

    A queue growing from a bottleneck looks like this; an unrelated jam elsewhere does not
    join it. Detectors jammed from the first interval (a standing bottleneck such as the
    booths themselves) have no onset to fit and are left out. Ties go to the most
    downstream run.
    """
    order = np.argsort(jams["position_m"].to_numpy(dtype=float))[::-1]
    onsets = jams["onset_min"].to_numpy(dtype=float)
    if "jammed_from_start" in jams:
        onsets = np.where(jams["jammed_from_start"].to_numpy(dtype=bool), np.nan, onsets)
    best: list[int] = []
    for start, head in enumerate(order):
        if not np.isfinite(onsets[head]):
            continue
        chain = [int(head)]
        for row in order[start + 1 :]:
            if not np.isfinite(onsets[row]) or onsets[row] < onsets[chain[-1]] - tolerance_min:
                break
            chain.append(int(row))
        if len(chain) > len(best):
            best = chain
    return best


def fit_front(jams: pd.DataFrame, interval_min: float) -> FrontFit:
    """Fit onset time against position over the detectors of the main jam (:func:`jam_chain`).

    Least squares t = a + b x; front speed = -1/b. The timing error of each onset is the
    residual scatter, but never less than that of reading it off intervals of
    ``interval_min`` (interval / sqrt(12)); it is carried to the speed's standard error.
    """
    chain = jam_chain(jams, interval_min)
    if len(chain) < 2:  # noqa: PLR2004 - a line needs two points
        if len(chain) == 1:
            row = jams.iloc[chain[0]]
            pos, onset = float(row["position_m"]), float(row["onset_min"])
            return FrontFit(
                (str(row["detector"]),), math.nan, math.nan, math.nan, math.nan, pos, pos, onset
            )
        return NO_FRONT
    rows = jams.iloc[chain]
    x = rows["position_m"].to_numpy(dtype=float)
    t = rows["onset_min"].to_numpy(dtype=float)
    slope, intercept = np.polyfit(x, t, 1)
    residual = t - (intercept + slope * x)
    dof = x.size - 2
    scatter = float(residual @ residual) / dof if dof > 0 else 0.0
    timing_var = max(scatter, interval_min**2 / 12.0)
    slope_se = math.sqrt(timing_var / float(((x - x.mean()) ** 2).sum()))
    if slope == 0:
        speed = speed_se = math.inf
    else:
        speed = -_M_PER_MIN_TO_KM_H / float(slope)
        speed_se = _M_PER_MIN_TO_KM_H * slope_se / float(slope) ** 2
    tail = int(np.argmin(x))
    return FrontFit(
        tuple(str(d) for d in rows["detector"]),
        speed,
        speed_se,
        float(intercept),
        float(slope),
        float(x.min()),
        float(x.max()),
        float(t[tail]),
    )
