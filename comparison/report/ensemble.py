"""The report of an ensemble or sweep: one self-contained HTML file, figures embedded.

Ensemble: density bands per detector for each model, onset distributions per detector,
front speeds, travel-time and delay distributions, and each expectation's share of runs
with its 95 % interval. Sweep: each outcome against each varied parameter (median and
5-95 % band per model).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from comparison.judging.runs import ensemble_table, quantile_band
from comparison.report.document import Section, Table, frame_table, km, render_html
from comparison.report.figures import FIGURE_WIDTH_IN, ReportFigure, report_figure
from mchca import source_colour

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence
    from pathlib import Path

    from comparison.judging.runs import RunSummary
    from mchca import Topology

MODEL_NAMES = {"ca": "CA", "sumo": "SUMO"}
"""How the models are named in figures."""

OUTCOME_LABELS = {
    "total_delay_veh_h": "total delay (veh-h)",
    "total_travel_time_veh_h": "total travel time (veh-h)",
    "mean_travel_time_min": "mean travel time (min)",
    "p95_travel_time_min": "95th-percentile travel time (min)",
    "still_on_road": "vehicles on the road at the end",
    "longest_queue_km": "longest queue (km)",
    "jam_duration_min": "jam duration (min)",
    "front_speed_km_h": "jam front speed, upstream (km/h)",
}
"""Axis labels of the run-level figures, with units."""

BAND_COLUMNS = 3
"""Panels side by side in the density-band figure."""
MAX_BAND_PANELS = 18
"""At most this many detectors get a density-band panel (upstream first)."""


def _sections(figures: Sequence[ReportFigure], tables: Sequence[Table]) -> list[Section]:
    """The page: the figures, then the tables, each in a section of its own."""
    out = [Section(f.caption.split(":")[0].split(".")[0], figures=(f,)) for f in figures]
    return [*out, *(Section(t.title, tables=(t,)) for t in tables)]


def _models(frame: pd.DataFrame) -> list[str]:
    return [m for m in ("ca", "sumo") if m in set(frame["model"])]


def _colour(model: str) -> str:
    return source_colour(0 if model == "ca" else 1)


def density_bands_figure(bands: pd.DataFrame) -> Figure:
    """Density against time per detector: median line and 5-95 % band of each model."""
    detectors = (bands.drop_duplicates("detector").sort_values("position_m")["detector"].tolist())[
        :MAX_BAND_PANELS
    ]
    columns = min(len(detectors), BAND_COLUMNS)
    rows = math.ceil(len(detectors) / max(columns, 1))
    fig = Figure(figsize=(12, 2.3 * rows + 0.6))
    axes = fig.subplots(rows, max(columns, 1), sharex=True, squeeze=False)
    for ax, detector in zip(axes.flat, detectors, strict=False):
        for model in _models(bands):
            rows_of = bands[(bands["detector"] == detector) & (bands["model"] == model)]
            rows_of = rows_of.sort_values("t_start_min")
            t = ((rows_of["t_start_min"] + rows_of["t_end_min"]) / 2).to_numpy(dtype=float)
            ax.fill_between(
                t,
                rows_of["density_veh_km_lane_p5"].to_numpy(dtype=float),
                rows_of["density_veh_km_lane_p95"].to_numpy(dtype=float),
                color=_colour(model),
                alpha=0.25,
                linewidth=0,
            )
            ax.plot(
                t,
                rows_of["density_veh_km_lane_median"].to_numpy(dtype=float),
                color=_colour(model),
                linewidth=1.2,
                label=f"{MODEL_NAMES[model]} median, 5-95 %",
            )
        position = float(bands.loc[bands["detector"] == detector, "position_m"].iloc[0])
        ax.set_title(f"{detector} at {position / 1e3:.1f} km", fontsize=9, loc="left")
        ax.set_ylabel("veh/km/lane", fontsize=8)
        ax.grid(visible=True, alpha=0.3)
    for ax in axes.flat[len(detectors) :]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("time (min)")
    axes.flat[0].legend(fontsize=7, loc="upper left")
    fig.suptitle("Density per detector over the seeds")
    fig.tight_layout()
    return fig


def onsets_figure(ensemble: pd.DataFrame) -> Figure:
    """Jam onset per detector: every run as a dot, median and 5-95 % as a bar, per model."""
    order = ensemble.drop_duplicates("detector").sort_values("position_m")["detector"].tolist()
    fig = Figure(figsize=(FIGURE_WIDTH_IN, 0.35 * len(order) + 1.5))
    ax = fig.subplots()
    models = _models(ensemble)
    for index, model in enumerate(models):
        offset = (index - (len(models) - 1) / 2) * 0.25
        for row, detector in enumerate(order):
            onsets = ensemble.loc[
                (ensemble["model"] == model) & (ensemble["detector"] == detector), "onset_min"
            ].to_numpy(dtype=float)
            onsets = onsets[np.isfinite(onsets)]
            if onsets.size == 0:
                continue
            y = row + offset
            ax.scatter(onsets, np.full(onsets.size, y), s=9, color=_colour(model), alpha=0.6)
            p5, median, p95 = quantile_band(onsets)
            ax.plot([p5, p95], [y, y], color=_colour(model), linewidth=2.5, alpha=0.8)
            ax.plot([median], [y], marker="|", markersize=12, color="black")
        ax.scatter([], [], color=_colour(model), label=MODEL_NAMES[model])
    ax.set_yticks(range(len(order)), order)
    ax.set_xlabel("jam onset (min)")
    ax.set_title("Jam onset per detector (dots: runs; bar: 5-95 %; tick: median)", fontsize=10)
    ax.grid(visible=True, axis="x", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def distributions_figure(outcomes: pd.DataFrame, names: Sequence[str]) -> Figure:
    """Histograms over the runs of each of ``names``, one colour per model.

    The page's width whatever the panels: a narrower figure would be scaled up on the page.
    """
    fig = Figure(figsize=(FIGURE_WIDTH_IN, 3.2))
    axes = fig.subplots(1, len(names), squeeze=False)
    for ax, name in zip(axes[0], names, strict=True):
        for model in _models(outcomes):
            values = outcomes.loc[outcomes["model"] == model, name].to_numpy(dtype=float)
            values = values[np.isfinite(values)]
            if values.size:
                ax.hist(
                    values,
                    bins=min(20, max(3, values.size)),
                    alpha=0.5,
                    color=_colour(model),
                    label=f"{MODEL_NAMES[model]} (n={values.size})",
                )
        ax.set_xlabel(OUTCOME_LABELS[name])
        ax.set_ylabel("runs")
        ax.grid(visible=True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
        else:
            ax.text(0.5, 0.5, "not measured", ha="center", va="center", transform=ax.transAxes)
    fig.tight_layout()
    return fig


def _band_rows(outcomes: pd.DataFrame, names: Sequence[str]) -> pd.DataFrame:
    rows = []
    for model in _models(outcomes):
        for name in names:
            values = outcomes.loc[outcomes["model"] == model, name].to_numpy(dtype=float)
            finite = values[np.isfinite(values)]
            p5, median, p95 = quantile_band(finite)
            rows.append(
                {
                    "model": model,
                    "figure": OUTCOME_LABELS[name],
                    "runs": int(finite.size),
                    "median": float(median),
                    "p5": float(p5),
                    "p95": float(p95),
                }
            )
    return pd.DataFrame(rows)


def _onset_rows(ensemble: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for (model, detector), group in ensemble.groupby(["model", "detector"], sort=False):
        onsets = group["onset_min"].to_numpy(dtype=float)
        finite = onsets[np.isfinite(onsets)]
        p5, median, p95 = quantile_band(finite)
        rows.append(
            {
                "model": model,
                "detector": detector,
                "position (km)": km(float(group["position_m"].iloc[0])),
                "runs jammed": f"{finite.size} of {onsets.size}",
                "onset median (min)": float(median),
                "onset p5 (min)": float(p5),
                "onset p95 (min)": float(p95),
            }
        )
    order = ensemble.drop_duplicates("detector").set_index("detector")["position_m"]
    frame = pd.DataFrame(rows)
    frame["_x"] = frame["detector"].map(order)
    return frame.sort_values(["model", "_x"]).drop(columns="_x")


def write_ensemble_report(
    path: Path,
    *,
    topology: Topology,
    runs: Sequence[RunSummary],
    bands: pd.DataFrame,
    outcomes: pd.DataFrame,
    expectations: pd.DataFrame,
    summary: Mapping[str, Any],
) -> Path:
    """Write the ensemble's ``report.html`` (self-contained) and return its path."""
    ensemble = ensemble_table(runs)
    figures: list[ReportFigure] = []
    tables: list[Table] = []
    if runs:
        figures = [
            report_figure(
                "density_bands.png",
                "Density per detector: median and 5-95 % band",
                density_bands_figure(bands),
            ),
            report_figure(
                "onsets.png", "Jam onset per detector over the seeds", onsets_figure(ensemble)
            ),
            report_figure(
                "travel.png",
                "Travel time and delay over the seeds",
                distributions_figure(
                    outcomes, ["total_delay_veh_h", "mean_travel_time_min", "p95_travel_time_min"]
                ),
            ),
            report_figure(
                "queues.png",
                "Longest queue, jam duration and front speed over the seeds",
                distributions_figure(
                    outcomes, ["longest_queue_km", "jam_duration_min", "front_speed_km_h"]
                ),
            ),
        ]
        judged_note = (
            "share: runs in which it holds among the runs where it can be judged; "
            "interval: Wilson score, 95 %."
        )
        if expectations.empty:
            judged_note = "The topology states no expectations, so nothing is judged."
        tables = [
            frame_table(
                "Expectations judged on the ensemble",
                expectations.rename(columns={"ci95_low": "95 % low", "ci95_high": "95 % high"}),
                judged_note,
            ),
            frame_table("Jam onsets", _onset_rows(ensemble), str(summary.get("jam_criteria", ""))),
            frame_table("Run-level figures", _band_rows(outcomes, list(OUTCOME_LABELS))),
        ]
    failed = summary.get("failed", [])
    tables.extend(_failed_tables(failed))
    intro = [
        (
            f"{summary.get('model', '')} ensemble on {topology.road.name}: "
            f"{len(runs)} runs finished, {len(failed)} failed "
            f"(seeds {_seed_text(summary.get('seeds', []))})."
        ),
        f"Warm-up: {summary.get('warmup', {}).get('warmup_steps', '?')} s.",
        "Every figure is one value per run; bands are the 5th to 95th percentiles.",
    ]
    title = f"Ensemble: {summary.get('model', '')}, {len(runs)} runs"
    path.write_text(render_html(title, intro, _sections(figures, tables)), "utf-8")
    return path


