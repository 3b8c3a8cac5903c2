"""Paired studies of the CA and SUMO, and their validation report.

Align detector tables of the CA, SUMO and observed data, find jam onsets and fronts, score
the agreement, and write the report.

Public API; the implementation lives in private modules.
"""

from __future__ import annotations

from comparison._align import Aligned, Source, align, load_source
from comparison._analysis import Analysis, analyse, comparison_table
from comparison._capacity import (
    capacities_parts,
    measure_capacities,
    write_capacities,
)
from comparison._claims import claims_table
from comparison._ensemble import (
    EnsembleResult,
    Expectation,
    RunTables,
    TopologyExpectation,
    default_expectations,
    run_ensemble,
    wilson_interval,
)
from comparison._event_checks import queue_clears, queue_forms, tail_reaches
from comparison._jams import (
    FrontFit,
    JamCriteria,
    Queue,
    detector_jams,
    find_queues,
    fit_front,
    main_queue,
)
from comparison._metrics import PairResult, best_lag, compare_pair, geh, hourly_flows, rmse, theil_u
from comparison._pair import pair_topology, report_from_sources, run_pair
from comparison._report import Section, write_report
from comparison._shockwave import ShockwaveCheck, queue_checks, shockwave_rows
from comparison._sweep import SweepResult, run_sweep
from comparison._variants import VARIANTS, applicable_variants, apply_variant

__all__ = [
    "VARIANTS",
    "Aligned",
    "Analysis",
    "EnsembleResult",
    "Expectation",
    "FrontFit",
    "JamCriteria",
    "PairResult",
    "Queue",
    "RunTables",
    "Section",
    "ShockwaveCheck",
    "Source",
    "SweepResult",
    "TopologyExpectation",
    "align",
    "analyse",
    "applicable_variants",
    "apply_variant",
    "best_lag",
    "capacities_parts",
    "claims_table",
    "compare_pair",
    "comparison_table",
    "default_expectations",
    "detector_jams",
    "find_queues",
    "fit_front",
    "geh",
    "hourly_flows",
    "load_source",
    "main_queue",
    "measure_capacities",
    "pair_topology",
    "queue_checks",
    "queue_clears",
    "queue_forms",
    "report_from_sources",
    "rmse",
    "run_ensemble",
    "run_pair",
    "run_sweep",
    "shockwave_rows",
    "tail_reaches",
    "theil_u",
    "wilson_interval",
    "write_capacities",
    "write_report",
]
