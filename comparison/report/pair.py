"""The validation report of a comparison.

One self-contained HTML file (figures embedded as PNG data URIs, no external resources),
a Markdown summary beside it (figures as files in ``figures/``), ``comparison.csv`` (machine
column names) and ``summary.json``.

The report is a sequence of sections (:class:`Section`: a title, tables, figures, lines),
each built from the analysis by one function of ``SECTION_BUILDERS``; adding a section is
adding one function there (or passing it to :func:`write_report` as ``extra_sections``).
"""

from __future__ import annotations

import base64
import html
import io
import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure

from comparison.analysis.jams import censoring_note
from comparison.analysis.shockwave import (
    AGREE_RELATIVE,
    AGREE_SIGMAS,
    AGREE_WITHIN_ERRORS,
    AGREE_WITHIN_SHARE,
    DISAGREE,
    NOT_ENOUGH_DATA,
    ROW_COLUMNS,
    MeasuredFront,
    report_rows,
)
from comparison.judging.analysis import Analysis, comparison_table, summary
from comparison.judging.claims import AS_GIVEN, FAILS, HOLDS, NOT_APPLICABLE, NOT_MEASURABLE
from comparison.studies.capacity import FD_FIGURE, capacities_parts
from mchca import (
    PAPER_DETECTORS,
    REPORT_HTML,
    SUMMARY_JSON,
    TOLERANCE_MIN,
    SpaceTime,
    density_figure,
    describe_variant,
    event_boxes,
    paper_detectors,
    schematic_figure,
    source_colour,
    spacetime_figure,
    write_json,
)

if TYPE_CHECKING:
    from collections.abc import Callable, Mapping, Sequence
    from pathlib import Path

    import pandas as pd
    from matplotlib.axes import Axes

    from comparison.analysis.align import Source
    from comparison.analysis.jams import Queue
    from mchca import Topology

REPORT_MD = "report.md"
COMPARISON_CSV = "comparison.csv"
FIGURES_DIR = "figures"

FIGURE_WIDTH_IN = 11.0
"""Width of the report's own figures (in); at ``_DPI`` they fill the page's 1100 px."""
_DPI = 100
_FONT_PT = 10.0
_KM_DECIMALS = 2
"""Positions are shown in km to 10 m."""


@dataclass(frozen=True)
class ReportFigure:
    """A figure of the report: a file name, a caption and the PNG bytes."""

    name: str
    caption: str
    png: bytes


@dataclass(frozen=True)
class Table:
    """A titled table rendered to both HTML and Markdown (cells already formatted or plain)."""

    title: str
    header: tuple[str, ...]
    rows: tuple[tuple[Any, ...], ...]
    note: str = ""
    footnotes: tuple[str, ...] = ()
    """Numbered notes below the table (cells refer to them as [1], [2], ...)."""


@dataclass(frozen=True)
class Section:
    """One section of the report: a title, then lines of text, figures and tables."""

    title: str
    lines: tuple[str, ...] = ()
    figures: tuple[ReportFigure, ...] = ()
    tables: tuple[Table, ...] = ()
    in_markdown: bool = True
    """False: only the HTML report carries it (the long per-detector table)."""


def _png(fig: Figure) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=_DPI, bbox_inches="tight")
    return buffer.getvalue()


def km(position_m: float) -> str:
    """A position in km with fixed decimals (``63.85``); ``-`` if unknown."""
    return f"{position_m / 1e3:.{_KM_DECIMALS}f}" if math.isfinite(position_m) else "-"


def _minutes(value: float) -> str:
    return f"{value:g}" if math.isfinite(value) else "-"


# -- fronts figure ------------------------------------------------------------------------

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
    ax.set_xlabel("detector position from the entrance (km)", fontsize=_FONT_PT)
    ax.set_ylabel("jam onset (min since the first demand period)", fontsize=_FONT_PT)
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
            fontsize=_FONT_PT,
        )
    ax.set_title(f"Jam onsets ({analysis.criteria.describe()})", fontsize=_FONT_PT, pad=30)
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


