"""The validation report of a comparison.

One self-contained HTML file (figures embedded as PNG data URIs), a Markdown summary beside
it (figures as files in ``figures/``), ``comparison.csv`` and ``summary.json``.
"""

from __future__ import annotations

import base64
import html
import io
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import matplotlib as mpl

mpl.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

from comparison._analysis import Analysis, comparison_table, summary
from comparison._capacity import capacities_section
from comparison._claims import FAILS, HOLDS, TOLERANCE_MIN
from mchca._output import write_json
from mchca._plot import (
    SpaceTime,
    density_figure,
    paper_detectors,
    source_colour,
    spacetime_figure,
    spacetime_from_detectors,
)
from mchca._schematic import schematic_figure

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence
    from pathlib import Path

    import pandas as pd
    from matplotlib.figure import Figure

    from mchca._topology import Topology

REPORT_HTML = "report.html"
REPORT_MD = "report.md"
COMPARISON_CSV = "comparison.csv"
SUMMARY_JSON = "summary.json"
FIGURES_DIR = "figures"


@dataclass(frozen=True)
class ReportFigure:
    """A figure of the report: a file name, a caption and the PNG bytes."""

    name: str
    caption: str
    png: bytes


def _png(fig: Figure) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    return buffer.getvalue()


def fronts_figure(analysis: Analysis) -> Figure:
    """Onset time against position for each source, with the fitted fronts."""
    fig, ax = plt.subplots(figsize=(8, 4.6))
    for index, name in enumerate(analysis.aligned.sources):
        jams = analysis.jams[name]
        jammed = jams[np.isfinite(jams["onset_min"].to_numpy(dtype=float))]
        colour = source_colour(index)
        fit = analysis.fronts[name]
        in_fit = jammed["detector"].isin(fit.detectors)
        ax.scatter(
            jammed.loc[in_fit, "position_m"] / 1e3,
            jammed.loc[in_fit, "onset_min"],
            color=colour,
            s=30,
            zorder=3,
            label=f"{name}: onsets in the fit",
        )
        if (~in_fit).any():
            ax.scatter(
                jammed.loc[~in_fit, "position_m"] / 1e3,
                jammed.loc[~in_fit, "onset_min"],
                facecolors="none",
                edgecolors=colour,
                s=30,
                zorder=3,
                label=f"{name}: other onsets",
            )
        if math.isfinite(fit.slope_min_per_m):
            x = np.linspace(fit.queue_tail_m, fit.queue_head_m, 20)
            ax.plot(
                x / 1e3,
                fit.onset_at(x),
                color=colour,
                linewidth=1.5,
                label=f"{name} front: {fit.speed_km_h:.1f} +- {fit.speed_se_km_h:.1f} km/h "
                "upstream",
            )
    lo_km, hi_km = _jammed_range_km(analysis)
    for detector, position in zip(
        analysis.aligned.detectors, analysis.aligned.positions_m, strict=True
    ):
        if not lo_km <= position / 1e3 <= hi_km:
            continue
        ax.axvline(position / 1e3, color="0.85", linewidth=0.6, zorder=0)
        ax.text(
            position / 1e3,
            1.0,
            detector,
            transform=ax.get_xaxis_transform(),
            fontsize=6,
            ha="center",
            va="bottom",
            color="0.4",
        )
    ax.set_xlim(lo_km, hi_km)
    ax.set_xlabel("detector position from the entrance (km)")
    ax.set_ylabel("jam onset (min since the first demand period)")
    ax.grid(visible=True, alpha=0.3)
    handles, _ = ax.get_legend_handles_labels()
    if handles:
        ax.legend(fontsize=7, loc="best")
    else:
        ax.text(
            0.5,
            0.5,
            "no detector jams in any source",
            transform=ax.transAxes,
            ha="center",
            va="center",
        )
    ax.set_title(f"Jam onsets ({analysis.criteria.describe()})", fontsize=9, pad=14)
    fig.tight_layout()
    return fig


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


