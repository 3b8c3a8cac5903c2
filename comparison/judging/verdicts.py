"""A topology's expectations (mchca/topology/expectations.py) judged on each source.

An expectation of the topology as given is judged (holds / does not hold) on a run of
the topology as given (any observed source counts as one); an expectation about a
variant only on a run of that variant. Elsewhere its figure is still measured and shown,
marked "n/a". Where a figure cannot be measured (a detector missing, no schedule known)
the verdict is "not measurable".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from comparison.analysis.jams import censoring_note
from comparison.judging.event_verdicts import queue_clears, queue_forms, tail_reaches
from mchca import (
    EventQueueClears,
    EventQueueForms,
    EventTailReaches,
    JamReaches,
    LaneClosure,
    NeverJams,
    OnsetWindow,
    RiseReaches,
    SpeedLimit,
    VariantFree,
    VariantJamRemains,
)

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from comparison.analysis.align import Aligned
    from mchca import Expectation, Topology

FloatArray = npt.NDArray[np.float64]

HOLDS = "holds"
FAILS = "does not hold"
NOT_APPLICABLE = "n/a"
NOT_MEASURABLE = "not measurable"
AS_GIVEN = "as given"
"""The scenario label of a run of the topology as given (no variant)."""


def scenario_label(variant: str | None) -> str:
    """``as given``, or ``variant NAME``."""
    return AS_GIVEN if variant is None else f"variant {variant}"


@dataclass(frozen=True)
class Verdict:
    """What one source shows for one expectation."""

    measured: str
    verdict: str
    value: float = math.nan


@dataclass(frozen=True)
class SourceView:
    """What the judgement needs to know about one source."""

    name: str
    aligned: Aligned
    jams: pd.DataFrame
    topology: Topology | None
    """For the inflow schedule (rise_reaches)."""
    variant: str | None
    """The what-if the source ran (None: the topology as given)."""


Measurement = tuple[str, bool | None, float]
"""(measured figure in words, holds? (None: not measurable), value): a verdict's makings."""


def _row(view: SourceView, detector: str) -> pd.Series | None:
    rows = view.jams.loc[view.jams["detector"] == detector]
    return None if rows.empty else rows.iloc[0]


def _onset(view: SourceView, detector: str) -> float | None:
    row = _row(view, detector)
    return None if row is None else float(row["onset_min"])


def _describe_onset(view: SourceView, detector: str) -> str:
    row = _row(view, detector)
    if row is None or not np.isfinite(float(row["onset_min"])):
        return f"{detector}: no jam"
    note = censoring_note(row) if bool(row["onset_censored"]) else ""
    return f"{detector} jams at {float(row['onset_min']):g} min" + (f" ({note})" if note else "")


def _never_jams(entry: NeverJams, view: SourceView) -> Measurement:
    present = [d for d in entry.detectors if d in view.aligned.detectors]
    if not present:
        return f"no detector {' or '.join(entry.detectors)}", None, math.nan
    onsets = {d: _onset(view, d) for d in present}
    jammed = {d: o for d, o in onsets.items() if o is not None and np.isfinite(o)}
    if not jammed:
        return f"{', '.join(present)}: no jam", True, 0.0
    words = "; ".join(_describe_onset(view, d) for d in jammed)
    return words, False, float(min(jammed.values()))


def _onset_window(entry: OnsetWindow, view: SourceView) -> Measurement:
    onset = _onset(view, entry.detector)
    if onset is None:
        return f"no detector {entry.detector}", None, math.nan
    holds = bool(np.isfinite(onset) and entry.from_min <= onset <= entry.to_min)
    words = _describe_onset(view, entry.detector)
    before = _onset(view, entry.after) if entry.after is not None else None
    if before is not None and np.isfinite(before) and np.isfinite(onset):
        words += f" ({onset - before:+g} min after {entry.after})"
        holds = holds and onset > before
    return words, holds, onset


def _jam_reaches(entry: JamReaches, view: SourceView) -> Measurement:
    first, then = _onset(view, entry.from_detector), _onset(view, entry.to_detector)
    if first is None or then is None:
        missing = [d for d in entry.detectors_named() if _onset(view, d) is None]
        return f"no detector {', '.join(missing)}", None, math.nan
    if not (np.isfinite(first) and np.isfinite(then)):
        words = "; ".join(_describe_onset(view, d) for d in entry.detectors_named())
        return words, False, math.nan
    delay = then - first
    words = (
        f"{delay:+g} min ({entry.from_detector} at {first:g} min, "
        f"{entry.to_detector} at {then:g} min)"
    )
    return words, abs(delay - entry.after_min) <= entry.tolerance_min, delay


MAX_DELAY_MIN = 60.0
"""Delays of the demand wave are sought between 0 and this many minutes."""

