"""One run of an ensemble as the expectations judge it, and what it adds to the ensemble.

Shared by the batch room that runs and reads the runs (``comparison.batch``) and the
report that shows them (``comparison.report.ensemble``): :class:`RunTables` is a finished
run as an expectation sees it, :class:`RunExpectation` what the ensemble judges on each
run, :class:`RunSummary` what a run contributes to the ensemble's tables.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import pandas as pd

from comparison.judging.verdicts import HOLDS, NOT_APPLICABLE, NOT_MEASURABLE, SourceView, evaluate
from mchca import load_topology

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence
    from pathlib import Path

    from comparison.analysis.align import Aligned
    from mchca import Expectation, Topology

BAND_QUANTILES = (0.05, 0.5, 0.95)
"""The band of every distribution: 5th percentile, median, 95th percentile."""


@dataclass(frozen=True)
class RunTables:
    """One finished run as the expectations see it."""

    model: str
    seed: int
    detectors: pd.DataFrame
    metadata: dict[str, Any]
    topology: Topology
    aligned: Aligned
    jams: pd.DataFrame
    scenario: str


class RunExpectation(Protocol):
    """What the ensemble judges on each run: an id, where it comes from, and its verdict."""

    @property
    def id(self) -> str:
        """Short stable name."""
        ...

    @property
    def source(self) -> str:
        """Where the expectation comes from (the paper, an observation, an engineer)."""
        ...

    def judge(self, run: RunTables) -> bool | None:
        """Whether it holds in ``run``; None where it cannot be judged there."""
        ...


@dataclass(frozen=True)
class TopologyExpectation:
    """One of the topology file's expectations (mchca.topology.expectations), judged on one run."""

    number: int
    """Its place in the file (1 = the first ``[[expectations]]`` entry)."""
    entry: Expectation

    @property
    def id(self) -> str:
        """Its number and statement, as the report shows it."""
        return f"{self.number}: {self.entry.statement()}"

    @property
    def source(self) -> str:
        """Where the expectation comes from, as the file says."""
        return str(self.entry.source)

    def judge(self, run: RunTables) -> bool | None:
        """Hold / fail on a run of the entry's variant; None elsewhere or unmeasurable."""
        options = run.metadata.get("options") or {}
        variant = options.get("variant") if isinstance(options, dict) else None
        view = SourceView(run.model, run.aligned, run.jams, run.topology, variant or None)
        verdict = evaluate(self.entry, view).verdict
        if verdict in {NOT_APPLICABLE, NOT_MEASURABLE}:
            return None
        return verdict == HOLDS


def default_expectations(
    topology_path: Path | None, overrides: Mapping[str, str] | None = None
) -> list[RunExpectation]:
    """The expectations judged when none are given: the topology file's own.

    Read from the file (with the overrides), not from a variant's road, which carries none.
    """
    entries = load_topology(topology_path, dict(overrides or {})).expectations
    return [TopologyExpectation(i + 1, entry) for i, entry in enumerate(entries)]


@dataclass(frozen=True)
class RunSummary:
    """What one finished run contributes: its detector table, jams and run-level figures."""

    model: str
    seed: int
    detectors: pd.DataFrame
    jams: pd.DataFrame
    outcomes: dict[str, float]
    verdicts: dict[str, bool | None]
    periods: list[dict[str, Any]] = field(default_factory=list)


def ensemble_table(runs: Sequence[RunSummary]) -> pd.DataFrame:
    """``ensemble.csv``: one row per model, seed and detector.

    ``censored`` is ``onset`` when the detector never jams within the data (its onset, if
    any, lies after the end), ``dissolution`` when its jam outlasts the data, else empty.
    """
    frames = []
    for run in runs:
        jams = run.jams.copy()
        onset = jams["onset_min"].to_numpy(dtype=float)
        dissolution = jams["dissolution_min"].to_numpy(dtype=float)
        censored = np.where(
            ~np.isfinite(onset), "onset", np.where(~np.isfinite(dissolution), "dissolution", "")
        )
        jams.insert(0, "seed", run.seed)
        jams.insert(0, "model", run.model)
        jams["censored"] = censored
        frames.append(jams)
    columns = [
        "model",
        "seed",
        "detector",
        "position_m",
        "onset_min",
        "dissolution_min",
        "censored",
        "jammed_min",
        "jammed_from_start",
    ]
    if not frames:
        return pd.DataFrame(columns=columns)
    return pd.concat(frames, ignore_index=True).loc[:, columns]


def quantile_band(values: Sequence[float] | np.ndarray | pd.Series) -> tuple[float, float, float]:
    """5th percentile, median and 95th percentile of the finite ``values`` (NaN if none)."""
    array = np.asarray(values, dtype=float)
    finite = array[np.isfinite(array)]
    if finite.size == 0:
        return math.nan, math.nan, math.nan
    p5, median, p95 = np.quantile(finite, BAND_QUANTILES)
    return float(p5), float(median), float(p95)