# -- figures --------------------------------------------------------------------------------


def _layout_figure(topology: Topology) -> ReportFigure:
    return ReportFigure(
        "layout.png",
        f"The road: {topology.road.name} (drawn from the topology).",
        _png(schematic_figure(topology)),
    )


def _density_figure(analysis: Analysis) -> ReportFigure:
    topology = analysis.topology
    tables = {name: analysis.aligned.table(name) for name in analysis.aligned.sources}
    chosen = paper_detectors(analysis.aligned.detectors)
    fig = density_figure(tables, chosen, topology)
    fig.set_size_inches(FIGURE_WIDTH_IN, fig.get_figheight())
    interval = analysis.aligned.interval_min
    schedule = topology is not None
    fig.suptitle(
        f"Local density ({interval:g}-min averages)"
        + (" and the inflow schedule at the entrance" if schedule else ""),
        fontsize=_FONT_PT,
    )
    fig.tight_layout()
    paper = " as in the paper's Figures 3 and 4" if tuple(chosen) == PAPER_DETECTORS else ""
    caption = f"Density at {', '.join(chosen)} for every source"
    caption += (
        ", with the topology's inflow schedule at the entrance (right axis)" if schedule else ""
    )
    return ReportFigure("density.png", caption + paper + ".", _png(fig))


def _spacetime_figure(analysis: Analysis) -> ReportFigure:
    spacetimes: dict[str, SpaceTime] = {}
    coarse = []
    for source in analysis.sources:
        if source.spacetime is not None:
            spacetimes[source.name] = source.spacetime
        else:
            spacetimes[source.name] = SpaceTime.from_detectors(analysis.aligned.table(source.name))
            coarse.append(source.name)
    caption = "Speed over the road and time, the sources side by side on one colour scale (km/h)."
    if coarse:
        caption += (
            f" {', '.join(coarse)} carry no space-time grid: drawn from the detectors, each "
            "detector's speed filling the stretch up to the next one."
        )
    boxes = event_boxes(analysis.topology)
    if boxes:
        caption += " Dashed boxes: the road's events, over their stretch and time."
    fig = spacetime_figure(spacetimes, boxes)
    if fig.get_figwidth() < FIGURE_WIDTH_IN:
        fig.set_size_inches(FIGURE_WIDTH_IN, fig.get_figheight())
    return ReportFigure("spacetime.png", caption, _png(fig))


def _fronts_report_figure(analysis: Analysis) -> ReportFigure:
    return ReportFigure(
        "fronts.png",
        "Jam onset against position, with the front fitted to each queue of three or more "
        "detectors (squares: jammed from the first interval; triangles: cut off by the end "
        "of the data).",
        _png(fronts_figure(analysis)),
    )


def build_figures(analysis: Analysis) -> list[ReportFigure]:
    """Every figure of the report, in order."""
    return [f for s in build_sections(analysis) for f in s.figures]


# -- tables ---------------------------------------------------------------------------------

_WHOLE_FROM = 100.0
"""Numbers from this size on are shown whole."""
_PLAIN_FROM = 1e-3
"""Numbers smaller than this (but not 0) are shown in e-notation."""
_NUMBER = re.compile(r"^[-+]?\d+(\.\d+)?( ± \d+(\.\d+)?)?$")
"""A cell that holds only a number (or a number ± its error) is aligned right."""


def _fmt(value: object) -> str:
    """A cell: numbers to 3 significant digits, whole from 100 on (e-notation below 1e-3)."""
    if value is None:
        return "-"
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        return _fmt_float(float(value))
    return str(value)


def _fmt_float(number: float) -> str:
    if not math.isfinite(number):
        return "-"
    if abs(number) >= _WHOLE_FROM or number == 0:
        return f"{number:.0f}"
    return f"{number:.2e}" if abs(number) < _PLAIN_FROM else f"{number:.3g}"


