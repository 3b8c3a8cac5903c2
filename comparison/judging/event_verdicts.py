"""Expectations for events, judged on a source's per-detector jams.

Three kinds, each a plain function of the jam table (columns ``detector``,
``position_m``, ``onset_min``, ``dissolution_min``: :func:`comparison.analysis.jams.detector_jams`)
and the event's place and time, so the expectations-as-data work can hook them up:

- :func:`queue_forms`: a queue forms upstream of the event within N min of its start;
- :func:`queue_clears`: the event's queue clears within M min of its end;
- :func:`tail_reaches`: the queue's tail reaches a position (at or upstream of it).

The event's queue is what jams on the detectors upstream of ``from_m`` (within
``reach_m``) with an onset from the event's start on; a jam that was there before is not
the event's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import pandas as pd

DEFAULT_REACH_M = 20_000.0
"""How far upstream of an event its queue is looked for (m)."""


@dataclass(frozen=True)
class EventVerdict:
    """The verdict on one expectation: what was expected, what was measured."""

    expectation: str
    passed: bool
    measured: float
    """The figure judged (min or m; NaN when there is no queue)."""
    detail: str


def _failed(expectation: str, detail: str, measured: float = math.nan) -> EventVerdict:
    return EventVerdict(expectation, passed=False, measured=measured, detail=detail)


def event_queue(
    jams: pd.DataFrame,
    *,
    from_m: float,
    start_min: float,
    reach_m: float = DEFAULT_REACH_M,
) -> pd.DataFrame:
    """The detectors of the event's queue: upstream within ``reach_m``, jammed from its start.

    Ordered downstream first (nearest the event first).
    """
    x = jams["position_m"].to_numpy(dtype=float)
    onset = jams["onset_min"].to_numpy(dtype=float)
    mine = (x < from_m) & (x >= from_m - reach_m) & np.isfinite(onset) & (onset >= start_min)
    return jams[mine].sort_values("position_m", ascending=False)


def queue_forms(
    jams: pd.DataFrame,
    *,
    from_m: float,
    start_min: float,
    within_min: float,
    reach_m: float = DEFAULT_REACH_M,
) -> EventVerdict:
    """A queue forms upstream of the event within ``within_min`` of its start."""
    queue = event_queue(jams, from_m=from_m, start_min=start_min, reach_m=reach_m)
    expectation = f"a queue forms upstream of {from_m:g} m within {within_min:g} min"
    if queue.empty:
        return _failed(expectation, "no detector upstream jams")
    first = float(queue["onset_min"].min()) - start_min
    detector = str(queue.loc[queue["onset_min"].idxmin(), "detector"])
    detail = f"first jam at {detector}, {first:g} min after the start"
    return EventVerdict(expectation, passed=first <= within_min, measured=first, detail=detail)


def queue_clears(
    jams: pd.DataFrame,
    *,
    from_m: float,
    start_min: float,
    end_min: float,
    within_min: float,
    reach_m: float = DEFAULT_REACH_M,
) -> EventVerdict:
    """The event's queue clears (all its detectors dissolve) within ``within_min`` of the end."""
    queue = event_queue(jams, from_m=from_m, start_min=start_min, reach_m=reach_m)
    expectation = f"the queue clears within {within_min:g} min of the end ({end_min:g} min)"
    if queue.empty:
        return _failed(expectation, "no queue formed")
    dissolution = queue["dissolution_min"].to_numpy(dtype=float)
    if not np.isfinite(dissolution).all():
        stuck = ", ".join(queue.loc[~np.isfinite(dissolution), "detector"].astype(str))
        return _failed(expectation, f"still jammed at the end: {stuck}", math.inf)
    last = float(dissolution.max()) - end_min
    detail = f"last clears {last:g} min after the end"
    return EventVerdict(expectation, passed=last <= within_min, measured=last, detail=detail)


def tail_reaches(
    jams: pd.DataFrame,
    *,
    from_m: float,
    start_min: float,
    position_m: float,
    reach_m: float = DEFAULT_REACH_M,
) -> EventVerdict:
    """The queue's tail reaches ``position_m``: a detector at or upstream of it jams."""
    queue = event_queue(jams, from_m=from_m, start_min=start_min, reach_m=reach_m)
    expectation = f"the queue's tail reaches {position_m:g} m"
    if queue.empty:
        return _failed(expectation, "no queue formed")
    tail = float(queue["position_m"].min())
    detail = f"furthest jammed detector at {tail:g} m ({from_m - tail:g} m upstream)"
    return EventVerdict(expectation, passed=tail <= position_m, measured=tail, detail=detail)
