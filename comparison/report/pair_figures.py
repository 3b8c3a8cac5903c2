"""The pair report's figures: road, density, speed in space and time, jam onsets and fronts.

Each builder takes the :class:`~comparison.judging.analysis.Analysis` and returns a
:class:`~comparison.report.figures.ReportFigure` (name, caption, PNG) the page embeds.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure

from comparison.observed.clock import clock_axis
from comparison.report.figures import FIGURE_WIDTH_IN, FONT_PT, ReportFigure, report_figure
from mchca import (
    PAPER_DETECTORS,
    SpaceTime,
    density_figure,
    event_boxes,
    paper_detectors,
    schematic_figure,
    source_colour,
    spacetime_figure,
)

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from comparison.analysis.regions import CongestedRegion
    from comparison.judging.analysis import Analysis
    from mchca import Topology

_LABEL_GAP_IN = 0.17
"""Least distance between two detector labels on the fronts figure's top axis (in)."""


def fronts_figure(analysis: Analysis) -> Figure:
    """Onset time against position for each source, with each queue's fitted front.

    Filled dots: onsets of a queue with a front; hollow: other onsets; squares: detectors
    jammed from the first interval (drawn at 0); triangles: onsets cut off by the end of the
    data.
    """
    fig = Figure(figsize=(FIGURE_WIDTH_IN, 5.2))
    ax = fig.subplots()
    for index, name in enumerate(analysis.aligned.sources):
        _draw_source_onsets(ax, analysis, index, name)
    lo_km, hi_km = _jammed_range_km(analysis)
    ax.set_xlim(lo_km, hi_km)
    _detector_axis(ax, analysis, lo_km, hi_km)
    ax.set_xlabel("detector position from the entrance (km)", fontsize=FONT_PT)
    since = "the first demand period" if analysis.topology is not None else "the start of the data"
    ax.set_ylabel(f"jam onset (min from {since})", fontsize=FONT_PT)
    ax.grid(visible=True, alpha=0.3)
    handles, _ = ax.get_legend_handles_labels()
    if handles:
        ax.legend(fontsize=9, loc="best")
    else:
        ax.text(
            0.5,
            0.5,
            "no detector jams in any source",
            transform=ax.transAxes,
            ha="center",
            va="center",
            fontsize=FONT_PT,
        )
    ax.set_title(f"Jam onsets ({analysis.criteria.describe()})", fontsize=FONT_PT, pad=30)
    fig.tight_layout()
    return fig


def _draw_source_onsets(ax: Axes, analysis: Analysis, index: int, name: str) -> None:
    jams = analysis.jams[name]
    colour = source_colour(index)
    onsets = jams["onset_min"].to_numpy(dtype=float)
    km_x = jams["position_m"].to_numpy(dtype=float) / 1e3
    fitted = {d for q in analysis.queues[name] if q.front is not None for d in q.detectors}
    in_fit = jams["detector"].isin(fitted).to_numpy()
    standing = jams["jammed_from_start"].to_numpy(dtype=bool)
    cut = jams["onset_censored"].to_numpy(dtype=bool)
    jammed = np.isfinite(onsets)
    filled: dict[str, Any] = {"color": colour}
    hollow: dict[str, Any] = {"facecolors": "none", "edgecolors": colour}
    groups: tuple[tuple[Any, dict[str, Any], str], ...] = (
        (jammed & in_fit & ~cut, filled, "onsets in a front"),
        (jammed & ~in_fit & ~standing & ~cut, hollow, "other onsets"),
        (standing, {**filled, "marker": "s"}, "jammed from the first interval"),
        (cut & ~standing, {**filled, "marker": ">"}, "onset cut off by the end of the data"),
    )
    for mask, style, label in groups:
        if mask.any():
            ax.scatter(km_x[mask], onsets[mask], s=36, zorder=3, label=f"{name}: {label}", **style)
    for number, queue in enumerate(analysis.queues[name], start=1):
        if queue.front is None:
            continue
        x = np.linspace(queue.tail_m, queue.head_m, 20)
        ax.plot(
            x / 1e3,
            queue.front.onset_at(x),
            color=colour,
            linewidth=1.6,
            label=(
                f"{name} queue {number} front: {queue.front.speed_km_h:.1f} ± "
                f"{queue.front.speed_se_km_h:.1f} km/h upstream"
            ),
        )


def _detector_axis(ax: Axes, analysis: Analysis, lo_km: float, hi_km: float) -> None:
    """Detector names on a top axis, thinned so no two labels overlap."""
    width_in = ax.get_position().width * FIGURE_WIDTH_IN
    per_km = width_in / max(hi_km - lo_km, 1e-9)
    ticks: list[float] = []
    labels: list[str] = []
    last = -math.inf
    for detector, position in zip(
        analysis.aligned.detectors, analysis.aligned.positions_m, strict=True
    ):
        x = position / 1e3
        if not lo_km <= x <= hi_km:
            continue
        ax.axvline(x, color="0.85", linewidth=0.6, zorder=0)
        if (x - last) * per_km >= _LABEL_GAP_IN:
            ticks.append(x)
            labels.append(detector)
            last = x
    top = ax.secondary_xaxis("top")
    top.set_xticks(ticks, labels, fontsize=9, rotation=90)
    top.tick_params(length=2, colors="0.35")


