"""Ensembles: one study over many seeds, each seed a task of its own on a Dask cluster.

Every run is written under ``DIR/runs/`` as soon as it finishes (``comparison.batch.tasks``:
published whole, with the hash of its inputs, so an interrupted ensemble resumes where it
stopped, and a failed run is reported while the others go on).

The ensemble's outputs, written when every run has finished: ``ensemble.csv`` (one row per
model, seed and detector: jam onset, dissolution, censoring), ``bands.csv`` (per model,
detector and interval: median and 5th/95th percentiles of density, flow and speed),
``summary.json`` and ``report.html``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from comparison.analysis.align import align
from comparison.analysis.jams import detector_jams, find_queues, main_queue
from comparison.batch.tables import (
    OUTCOMES,
    RUN_FIGURES,
    bands_table,
    expectation_table,
    outcomes_table,
    summary_dict,
)
from comparison.batch.tasks import (
    RUNNERS,
    SCHEDULER_TIMEOUT_S,
    RunOutcome,
    RunTask,
    check_cluster,
    check_model,
    execute,
    model_runs,
    run_tasks,
)
from comparison.judging.runs import RunSummary, RunTables, default_expectations, ensemble_table
from comparison.studies.pair import pair_topology
from mchca import (
    REPORT_HTML,
    SUMMARY_JSON,
    TRAVEL_CSV,
    JamCriteria,
    OptionError,
    Topology,
    apply_overrides,
    apply_variant,
    read_run,
    read_topology_dict,
    read_travel_times,
    run_metrics,
    staged_files,
    topology_from_dict,
    write_json,
)

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    import pandas as pd

    from comparison.judging.runs import RunExpectation
    from mchca import RunRecord

RUNS_DIR = "runs"
ENSEMBLE_CSV = "ensemble.csv"
BANDS_CSV = "bands.csv"


def ensemble_topology(
    model: str, topology_path: Path | None, overrides: Mapping[str, str], variant: str | None
) -> tuple[Topology, dict[str, Any]]:
    """The topology every seed runs, and a note of what was changed.

    ``sumo`` and ``pair`` use the paired study's shorter warm-up (as ``comparison.run_pair``
    does); ``ca`` alone keeps the topology's own (the paper's 10 L by default).
    """
    check_model(model)
    if any(RUNNERS[name].paired_warmup for name in model_runs(model)):
        return pair_topology(topology_path, dict(overrides), variant)
    data, source = read_topology_dict(topology_path)
    data = apply_variant(apply_overrides(data, overrides, source), variant)
    where = f"{source} (variant {variant})" if variant else source
    topology = topology_from_dict(data, where)
    return topology, {"variant": variant, "warmup_steps": topology.warmup_steps}


# -- reading finished runs ---------------------------------------------------------------


def _scenario(metadata: Mapping[str, Any], topology: Topology) -> str:
    options = metadata.get("options") or {}
    variant = options.get("variant") if isinstance(options, dict) else None
    if isinstance(variant, str) and variant:
        return variant
    return "no_toll" if topology.toll is None else "default"


def _run_figures(
    run_dir: Path, metadata: Mapping[str, Any], record: RunRecord, topology: Topology
) -> dict[str, Any]:
    """The run's travel and queue figures: run.json's, else computed from its files."""
    stored = metadata.get("travel")
    if isinstance(stored, dict) and all(k in stored for k in RUN_FIGURES):
        return dict(stored)
    spacetime = record.spacetime.arrays() if record.spacetime is not None else {}
    trips = read_travel_times(run_dir / TRAVEL_CSV) if (run_dir / TRAVEL_CSV).exists() else None
    return run_metrics(trips, spacetime, topology)


def summarise_run(
    task: RunTask,
    *,
    criteria: JamCriteria,
    expectations: Sequence[RunExpectation],
) -> RunSummary:
    """Read a finished run directory: jams, front, travel and queue figures, verdicts."""
    run_dir = Path(task.run_dir)
    # run.json carries the run's travel and queue figures: then neither the trips nor the
    # space-time grid is read (0.4 -> 0.1 s per default-study run)
    record = read_run(run_dir, lanes=False, tables=False)
    table = record.detectors
    metadata = dict(record.metadata)
    topology = topology_from_dict(task.topology, f"<{task.label}>")
    aligned = align({task.model: table})
    jams = detector_jams(aligned, task.model, criteria)
    queue = main_queue(find_queues(jams, aligned.interval_min))
    front = queue.front if queue is not None else None
    metrics = _run_figures(run_dir, metadata, record, topology)
    metrics["front_speed_km_h"] = front.speed_km_h if front is not None else math.nan
    outcomes = {name: float(metrics.get(name, math.nan)) for name in OUTCOMES}
    tables = RunTables(
        task.model,
        task.seed,
        table,
        metadata,
        topology,
        aligned,
        jams,
        _scenario(metadata, topology),
    )
    verdicts = {e.id: e.judge(tables) for e in expectations}
    return RunSummary(
        task.model, task.seed, table, jams, outcomes, verdicts, list(metrics.get("periods", []))
    )


# -- the API ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class EnsembleResult:
    """What an ensemble produced, in memory and on disk."""

    ensemble: pd.DataFrame
    """``ensemble.csv``: onset, dissolution and censoring per model, seed and detector."""
    bands: pd.DataFrame
    """``bands.csv``: 5/50/95 % of density, flow and speed per model, detector, interval."""
    outcomes: pd.DataFrame
    """One row per finished run: travel, delay, queue and front figures."""
    expectations: pd.DataFrame
    """Per expectation and model: share of runs where it holds, 95 % interval."""
    summary: dict[str, Any]
    failed: list[RunOutcome]
    out_dir: Path
    report: Path
    run_dirs: list[Path]


def execute_and_summarise(
    tasks: Sequence[RunTask],
    *,
    scheduler: str | None,
    workers: int | None,
    progress: bool,
    desc: str,
    expectations: Sequence[RunExpectation],
    criteria: JamCriteria,
    scheduler_timeout_s: float = SCHEDULER_TIMEOUT_S,
) -> tuple[list[RunOutcome], list[RunSummary]]:
    """:func:`execute` the tasks and read each finished run as it completes.

    Reading a default-study run takes about 0.4 s: done at the end, 100 runs left the
    workers idle for 40 s. Returns every outcome and the summaries of the finished runs,
    in task order.
    """
    summaries: dict[str, RunSummary] = {}

    def summarise(outcome: RunOutcome) -> None:
        summaries[outcome.task.run_dir] = summarise_run(
            outcome.task, criteria=criteria, expectations=expectations
        )

    outcomes = execute(
        tasks,
        scheduler=scheduler,
        workers=workers,
        progress=progress,
        desc=desc,
        on_finished=summarise,
        scheduler_timeout_s=scheduler_timeout_s,
    )
    return outcomes, [summaries[o.task.run_dir] for o in outcomes if o.status != "failed"]


def run_ensemble(
    *,
    model: str,
    seeds: Sequence[int],
    out_dir: str | Path,
    topology_path: Path | None = None,
    overrides: Mapping[str, str] | None = None,
    variant: str | None = None,
    car_following: str = "krauss",
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = False,
    expectations: Sequence[RunExpectation] | None = None,
    criteria: JamCriteria | None = None,
    scheduler_timeout_s: float = SCHEDULER_TIMEOUT_S,
) -> EnsembleResult:
    """Run ``model`` (``ca``, ``sumo`` or ``pair``) once per seed on Dask and summarise.

    Writes ``out_dir/runs/<model>-seed<N>/`` (each as it completes), ``ensemble.csv``,
    ``bands.csv``, ``summary.json`` and ``report.html``. Runs already complete with the
    same inputs are skipped. Failed runs are listed in ``failed`` (and in
    ``summary.json``); the figures come from the runs that finished. Seeds, worker count
    and scheduler address are checked before anything starts (at most
    :data:`~comparison.batch.seeds.MAX_RUNS` runs; a scheduler that does not answer within
    ``scheduler_timeout_s`` seconds is refused).
    """
    from comparison.report.ensemble import write_ensemble_report  # noqa: PLC0415 - plots

    check_cluster(scheduler, workers, scheduler_timeout_s)
    overrides = dict(overrides or {})
    expectations = (
        list(expectations)
        if expectations is not None
        else default_expectations(topology_path, overrides)
    )
    criteria = criteria or JamCriteria()
    topology, note = ensemble_topology(model, topology_path, overrides, variant)
    target = Path(out_dir)
    if target.exists() and not target.is_dir():
        msg = f"{target}: names a file, not a directory; choose a directory path"
        raise OptionError(msg)
    options = {"topology": str(topology_path or "<default>"), "set": overrides, "variant": variant}
    tasks = run_tasks(
        model=model,
        seeds=seeds,
        topology=topology,
        runs_dir=target / RUNS_DIR,
        car_following=car_following,
        options=options,
    )
    started = time.perf_counter()
    outcomes, runs = execute_and_summarise(
        tasks,
        scheduler=scheduler,
        workers=workers,
        progress=progress,
        desc="mchca ensemble",
        expectations=expectations,
        criteria=criteria,
        scheduler_timeout_s=scheduler_timeout_s,
    )
    ensemble = ensemble_table(runs)
    bands = bands_table(runs)
    judged = expectation_table(runs, expectations)
    summary = summary_dict(runs, outcomes, judged)
    summary.update(
        model=model,
        seeds=list(seeds),
        topology_name=topology.road.name,
        topology_sha256=topology.sha256(),
        options=options,
        car_following=(
            car_following if any(RUNNERS[n].car_following for n in model_runs(model)) else None
        ),
        warmup=note,
        jam_criteria=criteria.describe(),
        wall_seconds=time.perf_counter() - started,
    )
    table = outcomes_table(runs)
    with staged_files(target) as staging:
        ensemble.to_csv(staging / ENSEMBLE_CSV, index=False, float_format="%.6g")
        bands.to_csv(staging / BANDS_CSV, index=False, float_format="%.6g")
        write_json(staging / SUMMARY_JSON, summary)
        write_ensemble_report(
            staging / REPORT_HTML,
            topology=topology,
            runs=runs,
            bands=bands,
            outcomes=table,
            expectations=judged,
            summary=summary,
        )
    return EnsembleResult(
        ensemble=ensemble,
        bands=bands,
        outcomes=table,
        expectations=judged,
        summary=summary,
        failed=[o for o in outcomes if o.status == "failed"],
        out_dir=target,
        report=target / REPORT_HTML,
        run_dirs=[Path(o.task.run_dir) for o in outcomes if o.status != "failed"],
    )
