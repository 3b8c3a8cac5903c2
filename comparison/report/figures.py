"""A report's figures: a matplotlib figure becomes PNG bytes, embedded in the page.

One helper for the pair, ensemble, sweep and capacity reports, so every figure is saved
the same way. The reports' figures fill the page: :data:`FIGURE_WIDTH_IN` at
:data:`REPORT_DPI` is the page's 1100 px.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from matplotlib.figure import Figure

FIGURE_WIDTH_IN = 11.0
"""Width of the report's own figures (in); at :data:`REPORT_DPI` they fill the page's 1100 px."""
REPORT_DPI = 100
"""Resolution of a report's figures (dots per inch)."""
FONT_PT = 10.0
"""Font size of the report's own figure titles and axis labels (pt)."""


@dataclass(frozen=True)
class ReportFigure:
    """A figure of a report: a file name, a caption and the PNG bytes."""

    name: str
    caption: str
    png: bytes


def figure_png(fig: Figure, *, dpi: int = REPORT_DPI, tight: bool = True) -> bytes:
    """The figure as PNG bytes; ``tight`` crops it to what is drawn (the page's figures)."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi, bbox_inches="tight" if tight else None)
    return buffer.getvalue()


def report_figure(name: str, caption: str, fig: Figure) -> ReportFigure:
    """A report's figure from a matplotlib one (saved by :func:`figure_png`)."""
    return ReportFigure(name, caption, figure_png(fig))