def _jammed_range_km(analysis: Analysis) -> tuple[float, float]:
    """Return the stretch (km) of the onset figure: the jammed detectors, with a margin."""
    positions = analysis.aligned.positions_m / 1e3
    jammed = [
        positions[i]
        for jams in analysis.jams.values()
        for i, onset in enumerate(jams["onset_min"].to_numpy(dtype=float))
        if np.isfinite(onset)
    ]
    if not jammed:
        return float(positions.min()) - 0.5, float(positions.max()) + 0.5
    margin = max(1.0, 0.15 * (max(jammed) - min(jammed)))
    low = max(float(positions.min()) - 0.5, min(jammed) - margin)
    return low, max(jammed) + 0.3 * margin


def layout_figure(topology: Topology) -> ReportFigure:
    """The road drawn from its topology (the report's "The road")."""
    return report_figure(
        "layout.png",
        f"The road: {topology.road.name} (drawn from the topology).",
        schematic_figure(topology),
    )


def density_report_figure(analysis: Analysis) -> ReportFigure:
    """Density at the paper's detectors (or the nearest ones), every source, with the schedule."""
    topology = analysis.topology
    tables = {name: analysis.aligned.table(name) for name in analysis.aligned.sources}
    chosen = paper_detectors(analysis.aligned.detectors)
    fig = density_figure(tables, chosen, topology)
    fig.set_size_inches(FIGURE_WIDTH_IN, fig.get_figheight())
    if topology is None:
        clocks = {source.clock_t0_min for source in analysis.sources}
        clock = clocks.pop() if len(clocks) == 1 else None  # one clock for every panel
        for ax in fig.axes:
            if clock is not None:
                clock_axis(ax, clock)
                spec = ax.get_subplotspec()
                if spec is None or not spec.is_last_row():
                    ax.set_xlabel("")
            elif ax.get_xlabel():
                ax.set_xlabel(DATA_TIME_LABEL)
    interval = analysis.aligned.interval_min
    schedule = topology is not None
    fig.suptitle(
        f"Local density ({interval:g}-min averages)"
        + (" and the inflow schedule at the entrance" if schedule else ""),
        fontsize=FONT_PT,
    )
    fig.tight_layout()
    paper = " as in the paper's Figures 3 and 4" if tuple(chosen) == PAPER_DETECTORS else ""
    caption = f"Density at {', '.join(chosen)} for every source"
    caption += (
        ", with the topology's inflow schedule at the entrance (right axis)" if schedule else ""
    )
    return report_figure("density.png", caption + paper + ".", fig)


def spacetime_report_figure(analysis: Analysis) -> ReportFigure:
    """Speed over road and time (km/h), the sources side by side, regions and events marked."""
    spacetimes: dict[str, SpaceTime] = {}
    coarse = []
    for source in analysis.sources:
        if source.spacetime is not None:
            spacetimes[source.name] = source.spacetime
        else:
            spacetimes[source.name] = SpaceTime.from_detectors(analysis.aligned.table(source.name))
            coarse.append(source.name)
    caption = "Speed over the road and time, the sources side by side on one colour scale (km/h)."
    rebuilt = [s.name for s in analysis.sources if s.run is None and s.spacetime is not None]
    if rebuilt:
        caption += f" {', '.join(rebuilt)}: the speed field reconstructed from the detectors."
    if coarse:
        caption += (
            f" {', '.join(coarse)} carry no space-time grid: drawn from the detectors, each "
            "detector's speed filling the stretch up to the next one (a fallback)."
        )
    boxes = event_boxes(analysis.topology)
    if boxes:
        caption += " Dashed boxes: the road's events, over their stretch and time."
    fig = spacetime_figure(spacetimes, boxes)
    if _mark_panels(fig, analysis):
        caption += (
            " Black lines: each congested region's tail (solid) and head (dotted), numbered "
            "as in the tables."
        )
    if fig.get_figwidth() < FIGURE_WIDTH_IN:
        fig.set_size_inches(FIGURE_WIDTH_IN, fig.get_figheight())
    return report_figure("spacetime.png", caption, fig)


def _mark_panels(fig: Figure, analysis: Analysis) -> bool:
    """Mark each panel's regions and put it on its clock; True if any region was drawn."""
    marked = False
    for ax, source in zip(fig.axes, analysis.sources, strict=False):
        facts = analysis.facts.get(source.name)
        if facts is not None and facts.regions:
            _mark_regions(ax, facts.regions)
            marked = True
        if source.clock_t0_min is not None:
            clock_axis(ax, source.clock_t0_min)
        elif analysis.topology is None:
            ax.set_xlabel(DATA_TIME_LABEL)
    return marked


DATA_TIME_LABEL = "time from the start of the data (min)"
"""The time axis where there is no demand schedule to count from (no topology)."""


def _mark_regions(ax: Axes, regions: tuple[CongestedRegion, ...]) -> None:
    """Each region's tail trajectory and head on a space-time panel (km against min)."""
    for number, region in enumerate(regions, start=1):
        ax.plot(
            region.tail_times_min,
            np.asarray(region.tail_m) / 1e3,
            color="black",
            linewidth=0.9,
        )
        head_km = region.head_m / 1e3
        ax.plot(
            (region.start_min, region.end_min),
            (head_km, head_km),
            color="black",
            linestyle=":",
            linewidth=1.0,
        )
        ax.annotate(
            str(number),
            (region.start_min, head_km),
            fontsize=8,
            ha="right",
            va="bottom",
        )


def fronts_report_figure(analysis: Analysis) -> ReportFigure:
    """:func:`fronts_figure` with its caption."""
    return report_figure(
        "fronts.png",
        "Jam onset against position, with the front fitted to each queue of three or more "
        "detectors (squares: jammed from the first interval; triangles: cut off by the end "
        "of the data).",
        fronts_figure(analysis),
    )