_DELAY_STEP_MIN = 0.25
_MIN_FIT_POINTS = 4
_BOOTSTRAP_SAMPLES = 200
_BOOTSTRAP_SEED = 20240601
_FIT_AFTER_PEAK_MIN = 90.0
"""The delay fit uses the intervals up to this long after the busiest period ends: the
rise and the first falls of the schedule."""
_SAMPLES_PER_INTERVAL = 20


def scheduled_inflow(
    t_start_min: FloatArray, t_end_min: FloatArray, topology: Topology, delay_min: float
) -> FloatArray:
    """Return the entrance inflow schedule (veh/h), delayed, averaged over each interval.

    Before time 0 the warm-up runs at the first period's inflow; after the schedule, the
    last period's.
    """
    starts, flows = topology.demand.schedule()
    share = (np.arange(_SAMPLES_PER_INTERVAL) + 0.5) / _SAMPLES_PER_INTERVAL
    times = t_start_min[:, None] + share[None, :] * (t_end_min - t_start_min)[:, None]
    index = np.searchsorted(starts, times - delay_min, side="right") - 1
    averaged: FloatArray = flows[np.clip(index, 0, flows.size - 1)].mean(axis=1)
    return averaged


def demand_delay_min(
    flow_veh_h: FloatArray, t_start_min: FloatArray, t_end_min: FloatArray, topology: Topology
) -> tuple[float, float]:
    """Return how long the inflow schedule takes to reach a detector, +- (min; NaN: unclear).

    The delay d that best fits flow(t) = a + b * schedule(t - d), with a and b free (ramps
    and capacity scale the flow) and b > 0, by least squares over the intervals up to 90 min
    after the busiest period ends. Using every interval of the rise and the falls, not one
    crossing, steadies the estimate: platoons make single 5-min flows jump by a third. The
    standard error comes from refitting the best fit plus resampled residuals.
    """
    starts, flows = topology.demand.schedule()
    if flows.size < 2:  # noqa: PLR2004 - a rise needs two periods
        return math.nan, math.nan
    peak = int(np.argmax(flows))
    keep = (t_end_min <= starts[peak + 1] + _FIT_AFTER_PEAK_MIN) & np.isfinite(flow_veh_h)
    y = flow_veh_h[keep]
    delays = np.arange(0.0, MAX_DELAY_MIN + _DELAY_STEP_MIN, _DELAY_STEP_MIN)
    x = np.stack(
        [scheduled_inflow(t_start_min[keep], t_end_min[keep], topology, d) for d in delays]
    )
    x -= x.mean(axis=1, keepdims=True)
    sxx = (x**2).sum(axis=1)
    if y.size < _MIN_FIT_POINTS or not (sxx > 0).all():
        return math.nan, math.nan

    def best(samples: FloatArray) -> FloatArray:
        """Best delay index for each row of ``samples`` (-1 where no b > 0 fits)."""
        centred = samples - samples.mean(axis=1, keepdims=True)
        sxy = centred @ x.T
        explained = np.where(sxy > 0, sxy**2 / sxx, -np.inf)
        index: FloatArray = np.where(
            np.isfinite(explained).any(axis=1), explained.argmax(axis=1), -1
        ).astype(float)
        return index

    found = int(best(y[None, :])[0])
    if found < 0:
        return math.nan, math.nan
    slope = float(x[found] @ (y - y.mean())) / float(sxx[found])
    fitted = y.mean() + slope * x[found]
    residual = y - fitted
    rng = np.random.default_rng(_BOOTSTRAP_SEED)
    resampled = fitted + rng.choice(residual, size=(_BOOTSTRAP_SAMPLES, y.size))
    indices = best(resampled)
    spread = delays[indices[indices >= 0].astype(int)]
    return float(delays[found]), float(spread.std()) if spread.size else math.nan


def _rise_reaches(entry: RiseReaches, view: SourceView) -> Measurement:
    first, then = entry.from_detector, entry.to_detector
    missing = [d for d in (first, then) if d not in view.aligned.detectors]
    if missing:
        return f"no detector {', '.join(missing)}", None, math.nan
    if view.topology is None:
        return "no inflow schedule known", None, math.nan
    (d1, se1), (d2, se2) = (
        demand_delay_min(
            view.aligned.series(view.name, "flow_veh_h", d),
            view.aligned.t_start_min,
            view.aligned.t_end_min,
            view.topology,
        )
        for d in (first, then)
    )
    lag = d2 - d1
    if not np.isfinite(lag):
        return "no clear rise in the flow", None, math.nan
    words = (
        f"{lag:.1f} ± {math.hypot(se1, se2):.1f} min (the inflow reaches {first} after "
        f"{d1:.1f} min, {then} after {d2:.1f})"
    )
    return words, abs(lag - entry.after_min) <= entry.tolerance_min, lag