def build_figures(analysis: Analysis) -> list[ReportFigure]:
    """Every figure of the report, in order."""
    figures: list[ReportFigure] = []
    topology = analysis.topology
    if topology is not None:
        figures.append(
            ReportFigure(
                "layout.png",
                f"The road as run: {topology.road.name} (drawn from the topology).",
                _png(schematic_figure(topology)),
            )
        )
    tables = {name: analysis.aligned.table(name) for name in analysis.aligned.sources}
    chosen = paper_detectors(analysis.aligned.detectors)
    figures.append(
        ReportFigure(
            "density.png",
            f"Density at {', '.join(chosen)} for every source, with the inflow schedule "
            "(right axis), as in the paper's Figures 3 and 4.",
            _png(density_figure(tables, chosen, topology)),
        )
    )
    spacetimes: dict[str, SpaceTime] = {
        s.name: s.spacetime or spacetime_from_detectors(analysis.aligned.table(s.name))
        for s in analysis.sources
    }
    figures.append(
        ReportFigure(
            "spacetime.png",
            "Space-time diagrams of speed, side by side on one colour scale (km/h).",
            _png(spacetime_figure(spacetimes)),
        )
    )
    figures.append(
        ReportFigure(
            "fronts.png",
            "Jam onset against position, with each source's fitted front.",
            _png(fronts_figure(analysis)),
        )
    )
    return figures


# -- tables -------------------------------------------------------------------------------

_PLAIN_BELOW = 1e4
"""Numbers below this are shown to 3 significant digits, larger ones as integers."""


