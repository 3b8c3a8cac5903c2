"""A report as a document: sections of lines, figures and tables, written as HTML or Markdown.

The pair, ensemble and sweep reports are each a sequence of :class:`Section`; this module
renders them: one self-contained HTML page (figures embedded as PNG data URIs, no
external resources) and, for the pair report, a Markdown summary (figures as files in
``figures/``). Cells are formatted here, numbers to 3 significant digits; a cell holding a
verdict is coloured by it.
"""

from __future__ import annotations

import base64
import html
import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from comparison.analysis.shockwave import (
    AGREE_WITHIN_ERRORS,
    AGREE_WITHIN_SHARE,
    DISAGREE,
    NOT_ENOUGH_DATA,
)
from comparison.judging.verdicts import FAILS, HOLDS, NOT_APPLICABLE, NOT_MEASURABLE

if TYPE_CHECKING:
    from collections.abc import Sequence

    import pandas as pd

    from comparison.report.figures import ReportFigure

FIGURES_DIR = "figures"
"""Where the Markdown summary finds its figures, beside it."""
_KM_DECIMALS = 2
"""Positions are shown in km to 10 m."""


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


def km(position_m: float) -> str:
    """A position in km with fixed decimals (``63.85``); ``-`` if unknown."""
    return f"{position_m / 1e3:.{_KM_DECIMALS}f}" if math.isfinite(position_m) else "-"


def minutes(value: float) -> str:
    """A time in minutes as the tables show it (``-`` if unknown)."""
    return f"{value:g}" if math.isfinite(value) else "-"


def frame_table(title: str, frame: pd.DataFrame, note: str = "") -> Table:
    """A report table from a DataFrame (headers as the columns say)."""
    rows = tuple(tuple(r) for r in frame.itertuples(index=False, name=None))
    return Table(title, tuple(str(c) for c in frame.columns), rows, note)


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
    """Render the self-contained HTML page (no external resources)."""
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


def render_markdown(
    title: str, intro: Sequence[str], sections: Sequence[Section], footer: Sequence[str] = ()
) -> str:
    """Render the Markdown summary (figures linked from ``figures/``; ``footer`` last)."""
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
    parts += [*footer, ""]
    return "\n".join(parts)