def _road_jams(view: SourceView) -> tuple[str, int, int]:
    """Describe the jams of a source: (words, queues that arrived, standing jams).

    A standing jam is a detector jammed from the first interval (a bottleneck in place from
    the start, such as the booths themselves); a queue is a jam with an onset in the data.
    """
    jams = view.jams
    onsets = jams["onset_min"].to_numpy(dtype=float)
    standing = jams["jammed_from_start"].to_numpy(dtype=bool) & np.isfinite(onsets)
    queues = jams[np.isfinite(onsets) & ~standing].sort_values("onset_min")
    parts = []
    if not queues.empty:
        first = queues.iloc[0]
        parts.append(
            f"{len(queues)} detector(s) jam, first {first['detector']} at "
            f"{first['onset_min']:g} min"
        )
    if standing.any():
        parts.append(f"{', '.join(jams.loc[standing, 'detector'])} slow from the start")
    return "; ".join(parts) or "no detector jams", len(queues), int(standing.sum())


def _variant_free(_entry: VariantFree, view: SourceView) -> Measurement:
    words, queues, standing = _road_jams(view)
    return words, queues + standing == 0, float(queues + standing)


def _jam_remains(_entry: VariantJamRemains, view: SourceView) -> Measurement:
    words, queues, _ = _road_jams(view)
    return words, queues > 0, float(queues)


def _event(view: SourceView, name: str) -> LaneClosure | SpeedLimit | None:
    """The lane closure or speed limit called ``name`` on the source's road (None: none)."""
    if view.topology is None:
        return None
    for event in view.topology.events:
        if event.name == name and isinstance(event, LaneClosure | SpeedLimit):
            return event
    return None


def _about_event(
    entry: EventQueueForms | EventQueueClears | EventTailReaches, view: SourceView
) -> Measurement:
    """Judge an event expectation on the source's jams (comparison/judging/event_verdicts.py).

    Not measurable on a road without the event: another variant, or observed data.
    """
    event = _event(view, entry.event)
    if event is None:
        return f"no event {entry.event!r} on this road", None, math.nan
    place = {"from_m": event.from_m, "start_min": event.start_min}
    if isinstance(entry, EventQueueForms):
        verdict = queue_forms(view.jams, within_min=entry.within_min, **place)
    elif isinstance(entry, EventQueueClears):
        verdict = queue_clears(
            view.jams, end_min=event.end_min, within_min=entry.within_min, **place
        )
    else:
        verdict = tail_reaches(view.jams, position_m=entry.position_m, **place)
    return verdict.detail, verdict.passed, verdict.measured


_MEASURES: dict[type, Callable[[Any, SourceView], Measurement]] = {
    NeverJams: _never_jams,
    OnsetWindow: _onset_window,
    JamReaches: _jam_reaches,
    RiseReaches: _rise_reaches,
    VariantFree: _variant_free,
    VariantJamRemains: _jam_remains,
    EventQueueForms: _about_event,
    EventQueueClears: _about_event,
    EventTailReaches: _about_event,
}
"""The measurement of each kind of expectation (a test checks every kind has one)."""


def measure(entry: Expectation, view: SourceView) -> Measurement:
    """Measure the expectation's figure in ``view``: (words, holds?, value)."""
    return _MEASURES[type(entry)](entry, view)


def evaluate(entry: Expectation, view: SourceView) -> Verdict:
    """Measure the expectation's figure in ``view`` and judge whether it holds there."""
    measured, holds, value = measure(entry, view)
    if entry.under_variant != view.variant:  # about another road, measurable or not
        return Verdict(measured, NOT_APPLICABLE, value)
    if holds is None:
        return Verdict(measured, NOT_MEASURABLE, value)
    return Verdict(measured, HOLDS if holds else FAILS, value)


def verdicts_table(
    expectations: Sequence[Expectation], views: Sequence[SourceView]
) -> pd.DataFrame:
    """Tabulate the expectations: one row each, one pair of columns per source.

    Columns: ``claim`` (the statement), ``scenario`` (as given / variant NAME),
    ``expected``, ``source`` (where the expectation comes from), and per source the
    measured figure and verdict (``<source>_measured``, ``<source>_verdict``).
    """
    rows = []
    for entry in expectations:
        row: dict[str, object] = {
            "claim": entry.statement(),
            "scenario": scenario_label(entry.under_variant),
            "expected": entry.expected(),
            "source": entry.source,
        }
        for view in views:
            verdict = evaluate(entry, view)
            row[f"{view.name}_measured"] = verdict.measured
            row[f"{view.name}_verdict"] = verdict.verdict
        rows.append(row)
    columns = ["claim", "scenario", "expected", "source"]
    columns += [f"{v.name}_{part}" for v in views for part in ("measured", "verdict")]
    return pd.DataFrame(rows, columns=columns)