def _failed_tables(failed: Sequence[Mapping[str, Any]]) -> list[Table]:
    """The table of failed runs, if any failed."""
    return [frame_table("Failed runs", pd.DataFrame(failed))] if failed else []


def _seed_text(seeds: Sequence[int]) -> str:
    if not seeds:
        return "none"
    if list(seeds) == list(range(min(seeds), max(seeds) + 1)):
        return f"{min(seeds)}-{max(seeds)}"
    return ",".join(str(s) for s in seeds)


def sweep_figure(table: pd.DataFrame, parameter: str, outcomes: Sequence[str]) -> Figure:
    """Each outcome against one varied parameter: median and 5-95 % band per model."""
    fig = Figure(figsize=(4 * len(outcomes), 3.3))
    axes = fig.subplots(1, len(outcomes), squeeze=False)
    for ax, name in zip(axes[0], outcomes, strict=True):
        label = OUTCOME_LABELS.get(name, name)
        for model in _models(table):
            mine = table[table["model"] == model]
            x = np.asarray(sorted(mine[parameter].unique()), dtype=float)
            stats = np.array(
                [quantile_band(mine.loc[mine[parameter] == value, name]) for value in x]
            ).reshape(-1, 3)
            if not np.isfinite(stats).any():
                continue
            ax.fill_between(
                x, stats[:, 0], stats[:, 2], color=_colour(model), alpha=0.25, linewidth=0
            )
            ax.plot(
                x,
                stats[:, 1],
                marker="o",
                color=_colour(model),
                label=f"{MODEL_NAMES[model]} median, 5-95 %",
            )
        ax.set_xlabel(parameter)
        ax.set_ylabel(label)
        ax.grid(visible=True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def write_sweep_report(
    path: Path,
    *,
    table: pd.DataFrame,
    parameters: Sequence[str],
    outcomes: Sequence[str],
    summary: Mapping[str, Any],
) -> Path:
    """Write the sweep's ``report.html`` (self-contained) and return its path."""
    figures = [
        report_figure(
            f"sweep_{index}.png",
            f"Outcomes against {parameter}: median and 5-95 % band over seeds",
            sweep_figure(table, parameter, outcomes),
        )
        for index, parameter in enumerate(parameters)
        if not table.empty
    ]
    tables = [
        frame_table("Medians per parameter combination", pd.DataFrame(summary.get("medians", [])))
    ]
    failed = summary.get("failed", [])
    tables.extend(_failed_tables(failed))
    intro = [
        (
            f"Sweep of {', '.join(parameters)} ({summary.get('model', '')}); "
            f"{summary.get('runs_total', 0)} runs, {len(failed)} failed."
        ),
        "Each point: the median over seeds; band: 5th to 95th percentile.",
    ]
    path.write_text(
        render_html(f"Sweep: {', '.join(parameters)}", intro, _sections(figures, tables)), "utf-8"
    )
    return path
