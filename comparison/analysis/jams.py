"""Jam onset and dissolution per detector; queues and the upstream speed of their fronts.

An interval is *jammed* by the rule of :class:`mchca.JamCriteria`: by default when its mean
speed is below ``speed_below_km_h`` (an interval with no vehicle counts as free). A
detector's *onset* is the start of the first run of at least ``min_intervals`` jammed
intervals, or of a shorter run cut off by the end of the data (flagged
``onset_censored``); its *dissolution* the start of the next run of at least
``min_intervals`` free ones (NaN: still jammed when the data end, ``ongoing_at_end``).

A *queue* is the chain of neighbouring jammed detectors that a jam reaches while growing
upstream from a bottleneck: onsets never get earlier going upstream. Its *front* is a
straight line of onset time against position fitted over the chain, when the chain has at
least ``MIN_FRONT_DETECTORS`` detectors and the fit is clearer than its uncertainty.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import pandas as pd

from mchca import jammed_intervals, km_h_to_m_s

if TYPE_CHECKING:
    from comparison.analysis.align import Aligned
    from mchca import JamCriteria

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

MIN_FRONT_DETECTORS = 3
"""A front is fitted over at least this many detectors (two points always fit a line)."""

_M_PER_MIN_TO_KM_H = 1.0 / (60.0 * km_h_to_m_s(1.0))
"""1 m/min in km/h (0.06), by way of the one conversion module."""


def first_run(flags: BoolArray, length: int, start: int = 0, *, to_end: bool = False) -> int:
    """Return where the first run of ``length`` True values at or after ``start`` begins.

    With ``to_end``, a shorter run that reaches the end of ``flags`` counts too. -1 if none.
    """
    run = 0
    for index in range(start, flags.size):
        run = run + 1 if flags[index] else 0
        if run >= length:
            return index - length + 1
    if to_end and run > 0:
        return flags.size - run
    return -1


def detector_jams(aligned: Aligned, source: str, criteria: JamCriteria) -> pd.DataFrame:
    """Find each detector's jam in one source of ``aligned``.

    Returns one row per detector: ``detector``, ``position_m``, ``onset_min``,
    ``dissolution_min`` (NaN if none), ``jammed_min`` (total jammed time, min) and the
    censoring flags: ``jammed_from_start`` (jammed in the first interval already: a standing
    bottleneck such as the booths, or a jam older than the data), ``onset_censored`` (the
    jam starts too close to the end to last ``min_intervals``) and ``ongoing_at_end``
    (no dissolution before the data end).
    """
    grid = aligned.grids[source]
    t_start_min = aligned.t_start_min
    flags = jammed_intervals(grid["density_veh_km_lane"], grid["speed_km_h"], criteria)
    rows = []
    for index, detector in enumerate(aligned.detectors):
        row = flags[index]
        onset_index = first_run(row, criteria.min_intervals, to_end=True)
        onset = dissolution = math.nan
        if onset_index >= 0:
            onset = float(t_start_min[onset_index])
            clear_index = first_run(~row, criteria.min_intervals, onset_index)
            if clear_index >= 0:
                dissolution = float(t_start_min[clear_index])
        jammed = onset_index >= 0
        rows.append(
            {
                "detector": detector,
                "position_m": float(aligned.positions_m[index]),
                "onset_min": onset,
                "dissolution_min": dissolution,
                "jammed_min": float(row.sum()) * aligned.interval_min,
                "jammed_from_start": onset_index == 0,
                "onset_censored": jammed
                and bool(row[onset_index:].all())
                and row.size - onset_index < criteria.min_intervals,
                "ongoing_at_end": jammed and math.isnan(dissolution),
            }
        )
    return pd.DataFrame(rows)


def censoring_note(row: pd.Series) -> str:
    """Words for how the data cut a detector's jam off ('' when they do not)."""
    notes = []
    if bool(row.get("jammed_from_start", False)):
        notes.append("jammed from the first interval")
    if bool(row.get("onset_censored", False)):
        notes.append("starts in the last interval(s): cut off by the end of the data")
    elif bool(row.get("ongoing_at_end", False)):
        notes.append("still jammed when the data end")
    return "; ".join(notes)


@dataclass(frozen=True)
class FrontFit:
    """A straight line of onset time against position: the front of one queue.

    ``speed_km_h`` is positive for a front moving upstream; ``speed_se_km_h`` its standard
    error; t = ``intercept_min`` + ``slope_min_per_m`` x.
    """

    speed_km_h: float
    speed_se_km_h: float
    intercept_min: float
    slope_min_per_m: float

    def onset_at(self, position_m: FloatArray) -> FloatArray:
        """Fitted onset times (min) at ``position_m``."""
        result: FloatArray = self.intercept_min + self.slope_min_per_m * position_m
        return result


