"""SUMO's ``--statistic-output`` read back: vehicles, teleports and safety counts of a run."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pathlib import Path

STATISTICS_FILE = "statistics.xml"
"""SUMO's statistics output, in ``DIR/sumo/output/``."""


def read_statistics(path: Path) -> dict[str, dict[str, float]]:
    """SUMO's ``--statistic-output`` as {element: {attribute: value}}."""
    root = ET.parse(path).getroot()  # noqa: S314 - a file SUMO has just written
    out: dict[str, dict[str, float]] = {}
    for child in root:
        values: dict[str, float] = {}
        for key, raw in child.attrib.items():
            try:
                values[key] = float(raw)
            except ValueError:
                continue
        out[child.tag] = values
    return out