_VERDICT_CLASS = {
    HOLDS: "holds",
    FAILS: "fails",
    NOT_APPLICABLE: "na",
    NOT_MEASURABLE: "na",
    AGREE_WITHIN_ERRORS: "agree",
    AGREE_WITHIN_SHARE: "agree",
    DISAGREE: "disagree",
    NOT_ENOUGH_DATA: "na",
}


def _rows_html(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = []
    for row in rows:
        cells = []
        for value in row:
            text = _fmt(value)
            css = _VERDICT_CLASS.get(text, "num" if _is_number(value) else "")
            klass = f' class="{css}"' if css else ""
            cells.append(f"<td{klass}>{html.escape(text)}</td>")
        body.append(f"<tr>{''.join(cells)}</tr>")
    return (
        f'<div class="scroll"><table><thead><tr>{head}</tr></thead>'
        f"<tbody>{''.join(body)}</tbody></table></div>"
    )


def _is_number(value: object) -> bool:
    if isinstance(value, bool | np.bool_):
        return False
    if isinstance(value, int | float | np.integer | np.floating):
        return True
    return isinstance(value, str) and _NUMBER.match(value) is not None


def _rows_md(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    def cell(value: object) -> str:
        return _fmt(value).replace("|", "\\|")

    lines = ["| " + " | ".join(cell(h) for h in header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


def _source_kind(source: Source) -> str:
    """What a source is, in words."""
    kinds = {"ca": "cellular automaton run", "sumo": "SUMO run"}
    if source.run is not None:
        return kinds.get(source.kind, f"{source.kind} run")
    return source.origin or "observed detector data (CSV)"


def _sources_table(analysis: Analysis) -> Table:
    aligned = analysis.aligned
    span = (
        f"{aligned.t_start_min[0]:g}-{aligned.t_end_min[-1]:g} min in "
        f"{aligned.t_start_min.size} intervals of {aligned.interval_min:g} min"
    )
    rows = []
    for source in analysis.sources:
        run = source.run or {}
        variant = analysis.variants.get(source.name)
        facts = []
        if run:
            facts.append(f"seed {run.get('seed', '-')}")
            for key, words in (("wall_seconds", "s wall"), ("sim_seconds", "s simulated")):
                value = run.get(key)
                if isinstance(value, int | float):
                    facts.append(f"{value:.0f} {words}")
            options = run.get("options")
            if isinstance(options, dict):
                facts += [f"{k}={v}" for k, v in options.items() if v not in (None, {}, "")]
        rows.append(
            (
                source.name,
                _source_kind(source),
                AS_GIVEN if variant is None else describe_variant(variant),
                f"{len(aligned.detectors)} detectors, {span}",
                "; ".join(facts) or "-",
                str(source.path) if source.path else "-",
            )
        )
    header = ("source", "what it is", "road", "data", "run", "path")
    note = (
        "A run of a variant is judged only against the expectations about that variant; "
        "observed data count as the road as given."
    )
    return Table("Sources", header, tuple(rows), note)


def _run_counters_table(analysis: Analysis) -> Table | None:
    fields = (
        ("inserted", "vehicles inserted"),
        ("exited", "vehicles exited"),
        ("backlog_at_end", "waiting to enter at the end"),
        ("toll_outflow_veh_h", "toll outflow (veh/h)"),
        ("vehicle_updates", "vehicle updates"),
    )
    runs = [s for s in analysis.sources if s.run]
    present = [(k, w) for k, w in fields if any(s.run and k in s.run for s in runs)]
    if not present:
        return None
    rows = tuple((w, *((s.run or {}).get(k) for s in runs)) for k, w in present)
    return Table("Run counters", ("counter", *(s.name for s in runs)), rows)


def _parameters_table(topology: Topology) -> Table:
    model, vehicles = topology.model, topology.vehicles
    toll = topology.toll
    schedule = ", ".join(
        f"{p.duration_min:g} min at {p.inflow_veh_h:g}" for p in topology.demand.periods
    )
    rows: list[tuple[Any, ...]] = [
        (
            "road",
            (
                f"{topology.road.name}, {km(topology.road.length_m)} km, "
                f"{len(topology.sections)} sections"
            ),
        ),
        ("lanes per section", ", ".join(str(s.lanes) for s in topology.sections)),
        (
            "toll",
            "none" if toll is None else f"{toll.booths} booths, {toll.capacity_veh_h:g} veh/h",
        ),
        (
            "on-ramps (km: share of inflow)",
            ", ".join(f"{r.id} {km(r.position_m)}: {r.share:.0%}" for r in topology.on_ramps)
            or "none",
        ),
        (
            "off-ramps (km: share of inflow)",
            ", ".join(f"{r.id} {km(r.position_m)}: {r.share:.1%}" for r in topology.off_ramps)
            or "none",
        ),
        (
            "detectors",
            (
                f"{len(topology.detectors)}, {topology.detection.length_m:g} m long, "
                f"{topology.detection.interval_s / 60:g}-min intervals"
            ),
        ),
        (
            "vehicles",
            (
                f"{vehicles.slow_share:.0%} slow ({vehicles.slow.vmax_km_h:g} km/h, "
                f"alpha {vehicles.slow.alpha:g}), fast {vehicles.fast.vmax_km_h:g} km/h "
                f"(alpha {vehicles.fast.alpha:g})"
            ),
        ),
        (
            "model",
            (
                f"R = {model.R:g}, update {model.update}, blocked inflow "
                f"{model.blocked_inflow}, overtaking ban {model.overtaking_ban}"
            ),
        ),
        ("warm-up", f"{topology.warmup_steps} s ({topology.demand.warmup!s})"),
        ("demand (veh/h)", schedule),
        ("expectations", f"{len(topology.expectations)}"),
        ("topology sha256", topology.sha256()[:16] + "..."),
    ]
    return Table("Parameters", ("parameter", "value"), tuple(rows))


def _versions_table(analysis: Analysis) -> Table | None:
    versions = {s.name: (s.run or {}).get("versions") or {} for s in analysis.sources}
    packages = sorted({p for v in versions.values() if isinstance(v, dict) for p in v})
    if not packages:
        return None
    rows = tuple((p, *(versions[s.name].get(p, "-") for s in analysis.sources)) for p in packages)
    return Table("Versions", ("package", *(s.name for s in analysis.sources)), rows)


def _front_words(queue: Queue) -> tuple[str, str]:
    """(front speed ± se in km/h, or '-'; why there is none, or '')."""
    if queue.front is None:
        return "-", f"no front: {queue.no_front}"
    return f"{queue.front.speed_km_h:.1f} ± {queue.front.speed_se_km_h:.1f}", ""


def _queues_table(analysis: Analysis) -> Table:
    header: tuple[str, ...] = (
        "source",
        "queue",
        "detectors (downstream first)",
        "head (km)",
        "tail (km)",
        "length (km)",
        "tail reached (min)",
        "front speed upstream (km/h)",
        "note",
    )
    rows: list[tuple[str, ...]] = []
    for name in analysis.aligned.sources:
        queues = analysis.queues[name]
        if not queues:
            rows.append((name, "-", "no queue", "-", "-", "-", "-", "-", ""))
        for number, queue in enumerate(queues, start=1):
            speed, note = _front_words(queue)
            rows.append(
                (
                    name,
                    str(number),
                    " ".join(queue.detectors),
                    km(queue.head_m),
                    km(queue.tail_m),
                    km(queue.length_m),
                    _minutes(queue.tail_reached_min),
                    speed,
                    note,
                )
            )
    if not any(row[-1] for row in rows):
        header, rows = header[:-1], [row[:-1] for row in rows]
    note = (
        f"Jammed: {analysis.criteria.describe()}. A queue is a chain of neighbouring jammed "
        "detectors whose onsets do not get earlier going upstream; a front is fitted only "
        "over three or more, and shown only where its uncertainty is below its value. "
        "Detectors jammed from the first interval (a standing bottleneck) belong to no queue."
    )
    return Table("Queues and fronts", header, tuple(rows), note)


def _claims_table(analysis: Analysis) -> Table | None:
    frame = analysis.claims
    if frame.empty:
        return None
    names = list(analysis.aligned.sources)
    header = (
        "expectation",
        "road",
        "expected",
        *(f"{n}: {part}" for n in names for part in ("measured", "verdict")),
    )
    records = frame.to_dict(orient="records")
    rows = tuple(
        (
            f"{row['claim']} [{number}]",
            row["scenario"],
            row["expected"],
            *(row[f"{n}_{part}"] for n in names for part in ("measured", "verdict")),
        )
        for number, row in enumerate(records, start=1)
    )
    sources = tuple(str(row["source"]) for row in records)
    note = (
        f"The topology's expectations. Times have the tolerance written in each entry "
        f"(default {TOLERANCE_MIN:g} min). An expectation about a variant is judged only on "
        "runs of that variant, the others only on runs of the road as given; elsewhere the "
        "figure is shown and marked n/a. Where each expectation comes from:"
    )
    return Table("Expectations", header, rows, note, sources)


_OVERALL_LABELS = (
    ("onset_diff_mean_min", "mean onset difference (min)"),
    ("onset_diff_mean_abs_min", "mean |onset difference| (min)"),
    ("detectors_jammed_both", "detectors jammed in both"),
    ("front_speed_ratio", "ratio of main-queue front speeds"),
    ("front_speed_ratio_se", "± (ratio)"),
    ("geh_share_lt5", "share of detector-hours with GEH < 5"),
    ("detector_hours", "detector-hours"),
    ("rmse_density", "RMSE density (veh/km/lane)"),
    ("theil_u_density", "Theil's U density"),
    ("rmse_speed", "RMSE speed (km/h)"),
    ("theil_u_speed", "Theil's U speed"),
    ("lag_density_min", "lag of best density cross-correlation (min)"),
    ("lag_density_corr", "its correlation"),
)


def _overall_table(analysis: Analysis) -> Table | None:
    if not analysis.pairs:
        return None
    rows = tuple(
        (label, *(pair.overall.get(key) for pair in analysis.pairs))
        for key, label in _OVERALL_LABELS
    )
    return Table(
        "Agreement, overall",
        ("metric", *(p.label for p in analysis.pairs)),
        rows,
        "Differences and ratios are compared source / reference (the first source).",
    )


_METRIC_HEADERS = (
    ("onset_diff_min", "onset difference (min)"),
    ("geh_share_lt5", "share of hours GEH < 5"),
    ("rmse_density", "RMSE density (veh/km/lane)"),
    ("theil_u_density", "Theil's U density"),
    ("rmse_speed", "RMSE speed (km/h)"),
    ("theil_u_speed", "Theil's U speed"),
    ("lag_density_min", "density lag (min)"),
    ("lag_density_corr", "its correlation"),
)


def _onset_cell(row: pd.Series) -> str:
    onset = float(row["onset_min"])
    if not math.isfinite(onset):
        return "-"
    if bool(row["onset_censored"]):
        return f"{onset:g} (cut off by the end)"
    if bool(row["jammed_from_start"]):
        return f"{onset:g} (from the start)"
    return f"{onset:g}"


def _dissolution_cell(row: pd.Series) -> str:
    if not math.isfinite(float(row["onset_min"])):
        return "-"
    if bool(row["ongoing_at_end"]):
        return "still jammed at the end"
    return _minutes(float(row["dissolution_min"]))


def _per_detector_table(analysis: Analysis) -> Table:
    aligned = analysis.aligned
    names = aligned.sources
    header = ["detector", "position (km)"]
    for name in names:
        header += [f"{name}: onset (min)", f"{name}: dissolution (min)"]
    for pair in analysis.pairs:
        header += [f"{pair.label}: {words}" for _, words in _METRIC_HEADERS]
    rows = []
    for index, detector in enumerate(aligned.detectors):
        row: list[Any] = [detector, km(float(aligned.positions_m[index]))]
        for name in names:
            jam = analysis.jams[name].iloc[index]
            row += [_onset_cell(jam), _dissolution_cell(jam)]
        for pair in analysis.pairs:
            metrics = pair.per_detector.iloc[index]
            row += [metrics[key] for key, _ in _METRIC_HEADERS]
        rows.append(tuple(row))
    return Table(
        "Per detector",
        tuple(header),
        tuple(rows),
        f"Every figure of this table, with machine column names, is in {COMPARISON_CSV}; "
        "the metrics are defined in docs/report.md.",
    )


# -- sections -------------------------------------------------------------------------------


def _what_was_compared(analysis: Analysis) -> Section:
    tables: list[Table | None] = [_sources_table(analysis), _run_counters_table(analysis)]
    if analysis.topology is not None:
        tables.append(_parameters_table(analysis.topology))
    tables.append(_versions_table(analysis))
    return Section("What was compared", tables=tuple(t for t in tables if t is not None))


def _road_section(analysis: Analysis) -> Section | None:
    if analysis.topology is None:
        return None
    return Section("The road", figures=(_layout_figure(analysis.topology),))


def _density_section(analysis: Analysis) -> Section:
    return Section("Density at the detectors", figures=(_density_figure(analysis),))


def _spacetime_section(analysis: Analysis) -> Section:
    return Section("Speed in space and time", figures=(_spacetime_figure(analysis),))


def _jams_section(analysis: Analysis) -> Section:
    lines = []
    for name in analysis.aligned.sources:
        jams = analysis.jams[name]
        cut = [
            f"{row['detector']} ({censoring_note(row)})"
            for _, row in jams.iterrows()
            if bool(row["onset_censored"]) or bool(row["jammed_from_start"])
        ]
        if cut:
            lines.append(f"{name}, jams the data cut off: {'; '.join(cut)}.")
    return Section(
        "Jams, queues and fronts",
        lines=tuple(lines),
        figures=(_fronts_report_figure(analysis),),
        tables=(_queues_table(analysis),),
    )


def _claims_section(analysis: Analysis) -> Section:
    table = _claims_table(analysis)
    if table is None:
        varied = sorted({v for v in analysis.variants.values() if v is not None})
        line = "The topology states no expectations, so nothing is judged."
        if varied:
            line = (
                f"These runs are of variant {', '.join(varied)}, whose road carries no "
                "expectations of its own, so nothing is judged; name the topology file the "
                "variant was made from to judge them against its expectations."
            )
        return Section("Expectations", lines=(line,))
    lines: tuple[str, ...] = ()
    if analysis.rule_moves:
        lines = (
            "Where the jam rule matters: the former rule (speed or density) would move these "
            "verdicts: " + "; ".join(analysis.rule_moves) + ".",
        )
    elif analysis.criteria.rule != "speed_or_density":
        lines = ("The former jam rule (speed or density) gives the same verdicts.",)
    return Section("Expectations", lines=lines, tables=(table,))


def _agreement_section(analysis: Analysis) -> Section | None:
    table = _overall_table(analysis)
    return None if table is None else Section("Agreement", tables=(table,))


def shockwave_table(analysis: Analysis) -> Table | None:
    """Every queue's tail and recovery: predicted from its states against measured.

    None when no source has a queue over two or more detectors.
    """
    tails = {
        source: {
            f"queue {number} ({queue.detectors[0]}..{queue.detectors[-1]})": (
                MeasuredFront.of_queue(queue)
            )
            for number, queue in enumerate(analysis.queues[source], start=1)
        }
        for source in analysis.aligned.sources
    }
    rows = report_rows(analysis.aligned, analysis.jams, tails, analysis.topology)
    if not rows:
        return None
    note = (
        "For each queue, the states on the two sides of its front (mean flow per lane and "
        "density over the intervals before and after each detector's crossing, one interval "
        "next to the front skipped, ± their standard errors) predict the front's speed, "
        "w = (q2 - q1) / (k2 - k1), shown positive upstream. Measured: the line fitted "
        "to the crossing times (onsets for the tail, dissolutions for the recovery). "
        "'queue tail' takes the queue just behind the front (the jump condition proper); "
        "'settled queue' every later interval of the jam: where only the second agrees, "
        "the queue keeps compressing after its tail has passed. They "
        f"agree within errors when they differ by at most {AGREE_SIGMAS:g} combined standard "
        f"errors, or within {AGREE_RELATIVE:.0%} of the measurement; DISAGREE rows differ "
        "by more than both. A tail of fewer than three detectors has no fitted speed."
    )
    return Table(
        "Front speeds: shock-wave prediction against measurement",
        ROW_COLUMNS,
        tuple(tuple(row[c] for c in ROW_COLUMNS) for row in rows),
        note,
    )


def _shockwave_section(analysis: Analysis) -> Section | None:
    table = shockwave_table(analysis)
    if table is None:
        return None
    disagree = [f"{row[0]} {row[1]} ({row[2]})" for row in table.rows if row[-1] == DISAGREE]
    lines = (
        ("Prediction and measurement disagree beyond their errors for: " + "; ".join(disagree))
        if disagree
        else "Every front with enough data agrees with its shock-wave prediction.",
    )
    return Section("Shock waves", lines=lines, tables=(table,))


def _capacities_section(analysis: Analysis) -> Section | None:
    parts = capacities_parts(analysis)
    if parts is None:
        return None
    figures = (ReportFigure(FD_FIGURE, parts.fd_caption, parts.fd_png),) if parts.fd_png else ()
    table = Table("Discharge per bottleneck and model", parts.header, parts.rows)
    return Section("Capacities", lines=parts.notes, figures=figures, tables=(table,))


def _per_detector_section(analysis: Analysis) -> Section:
    return Section("Per detector", tables=(_per_detector_table(analysis),), in_markdown=False)


SECTION_BUILDERS: tuple[Callable[[Analysis], Section | None], ...] = (
    _what_was_compared,
    _road_section,
    _density_section,
    _spacetime_section,
    _jams_section,
    _shockwave_section,
    _capacities_section,
    _claims_section,
    _agreement_section,
    _per_detector_section,
)
"""The report's sections, in order; each returns None to be left out."""


def build_sections(
    analysis: Analysis, extra: Sequence[Callable[[Analysis], Section | None]] = ()
) -> list[Section]:
    """Build every section of the report, in order (``extra`` ones before the per-detector)."""
    builders = [*SECTION_BUILDERS[:-1], *extra, SECTION_BUILDERS[-1]]
    return [s for s in (b(analysis) for b in builders) if s is not None]


def build_tables(analysis: Analysis) -> list[Table]:
    """Every table of the report, in order."""
    return [t for s in build_sections(analysis) for t in s.tables]


# -- documents ------------------------------------------------------------------------------

_CSS = """
body{font-family:system-ui,sans-serif;max-width:1150px;margin:2em auto;padding:0 1em;color:#222}
h1{font-size:1.5em}h2{font-size:1.25em;margin-top:1.8em;border-bottom:1px solid #ddd}
h3{font-size:1.05em;margin:1.2em 0 .3em}
.scroll{overflow-x:auto;max-width:100%;margin:.4em 0}
table{border-collapse:collapse;font-size:.85em}
th,td{border:1px solid #ccc;padding:.25em .5em;text-align:left;vertical-align:top}
th{background:#f3f3f3;position:sticky;top:0}td.num{text-align:right;white-space:nowrap}
td.holds,td.agree{background:#d8f3dc}td.fails,td.disagree{background:#ffd6d6}td.na{color:#777}
figure{margin:1em 0}figure img{width:100%;height:auto;border:1px solid #eee}
figcaption{font-size:.9em;color:#444}.note{font-size:.85em;color:#555}
"""


def render_html(title: str, intro: Sequence[str], sections: Sequence[Section]) -> str:
    """Render the self-contained HTML report (no external resources)."""
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
    ]
    parts += [f"<p>{html.escape(line)}</p>" for line in intro]
    parts.append("<nav><ul>")
    parts += [
        f'<li><a href="#{_anchor(s.title)}">{html.escape(s.title)}</a></li>' for s in sections
    ]
    parts.append("</ul></nav>")
    for section in sections:
        parts.append(f'<h2 id="{_anchor(section.title)}">{html.escape(section.title)}</h2>')
        parts += [f"<p>{html.escape(line)}</p>" for line in section.lines]
        parts += [_figure_html(f) for f in section.figures]
        parts += [_table_html(t, len(section.tables) > 1) for t in section.tables]
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def _anchor(name: str) -> str:
    slug = "".join(c if c.isalnum() else "-" for c in name.lower().removesuffix(".png"))
    return "s-" + slug.strip("-")


def _figure_html(figure: ReportFigure) -> str:
    data = base64.b64encode(figure.png).decode("ascii")
    caption = html.escape(figure.caption)
    return (
        f'<figure id="fig-{html.escape(figure.name.removesuffix(".png"))}" '
        f'data-name="{html.escape(figure.name)}">'
        f'<img alt="{caption}" src="data:image/png;base64,{data}">'
        f"<figcaption>{caption}</figcaption></figure>"
    )


def _table_html(table: Table, titled: bool) -> str:
    note = f'<p class="note">{html.escape(table.note)}</p>' if table.note else ""
    if table.footnotes:
        items = "".join(f"<li>{html.escape(f)}</li>" for f in table.footnotes)
        note += f'<ol class="note">{items}</ol>'
    head = f"<h3>{html.escape(table.title)}</h3>" if titled else ""
    rows = _rows_html(table.header, table.rows) if table.rows else ""  # the note says why
    return f"{head}{rows}{note}"


def render_markdown(title: str, intro: Sequence[str], sections: Sequence[Section]) -> str:
    """Render the Markdown summary (figures linked from ``figures/``)."""
    parts = [f"# {title}", "", *[f"{line}\n" for line in intro]]
    for section in sections:
        if not section.in_markdown:
            continue
        parts += [f"## {section.title}", ""]
        parts += [f"{line}\n" for line in section.lines]
        parts += [f"![{f.caption}]({FIGURES_DIR}/{f.name})\n" for f in section.figures]
        for table in section.tables:
            if len(section.tables) > 1:
                parts += [f"### {table.title}", ""]
            parts += [_rows_md(table.header, table.rows), ""]
            if table.note:
                parts += [table.note, ""]
            if table.footnotes:
                parts += [*(f"{i}. {f}" for i, f in enumerate(table.footnotes, 1)), ""]
    parts += [
        (
            f"Per-detector figures: [{COMPARISON_CSV}]({COMPARISON_CSV}); the full report "
            f"with every table: [{REPORT_HTML}]({REPORT_HTML})."
        ),
        "",
    ]
    return "\n".join(parts)


def write_report(
    analysis: Analysis,
    directory: Path,
    *,
    title: str,
    intro: Sequence[str] = (),
    extra_summary: Mapping[str, Any] | None = None,
    extra_sections: Sequence[Callable[[Analysis], Section | None]] = (),
) -> Path:
    """Write report.html, report.md, figures/, comparison.csv and summary.json.

    ``directory`` is a staging directory; returns the HTML path.
    """
    sections = build_sections(analysis, extra_sections)
    figures = [f for s in sections for f in s.figures]
    (directory / FIGURES_DIR).mkdir(exist_ok=True)
    for figure in figures:
        (directory / FIGURES_DIR / figure.name).write_bytes(figure.png)
    comparison_table(analysis).to_csv(directory / COMPARISON_CSV, index=False, float_format="%.6g")
    data = summary(analysis)
    data["title"] = title
    data["figures"] = [f.name for f in figures]
    data["sections"] = [s.title for s in sections]
    if extra_summary:
        data.update(extra_summary)
    write_json(directory / SUMMARY_JSON, data)
    (directory / REPORT_MD).write_text(render_markdown(title, intro, sections), "utf-8")
    path = directory / REPORT_HTML
    path.write_text(render_html(title, intro, sections), "utf-8")
    return path
