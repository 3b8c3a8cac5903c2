"""The ensemble's tables and statistics, from the summaries of its finished runs.

Density bands, run-level figures, the share of runs in which each expectation holds with
its Wilson interval, and ``summary.json``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from comparison.analysis.align import QUANTITIES
from comparison.batch.tasks import MODELS
from comparison.judging.runs import BAND_QUANTILES, quantile_band
from mchca import package_versions

if TYPE_CHECKING:
    from collections.abc import Sequence

    from comparison.batch.tasks import RunOutcome
    from comparison.judging.runs import RunExpectation, RunSummary

WILSON_Z = 1.959964
"""Normal quantile of a two-sided 95 % interval."""

OUTCOMES = (
    "total_delay_veh_h",
    "total_travel_time_veh_h",
    "mean_travel_time_min",
    "p95_travel_time_min",
    "still_on_road",
    "longest_queue_km",
    "jam_duration_min",
    "front_speed_km_h",
)
"""Run-level figures gathered from every run (NaN where a run cannot give one)."""
RUN_FIGURES = tuple(name for name in OUTCOMES if name != "front_speed_km_h")
"""The figures a run's ``run.json`` carries under ``travel`` (the front is the ensemble's)."""


def wilson_interval(successes: int, trials: int, z: float = WILSON_Z) -> tuple[float, float]:
    """Wilson score interval of a share (95 % by default); (NaN, NaN) without trials."""
    if trials <= 0:
        return math.nan, math.nan
    share = successes / trials
    denominator = 1.0 + z * z / trials
    centre = (share + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(share * (1 - share) / trials + z * z / (4 * trials * trials))
    half /= denominator
    return max(0.0, centre - half), min(1.0, centre + half)


def bands_table(runs: Sequence[RunSummary]) -> pd.DataFrame:
    """``bands.csv``: per model, detector and interval, the 5/50/95 % of each quantity."""
    keys = ["model", "detector", "position_m", "t_start_min", "t_end_min"]
    if not runs:
        return pd.DataFrame(columns=[*keys, "seeds"])
    stacked = pd.concat(
        [run.detectors.assign(model=run.model, seed=run.seed) for run in runs], ignore_index=True
    )
    grouped = stacked.groupby(keys, sort=False)
    result = grouped["seed"].nunique().rename("seeds").to_frame()
    for quantity in QUANTITIES:
        for q, name in zip(BAND_QUANTILES, ("p5", "median", "p95"), strict=True):
            result[f"{quantity}_{name}"] = grouped[quantity].quantile(q)
    return result.reset_index()


def _band(values: Sequence[float]) -> dict[str, float]:
    array = np.asarray(values, dtype=float)
    finite = array[np.isfinite(array)]
    if finite.size == 0:
        return {"n": 0, "median": math.nan, "p5": math.nan, "p95": math.nan}
    p5, median, p95 = quantile_band(finite)
    return {
        "n": int(finite.size),
        "median": float(median),
        "p5": float(p5),
        "p95": float(p95),
        "mean": float(finite.mean()),
        "sd": float(finite.std(ddof=1)) if finite.size > 1 else 0.0,
    }


def expectation_table(
    runs: Sequence[RunSummary], expectations: Sequence[RunExpectation]
) -> pd.DataFrame:
    """Per expectation and model: runs judged, share holding, its 95 % Wilson interval."""
    rows = []
    models = sorted({r.model for r in runs}, key=MODELS.index)
    for expectation in expectations:
        for model in models:
            verdicts = [r.verdicts[expectation.id] for r in runs if r.model == model]
            judged = [v for v in verdicts if v is not None]
            holds = sum(bool(v) for v in judged)
            low, high = wilson_interval(holds, len(judged))
            rows.append(
                {
                    "expectation": expectation.id,
                    "source": expectation.source,
                    "model": model,
                    "runs": len(verdicts),
                    "judged": len(judged),
                    "holds": holds,
                    "share": holds / len(judged) if judged else math.nan,
                    "ci95_low": low,
                    "ci95_high": high,
                }
            )
    return pd.DataFrame(rows)


def outcomes_table(runs: Sequence[RunSummary]) -> pd.DataFrame:
    """One row per run: model, seed and every run-level figure of :data:`OUTCOMES`."""
    return pd.DataFrame(
        [{"model": r.model, "seed": r.seed, **r.outcomes} for r in runs],
        columns=["model", "seed", *OUTCOMES],
    )


def failures(outcomes: Sequence[RunOutcome]) -> list[dict[str, Any]]:
    """The failed runs as ``summary.json`` lists them: model, seed, label, error."""
    return [
        {"model": o.task.model, "seed": o.task.seed, "label": o.task.label, "error": o.error}
        for o in outcomes
        if o.status == "failed"
    ]


def summary_dict(
    runs: Sequence[RunSummary],
    outcomes: Sequence[RunOutcome],
    expectations: pd.DataFrame,
) -> dict[str, Any]:
    """``summary.json``: counts, failures, onset, front, travel and expectation figures."""
    by_model: dict[str, Any] = {}
    for model in sorted({r.model for r in runs}, key=MODELS.index):
        mine = [r for r in runs if r.model == model]
        onsets: dict[str, Any] = {}
        for detector in mine[0].jams["detector"]:
            values = [
                float(r.jams.loc[r.jams["detector"] == detector, "onset_min"].iloc[0]) for r in mine
            ]
            band = _band(values)
            band["jammed_share"] = sum(math.isfinite(v) for v in values) / len(values)
            onsets[str(detector)] = band
        by_model[model] = {
            "runs": len(mine),
            "seeds": [r.seed for r in mine],
            "onset_min": onsets,
            **{name: _band([r.outcomes[name] for r in mine]) for name in OUTCOMES},
        }
    return {
        "runs_total": len(outcomes),
        "runs_done": sum(o.status == "done" for o in outcomes),
        "runs_skipped": sum(o.status == "skipped" for o in outcomes),
        "runs_failed": sum(o.status == "failed" for o in outcomes),
        "failed": failures(outcomes),
        "models": by_model,
        "expectations": expectations.to_dict(orient="records"),
        "versions": package_versions(),
    }
