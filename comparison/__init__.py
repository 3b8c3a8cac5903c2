"""Paired studies of the CA and SUMO, and their validation report.

Align detector tables of the CA, SUMO and observed data, find jam onsets and fronts, score
the agreement, and write the report.

Public API; the implementation lives in private modules.
"""

from __future__ import annotations

from comparison._align import Aligned, Source, align, load_source
from comparison._analysis import Analysis, analyse, comparison_table
from comparison._claims import CLAIMS, claims_table
from comparison._ensemble import (
    EnsembleResult,
    Expectation,
    RunTables,
    default_expectations,
    run_ensemble,
    wilson_interval,
)
from comparison._jams import FrontFit, JamCriteria, detector_jams, fit_front
from comparison._metrics import PairResult, best_lag, compare_pair, geh, hourly_flows, rmse, theil_u
from comparison._pair import pair_topology, pair_warmup_steps, report_from_sources, run_pair
from comparison._report import write_report
from comparison._sweep import SweepResult, run_sweep
from comparison._variants import VARIANTS, apply_variant

__all__ = [
    "CLAIMS",
    "VARIANTS",
    "Aligned",
    "Analysis",
    "EnsembleResult",
    "Expectation",
    "FrontFit",
    "JamCriteria",
    "PairResult",
    "RunTables",
    "Source",
    "SweepResult",
    "align",
    "analyse",
    "apply_variant",
    "best_lag",
    "claims_table",
    "compare_pair",
    "comparison_table",
    "default_expectations",
    "detector_jams",
    "fit_front",
    "geh",
    "hourly_flows",
    "load_source",
    "pair_topology",
    "pair_warmup_steps",
    "report_from_sources",
    "rmse",
    "run_ensemble",
    "run_pair",
    "run_sweep",
    "theil_u",
    "wilson_interval",
    "write_report",
]