NO_FRONT = FrontFit(math.nan, math.nan, math.nan, math.nan)
"""The front of a source without one."""


@dataclass(frozen=True)
class Queue:
    """One queue: its chain of detectors (downstream first), their onsets and its front.

    ``front`` is None when no front can be stated; ``no_front`` then says why.
    """

    detectors: tuple[str, ...]
    positions_m: tuple[float, ...]
    onsets_min: tuple[float, ...]
    front: FrontFit | None
    no_front: str = ""

    @property
    def head_m(self) -> float:
        """Position of the most downstream detector: the queue's bottleneck end (m)."""
        return self.positions_m[0]

    @property
    def tail_m(self) -> float:
        """Position of the furthest upstream detector the queue reached (m)."""
        return self.positions_m[-1]

    @property
    def length_m(self) -> float:
        """Distance from the head detector to the tail detector (m)."""
        return self.head_m - self.tail_m

    @property
    def tail_reached_min(self) -> float:
        """When the queue reached its tail detector (min)."""
        return self.onsets_min[-1]


def find_queues(
    jams: pd.DataFrame, interval_min: float, *, tolerance_min: float = 0.0
) -> tuple[Queue, ...]:
    """Split the jammed detectors of one source into queues, downstream first.

    Walking upstream, a queue goes on while the detectors jam and their onsets do not get
    earlier (by more than ``tolerance_min``); a free detector ends it, and an earlier onset
    starts another queue (that of a bottleneck further upstream). Detectors jammed from the
    first interval (a standing bottleneck such as the booths) have no onset to fit and end
    a queue too. Each queue of at least ``MIN_FRONT_DETECTORS`` gets a front
    (:func:`fit_front`).
    """
    order = np.argsort(jams["position_m"].to_numpy(dtype=float))[::-1]
    onsets = jams["onset_min"].to_numpy(dtype=float)
    standing = jams["jammed_from_start"].to_numpy(dtype=bool)
    chains: list[list[int]] = []
    chain: list[int] = []
    for row in (int(i) for i in order):
        if not np.isfinite(onsets[row]) or standing[row]:
            if chain:
                chains.append(chain)
            chain = []
            continue
        if chain and onsets[row] < onsets[chain[-1]] - tolerance_min:
            chains.append(chain)
            chain = []
        chain.append(row)
    if chain:
        chains.append(chain)
    return tuple(_queue(jams.iloc[c], interval_min) for c in chains)


def _queue(rows: pd.DataFrame, interval_min: float) -> Queue:
    detectors = tuple(str(d) for d in rows["detector"])
    positions = tuple(float(x) for x in rows["position_m"])
    onsets = tuple(float(t) for t in rows["onset_min"])
    front, reason = fit_front(np.asarray(positions), np.asarray(onsets), interval_min)
    return Queue(detectors, positions, onsets, front, reason)


def fit_front(
    position_m: FloatArray, onset_min: FloatArray, interval_min: float
) -> tuple[FrontFit | None, str]:
    """Fit onset time against position over one queue's chain; (front, '') or (None, why).

    Least squares t = a + b x; front speed = -1/b. The timing error of each onset is the
    residual scatter, but never less than that of reading it off intervals of
    ``interval_min`` (interval / sqrt(12)); it is carried to the speed's standard error. No
    front is stated for fewer than ``MIN_FRONT_DETECTORS`` detectors, for onsets that are
    all equal (the chain jammed at once), or when the uncertainty is not below the speed.
    """
    x = np.asarray(position_m, dtype=float)
    t = np.asarray(onset_min, dtype=float)
    if x.size < MIN_FRONT_DETECTORS:
        return None, (
            f"{x.size} detector(s) in the queue; a front needs at least {MIN_FRONT_DETECTORS}"
        )
    slope, intercept = np.polyfit(x, t, 1)
    if not slope < 0:
        return None, f"the onsets do not grow upstream (all at {t.min():g} min or later)"
    residual = t - (intercept + slope * x)
    dof = x.size - 2
    scatter = float(residual @ residual) / dof
    timing_var = max(scatter, interval_min**2 / 12.0)
    slope_se = math.sqrt(timing_var / float(((x - x.mean()) ** 2).sum()))
    speed = -_M_PER_MIN_TO_KM_H / float(slope)
    speed_se = _M_PER_MIN_TO_KM_H * slope_se / float(slope) ** 2
    if speed_se >= speed:
        return None, (
            f"the fit gives {speed:.1f} ± {speed_se:.1f} km/h: its uncertainty is not "
            "below its value"
        )
    return FrontFit(speed, speed_se, float(intercept), float(slope)), ""


def main_queue(queues: tuple[Queue, ...]) -> Queue | None:
    """The queue with the most detectors (ties: the most downstream); None if no queue."""
    if not queues:
        return None
    return max(queues, key=lambda q: (len(q.detectors), q.head_m))
