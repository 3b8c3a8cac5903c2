"""Paired studies of the CA and SUMO, and their validation report.

Align detector tables of the CA, SUMO and observed data, find jam onsets and fronts, score
the agreement, and write the report.

Public API; the implementation lives in private modules.
"""

from __future__ import annotations

from comparison.analysis.align import Aligned, Source, align, load_source
from comparison.analysis.jams import (
    FrontFit,
    JamCriteria,
    Queue,
    detector_jams,
    find_queues,
    fit_front,
    main_queue,
)
from comparison.analysis.metrics import (
    PairResult,
    best_lag,
    compare_pair,
    geh,
    hourly_flows,
    rmse,
    theil_u,
)
from comparison.analysis.shockwave import ShockwaveCheck, queue_checks, shockwave_rows
from comparison.batch.ensemble import (
    EnsembleResult,
    Expectation,
    RunTables,
    TopologyExpectation,
    check_model,
    default_expectations,
    parse_seeds,
    run_ensemble,
    wilson_interval,
)
from comparison.batch.sweep import SweepResult, parse_vary, run_sweep
from comparison.judging.analysis import Analysis, analyse, comparison_table
from comparison.judging.claims import claims_table
from comparison.judging.event_checks import queue_clears, queue_forms, tail_reaches
from comparison.observed.pems import read_station_map
from comparison.report.pair import Section, write_report
from comparison.studies.capacity import capacities_parts, measure_capacities, write_capacities
from comparison.studies.pair import pair_topology, report_from_sources, run_pair

__all__ = [  # noqa: RUF022 - grouped by module
    # comparison.analysis.align
    "align",
    "Aligned",
    "load_source",
    "Source",
    # comparison.analysis.jams
    "detector_jams",
    "find_queues",
    "fit_front",
    "FrontFit",
    "JamCriteria",
    "main_queue",
    "Queue",
    # comparison.analysis.metrics
    "best_lag",
    "compare_pair",
    "geh",
    "hourly_flows",
    "PairResult",
    "rmse",
    "theil_u",
    # comparison.analysis.shockwave
    "queue_checks",
    "shockwave_rows",
    "ShockwaveCheck",
    # comparison.batch.ensemble
    "check_model",
    "default_expectations",
    "EnsembleResult",
    "Expectation",
    "parse_seeds",
    "run_ensemble",
    "RunTables",
    "TopologyExpectation",
    "wilson_interval",
    # comparison.batch.sweep
    "parse_vary",
    "run_sweep",
    "SweepResult",
    # comparison.judging.analysis
    "analyse",
    "Analysis",
    "comparison_table",
    # comparison.judging.claims
    "claims_table",
    # comparison.judging.event_checks
    "queue_clears",
    "queue_forms",
    "tail_reaches",
    # comparison.observed.pems
    "read_station_map",
    # comparison.report.pair
    "Section",
    "write_report",
    # comparison.studies.capacity
    "capacities_parts",
    "measure_capacities",
    "write_capacities",
    # comparison.studies.pair
    "pair_topology",
    "report_from_sources",
    "run_pair",
]
