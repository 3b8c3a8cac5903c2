"""The seeds of an ensemble or sweep, as the command line gives them, and the run ceiling."""

from __future__ import annotations

import itertools

from mchca import OptionError

MAX_RUNS = 100_000
"""The most runs one ensemble or sweep may hold (seeds x model runs x combinations).

A run's task, directory name and summary row live in memory until the end; past this a
typing slip (``1-1000000000``) would exhaust the memory before the first run started.
"""


def _spans(text: str) -> list[tuple[int, int]]:
    """The ``first-last`` spans of ``text`` (a lone seed is a span of one), unexpanded."""
    spans: list[tuple[int, int]] = []
    for part in (p.strip() for p in text.split(",")):
        low, sep, high = part.partition("-")
        try:
            first = int(low)
            last = int(high) if sep else first
        except ValueError:
            msg = f"seeds {text!r}: expected a range such as 1-20 or a list such as 1,2,5"
            raise OptionError(msg) from None
        if first < 0 or last < first:
            msg = f"seeds {text!r}: {part!r} is not a rising range of whole numbers from 0"
            raise OptionError(msg)
        spans.append((first, last))
    return spans


def parse_seeds(text: str) -> list[int]:
    """Seeds from ``1-20``, ``1,2,5`` or ``1-5,9`` (whole numbers from 0, no repeats).

    Counted and checked for repeats before any list is built: at most :data:`MAX_RUNS`.
    """
    spans = _spans(text)
    count = sum(last - first + 1 for first, last in spans)
    check_run_count(count, f"seeds {text!r}: {count} seeds")
    if any(b[0] <= a[1] for a, b in itertools.pairwise(sorted(spans))):
        msg = f"seeds {text!r}: a seed is given twice"
        raise OptionError(msg)
    return [seed for first, last in spans for seed in range(first, last + 1)]


def check_run_count(runs: int, what: str) -> None:
    """Refuse more than :data:`MAX_RUNS` runs; ``what`` says where the count comes from."""
    if runs > MAX_RUNS:
        msg = f"{what}: more than {MAX_RUNS} runs at once; split it into smaller batches"
        raise OptionError(msg)
