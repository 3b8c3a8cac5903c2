"""How the SUMO twin writes its XML inputs: one number format and one writer for every file."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pathlib import Path


def xml_number(value: float) -> str:
    """A number as an XML attribute: ten significant digits, no trailing zeros.

    Ten digits keep 0.1 mm on a 100 km road and every demand probability as drawn, well
    past what netconvert keeps (2 decimals) and SUMO writes (``precision`` 6).
    """
    return f"{value:.10g}"


def write_xml(root: ET.Element, path: Path) -> Path:
    """Write ``root`` indented, UTF-8, with an XML declaration; return ``path``."""
    ET.indent(root)
    ET.ElementTree(root).write(path, encoding="UTF-8", xml_declaration=True)
    return path
