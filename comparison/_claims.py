"""The paper's claims (MODEL.md, "What the paper reports") checked against one source.

Each claim belongs to a scenario: the default study under Table 1, or one of the what-if
variants. A claim is judged (holds / does not hold) only on a source of its scenario;
elsewhere its figure is still measured and shown, marked "n/a". Time claims allow
``TOLERANCE_MIN`` either way (one 5-min detector interval).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import pandas as pd

if TYPE_CHECKING:
    from collections.abc import Callable

    from comparison._align import Aligned
    from mchca._topology import Topology

FloatArray = npt.NDArray[np.float64]

TOLERANCE_MIN = 5.0
"""How far (min) a measured time may sit from the paper's and still count as agreeing."""

HOLDS = "holds"
FAILS = "does not hold"
NOT_APPLICABLE = "n/a"
NOT_MEASURABLE = "not measurable"


@dataclass(frozen=True)
class Verdict:
    """What one source shows for one claim."""

    measured: str
    verdict: str
    value: float = math.nan


@dataclass(frozen=True)
class SourceView:
    """What the claims need to know about one source."""

    name: str
    aligned: Aligned
    jams: pd.DataFrame
    topology: Topology | None
    scenario: str
    """``default``, ``no_toll`` or ``extra_lane``."""


@dataclass(frozen=True)
class Claim:
    """One of the paper's statements: its words, the paper's figure, its scenario."""

    key: str
    text: str
    paper: str
    scenario: str
    check: Callable[[SourceView], tuple[str, bool | None, float]]
    """Returns (measured figure, holds?, value); holds None = not measurable."""


def _onset(view: SourceView, detector: str) -> float | None:
    rows = view.jams.loc[view.jams["detector"] == detector, "onset_min"]
    return None if rows.empty else float(rows.iloc[0])


def _describe_onset(detector: str, onset: float) -> str:
    return f"{detector} jams at {onset:g} min" if np.isfinite(onset) else f"{detector}: no jam"


def _never_jam(
    detectors: tuple[str, ...],
) -> Callable[[SourceView], tuple[str, bool | None, float]]:
    def check(view: SourceView) -> tuple[str, bool | None, float]:
        present = [d for d in detectors if d in view.aligned.detectors]
        if not present:
            return f"no detector {' or '.join(detectors)}", None, math.nan
        onsets = {d: _onset(view, d) for d in present}
        jammed = {d: o for d, o in onsets.items() if o is not None and np.isfinite(o)}
        if not jammed:
            return f"{', '.join(present)}: no jam", True, 0.0
        words = "; ".join(_describe_onset(d, o) for d, o in jammed.items())
        return words, False, float(min(jammed.values()))

    return check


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


def _rise_lag(view: SourceView) -> tuple[str, bool | None, float]:
    missing = [d for d in ("D1", "D10") if d not in view.aligned.detectors]
    if missing:
        return f"no detector {', '.join(missing)}", None, math.nan
    if view.topology is None:
        return "no inflow schedule known", None, math.nan
    (d1, se1), (d10, se10) = (
        demand_delay_min(
            view.aligned.series(view.name, "flow_veh_h", d),
            view.aligned.t_start_min,
            view.aligned.t_end_min,
            view.topology,
        )
        for d in ("D1", "D10")
    )
    lag = d10 - d1
    if not np.isfinite(lag):
        return "no clear rise in the flow", None, math.nan
    words = (
        f"{lag:.1f} +- {math.hypot(se1, se10):.1f} min (the inflow reaches D1 after "
        f"{d1:.1f} min, D10 after {d10:.1f})"
    )
    return words, abs(lag - 15) <= TOLERANCE_MIN, lag


def _d17_onset(view: SourceView) -> tuple[str, bool | None, float]:
    onset = _onset(view, "D17")
    if onset is None:
        return "no detector D17", None, math.nan
    holds = bool(np.isfinite(onset) and abs(onset - 135.0) <= TOLERANCE_MIN)
    return _describe_onset("D17", onset), holds, onset


def _d15_onset(view: SourceView) -> tuple[str, bool | None, float]:
    onset, onset_17 = _onset(view, "D15"), _onset(view, "D17")
    if onset is None:
        return "no detector D15", None, math.nan
    holds = bool(np.isfinite(onset) and abs(onset - 155.0) <= TOLERANCE_MIN)
    words = _describe_onset("D15", onset)
    if onset_17 is not None and np.isfinite(onset_17) and np.isfinite(onset):
        words += f" ({onset - onset_17:+g} min after D17)"
        holds = holds and onset > onset_17
    return words, holds, onset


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


def _free_road(view: SourceView) -> tuple[str, bool | None, float]:
    words, queues, standing = _road_jams(view)
    return words, queues + standing == 0, float(queues + standing)


def _jam_remains(view: SourceView) -> tuple[str, bool | None, float]:
    words, queues, _ = _road_jams(view)
    return words, queues > 0, float(queues)


CLAIMS: tuple[Claim, ...] = (
    Claim(
        "d1_free", "D1 / D2 never jam under Table 1", "no jam", "default", _never_jam(("D1", "D2"))
    ),
    Claim("d10_free", "D10 never jams under Table 1", "no jam", "default", _never_jam(("D10",))),
    Claim(
        "d10_lag",
        "D10 sees the inflow rise about 15 min after D1",
        "about 15 min",
        "default",
        _rise_lag,
    ),
    Claim(
        "d17_onset",
        "D17 is free before minute 135 and jammed by minute 140",
        "onset in the 135-140 min interval",
        "default",
        _d17_onset,
    ),
    Claim(
        "d15_onset",
        "The jam spreads upstream and reaches D15 at about minute 155",
        "about 155 min, 15 min after D17",
        "default",
        _d15_onset,
    ),
    Claim(
        "no_toll_free",
        "Without the toll booth the road stays in free flow",
        "no jam",
        "no_toll",
        _free_road,
    ),
    Claim(
        "extra_lane_jam",
        "Extra lanes do not remove the jam",
        "the jam remains",
        "extra_lane",
        _jam_remains,
    ),
)
"""The claims, in the order of MODEL.md."""


def evaluate(claim: Claim, view: SourceView) -> Verdict:
    """Measure the claim's figure in ``view`` and judge whether it holds there."""
    measured, holds, value = claim.check(view)
    if holds is None:
        return Verdict(measured, NOT_MEASURABLE, value)
    if claim.scenario != view.scenario:
        return Verdict(measured, NOT_APPLICABLE, value)
    return Verdict(measured, HOLDS if holds else FAILS, value)


def claims_table(views: list[SourceView]) -> pd.DataFrame:
    """Tabulate the claims: one row per claim, one pair of columns per source.

    Columns: the claim's text, scenario, the paper's figure, and per source the measured
    figure and verdict (``<source>_measured``, ``<source>_verdict``).
    """
    rows = []
    for claim in CLAIMS:
        row: dict[str, object] = {
            "claim": claim.text,
            "scenario": claim.scenario,
            "paper": claim.paper,
        }
        for view in views:
            verdict = evaluate(claim, view)
            row[f"{view.name}_measured"] = verdict.measured
            row[f"{view.name}_verdict"] = verdict.verdict
        rows.append(row)
    return pd.DataFrame(rows)
