"""The names every output directory shares.

One definition each: the CA, the SUMO twin and the comparison write and read these files,
"""

from __future__ import annotations

from typing import Final

DETECTORS_FILE: Final = "detectors.csv"
"""The detector table of a run (columns: :data:`mchca.DETECTOR_COLUMNS`)."""
SPACETIME_FILE: Final = "spacetime.npz"
"""The space-time arrays of a run."""
METADATA_FILE: Final = "run.json"
"""A run's metadata: seed, options, topology hash, versions, counters."""
REPORT_HTML: Final = "report.html"
"""The report of a comparison, an ensemble or a sweep."""
SUMMARY_JSON: Final = "summary.json"
"""The figures of a report, for machines."""