def _fmt(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        if not math.isfinite(float(value)):
            return "-"
        return f"{float(value):.3g}" if abs(float(value)) < _PLAIN_BELOW else f"{float(value):.0f}"
    return str(value)


def _rows_html(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = []
    for row in rows:
        cells = []
        for value in row:
            text = _fmt(value)
            css = {HOLDS: "holds", FAILS: "fails"}.get(text, "")
            klass = f' class="{css}"' if css else ""
            cells.append(f"<td{klass}>{html.escape(text)}</td>")
        body.append(f"<tr>{''.join(cells)}</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _rows_md(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    def cell(value: object) -> str:
        return _fmt(value).replace("|", "\\|")

    lines = ["| " + " | ".join(cell(h) for h in header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


@dataclass(frozen=True)
class Table:
    """A titled table rendered to both HTML and Markdown."""

    title: str
    header: tuple[str, ...]
    rows: tuple[tuple[Any, ...], ...]
    note: str = ""


def _frame_table(title: str, frame: pd.DataFrame, note: str = "") -> Table:
    rows = tuple(tuple(r) for r in frame.itertuples(index=False, name=None))
    return Table(title, tuple(str(c) for c in frame.columns), rows, note)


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
                f"{topology.road.name}, {topology.road.length_m / 1e3:g} km, "
                f"{len(topology.sections)} sections"
            ),
        ),
        ("lanes per section", ", ".join(str(s.lanes) for s in topology.sections)),
        (
            "toll",
            "none" if toll is None else f"{toll.booths} booths, {toll.capacity_veh_h:g} veh/h",
        ),
        (
            "on-ramps (share of inflow)",
            ", ".join(f"{r.id} {r.share:.0%}" for r in topology.on_ramps) or "none",
        ),
        (
            "off-ramps (share of inflow)",
            ", ".join(f"{r.id} {r.share:.1%}" for r in topology.off_ramps) or "none",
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
        ("topology sha256", topology.sha256()[:16] + "..."),
    ]
    return Table("Parameters", ("parameter", "value"), tuple(rows))


_RUN_FIELDS = (
    "seed",
    "wall_seconds",
    "sim_seconds",
    "inserted",
    "exited",
    "backlog_at_end",
    "toll_outflow_veh_h",
    "vehicle_updates",
)


def _runs_table(analysis: Analysis) -> Table:
    header = ("source", "kind", "scenario", "path", *_RUN_FIELDS, "options")
    rows = []
    for source in analysis.sources:
        run = source.run or {}
        options = run.get("options")
        rows.append(
            (
                source.name,
                source.kind,
                analysis.scenarios.get(source.name),
                str(source.path) if source.path else "-",
                *(run.get(f) for f in _RUN_FIELDS),
                ", ".join(f"{k}={v}" for k, v in options.items())
                if isinstance(options, dict)
                else "-",
            )
        )
    return Table("Runs", header, tuple(rows))


def _versions_table(analysis: Analysis) -> Table | None:
    versions = {s.name: (s.run or {}).get("versions") or {} for s in analysis.sources}
    packages = sorted({p for v in versions.values() if isinstance(v, dict) for p in v})
    if not packages:
        return None
    rows = tuple((p, *(versions[s.name].get(p, "-") for s in analysis.sources)) for p in packages)
    return Table("Versions", ("package", *(s.name for s in analysis.sources)), rows)


def _jams_table(analysis: Analysis) -> Table:
    names = analysis.aligned.sources
    header = (
        "source",
        "detectors jammed",
        "front speed (km/h, upstream)",
        "+- (km/h)",
        "detectors in the fit",
        "queue tail (km)",
        "queue length (km)",
        "tail reached (min)",
    )
    rows = []
    for name in names:
        fit = analysis.fronts[name]
        jammed = int(analysis.jams[name]["onset_min"].notna().sum())
        rows.append(
            (
                name,
                jammed,
                fit.speed_km_h,
                fit.speed_se_km_h,
                " ".join(fit.detectors) or "-",
                fit.queue_tail_m / 1e3,
                fit.queue_length_m / 1e3,
                fit.queue_tail_reached_min,
            )
        )
    return Table("Jams and fronts", header, tuple(rows), f"Jammed: {analysis.criteria.describe()}.")


_OVERALL_LABELS = (
    ("onset_diff_mean_min", "mean onset difference (min)"),
    ("onset_diff_mean_abs_min", "mean |onset difference| (min)"),
    ("detectors_jammed_both", "detectors jammed in both"),
    ("front_speed_ratio", "ratio of front speeds"),
    ("front_speed_ratio_se", "+- (ratio)"),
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


def _claims_tables(analysis: Analysis) -> Table:
    frame = analysis.claims.rename(
        columns=lambda c: c.replace("_measured", ": measured").replace("_verdict", ": verdict")
    )
    return _frame_table(
        "The paper's claims",
        frame,
        f"Times may differ from the paper's by up to {TOLERANCE_MIN:g} min. A claim is judged "
        "only on a run of its scenario (default: the paper's study; no_toll / extra_lane: "
        "run 'mchca pair --variant NAME'); elsewhere its figure is shown and marked n/a.",
    )


def build_tables(analysis: Analysis) -> list[Table]:
    """Build every table of the report, in order (the per-detector metrics last)."""
    tables: list[Table | None] = []
    if analysis.topology is not None:
        tables.append(_parameters_table(analysis.topology))
    tables += [
        _runs_table(analysis),
        _versions_table(analysis),
        _claims_tables(analysis),
        _jams_table(analysis),
        _overall_table(analysis),
    ]
    per_detector = comparison_table(analysis)
    tables.append(
        _frame_table(
            "Per detector",
            per_detector,
            "Onsets and dissolutions in min; metrics as in docs/report.md.",
        )
    )
    return [t for t in tables if t is not None]


# -- documents ----------------------------------------------------------------------------

_CSS = """
body{font-family:system-ui,sans-serif;max-width:1150px;margin:2em auto;padding:0 1em;color:#222}
h1{font-size:1.5em}h2{font-size:1.2em;margin-top:1.6em;border-bottom:1px solid #ddd}
table{border-collapse:collapse;font-size:.82em;margin:.6em 0}
th,td{border:1px solid #ccc;padding:.25em .5em;text-align:left;vertical-align:top}
th{background:#f3f3f3}td.holds{background:#d8f3dc}td.fails{background:#ffd6d6}
figure{margin:1em 0}figure img{max-width:100%;border:1px solid #eee}
figcaption{font-size:.85em;color:#444}.note{font-size:.85em;color:#555}
"""


def render_html(
    title: str, intro: Sequence[str], figures: Sequence[ReportFigure], tables: Sequence[Table]
) -> str:
    """Render the self-contained HTML report (no external resources)."""
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
    ]
    parts += [f"<p>{html.escape(line)}</p>" for line in intro]
    parts.append("<h2>Figures</h2><ul>")
    parts += [
        f'<li><a href="#{_anchor(f.name)}">{html.escape(f.caption)}</a></li>' for f in figures
    ]
    parts.append("</ul>")
    by_title = {t.title: t for t in tables}
    order = [
        ("Parameters", None),
        ("Runs", None),
        ("Versions", None),
        (None, "layout.png"),
        (None, "density.png"),
        (None, "spacetime.png"),
        (None, "fronts.png"),
        ("Jams and fronts", None),
        ("The paper's claims", None),
        ("Agreement, overall", None),
        ("Per detector", None),
    ]
    figure_by_name = {f.name: f for f in figures}
    done: set[str] = set()
    for table_title, figure_name in order:
        if table_title is not None and table_title in by_title:
            parts.append(_table_html(by_title[table_title]))
            done.add(table_title)
        if figure_name is not None and figure_name in figure_by_name:
            parts.append(_figure_html(figure_by_name[figure_name]))
            done.add(figure_name)
    parts += [_figure_html(f) for f in figures if f.name not in done]
    parts += [_table_html(t) for t in tables if t.title not in done]
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def _anchor(name: str) -> str:
    return "fig-" + name.removesuffix(".png")


def _figure_html(figure: ReportFigure) -> str:
    data = base64.b64encode(figure.png).decode("ascii")
    caption = html.escape(figure.caption)
    return (
        f'<figure id="{_anchor(figure.name)}" data-name="{html.escape(figure.name)}">'
        f'<img alt="{caption}" src="data:image/png;base64,{data}">'
        f"<figcaption>{caption}</figcaption></figure>"
    )


def _table_html(table: Table) -> str:
    note = f'<p class="note">{html.escape(table.note)}</p>' if table.note else ""
    return f"<h2>{html.escape(table.title)}</h2>{_rows_html(table.header, table.rows)}{note}"


def render_markdown(
    title: str, intro: Sequence[str], figures: Sequence[ReportFigure], tables: Sequence[Table]
) -> str:
    """Render the Markdown summary (figures linked from ``figures/``)."""
    parts = [f"# {title}", "", *[f"{line}\n" for line in intro]]
    for table in tables:
        if table.title == "Per detector":
            continue
        parts += [f"## {table.title}", "", _rows_md(table.header, table.rows), ""]
        if table.note:
            parts += [table.note, ""]
    parts += ["## Figures", ""]
    parts += [f"![{f.caption}]({FIGURES_DIR}/{f.name})\n" for f in figures]
    parts += [
        (
            f"Per-detector metrics: [{COMPARISON_CSV}]({COMPARISON_CSV}); the full report "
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
) -> Path:
    """Write report.html, report.md, figures/, comparison.csv and summary.json.

    ``directory`` is a staging directory; returns the HTML path.
    """
    figures = build_figures(analysis)
    tables = build_tables(analysis)
    (directory / FIGURES_DIR).mkdir(exist_ok=True)
    for figure in figures:
        (directory / FIGURES_DIR / figure.name).write_bytes(figure.png)
    comparison_table(analysis).to_csv(directory / COMPARISON_CSV, index=False, float_format="%.6g")
    capacities = capacities_section(analysis, directory / FIGURES_DIR)
    data = summary(analysis)
    data["title"] = title
    data["figures"] = [f.name for f in figures] + list(capacities.figures)
    if extra_summary:
        data.update(extra_summary)
    write_json(directory / SUMMARY_JSON, data)
    (directory / REPORT_MD).write_text(
        render_markdown(title, intro, figures, tables) + capacities.markdown, "utf-8"
    )
    path = directory / REPORT_HTML
    page = render_html(title, intro, figures, tables)
    path.write_text(page.replace("</body>", capacities.html + "</body>"), "utf-8")
    return path
