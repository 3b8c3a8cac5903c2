"""Ensembles: one study over many seeds, each seed a task of its own on a Dask cluster.

Each run (model, seed) is one task. Without a scheduler address a ``LocalCluster`` starts
with one single-threaded worker *process* per core (libsumo allows one simulation per
process, and the CA's compiled kernel is loaded once per worker); with an address, the
tasks go to that scheduler's workers, which must have this package installed.

Every run is written under ``DIR/runs/`` as soon as it finishes, staged in a hidden
temporary directory and renamed into place, with ``inputs.json`` holding the hash of
everything that decides its result (model, seed, validated topology, car-following
model, mchca version). A rerun skips the runs whose directory holds the same hash, so an
interrupted ensemble resumes where it stopped. A run that fails is reported with its error
while the others go on.

The ensemble's outputs, written when every run has finished: ``ensemble.csv`` (one row per
model, seed and detector: jam onset, dissolution, censoring), ``bands.csv`` (per model,
detector and interval: median and 5th/95th percentiles of density, flow and speed),
``summary.json`` and ``report.html``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import math
import os
import shutil
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import pandas as pd
from tqdm import tqdm

from comparison.analysis.align import QUANTITIES, align
from comparison.analysis.jams import JamCriteria, detector_jams, find_queues, main_queue
from comparison.judging.claims import HOLDS as CLAIM_HOLDS
from comparison.judging.claims import NOT_APPLICABLE, NOT_MEASURABLE, SourceView, evaluate
from comparison.studies.pair import pair_topology
from mchca import (
    REPORT_HTML,
    SUMMARY_JSON,
    TRAVEL_CSV,
    MchcaError,
    OptionError,
    Topology,
    apply_overrides,
    apply_variant,
    load_topology,
    package_versions,
    read_run,
    read_topology_dict,
    read_travel_times,
    run_metrics,
    staged_files,
    topology_from_dict,
    write_json,
)

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator, Mapping, Sequence

    from comparison.analysis.align import Aligned
    from mchca import Expectation as TopologyEntry
    from mchca import RunRecord

MODELS = ("ca", "sumo", "pair")
"""What an ensemble runs: the CA, the SUMO twin, or both for every seed."""

RUNS_DIR = "runs"
RUN_DIR_MODE = 0o755
"""Permissions of a published run directory (its staging directory is private)."""
INPUTS_JSON = "inputs.json"
ENSEMBLE_CSV = "ensemble.csv"
BANDS_CSV = "bands.csv"

BAND_QUANTILES = (0.05, 0.5, 0.95)
"""The band of every distribution: 5th percentile, median, 95th percentile."""

WILSON_Z = 1.959964
"""Normal quantile of a two-sided 95 % interval."""

OUTCOMES = (
    "total_delay_veh_h",
    "total_travel_time_veh_h",
    "mean_travel_time_min",
    "p95_travel_time_min",
    "still_on_road",
    "longest_queue_km",
    "jam_duration_min",
    "front_speed_km_h",
)
"""Run-level figures gathered from every run (NaN where a run cannot give one)."""
RUN_FIGURES = tuple(name for name in OUTCOMES if name != "front_speed_km_h")
"""The figures a run's ``run.json`` carries under ``travel`` (the front is the ensemble's)."""


# -- seeds ---------------------------------------------------------------------------------


def parse_seeds(text: str) -> list[int]:
    """Seeds from ``1-20``, ``1,2,5`` or ``1-5,9`` (whole numbers from 0, no repeats)."""
    seeds: list[int] = []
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
        seeds.extend(range(first, last + 1))
    if len(set(seeds)) != len(seeds):
        msg = f"seeds {text!r}: a seed is given twice"
        raise OptionError(msg)
    return seeds


# -- runs as tasks -------------------------------------------------------------------------


@dataclass(frozen=True)
class RunTask:
    """One run of an ensemble or sweep: what to run and where its directory goes."""

    model: str
    """``ca`` or ``sumo``."""
    seed: int
    topology: dict[str, Any]
    """The validated topology, as JSON data (it travels to the worker)."""
    run_dir: str
    car_following: str
    options: dict[str, Any]
    label: str

    @property
    def inputs_hash(self) -> str:
        """Hash of everything that decides the run's result."""
        inputs = {
            "model": self.model,
            "seed": self.seed,
            "topology": self.topology,
            "car_following": self.car_following if self.model == "sumo" else None,
            "mchca": package_versions()["mchca"],
        }
        return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()


@dataclass(frozen=True)
class RunOutcome:
    """How one task ended: ``done``, ``skipped`` (complete already) or ``failed``."""

    task: RunTask
    status: str
    error: str = ""
    wall_s: float = 0.0


def run_is_complete(task: RunTask) -> bool:
    """Whether ``task``'s directory holds a finished run of the same inputs."""
    run_dir = Path(task.run_dir)
    try:
        stored = json.loads((run_dir / INPUTS_JSON).read_text("utf-8"))
    except (OSError, ValueError):
        return False
    return stored.get("inputs_sha256") == task.inputs_hash and (run_dir / "run.json").is_file()


def _run_model(task: RunTask, out_dir: Path) -> None:
    """Run one model into ``out_dir`` (a fresh directory)."""
    topology = topology_from_dict(task.topology, f"<{task.label}>")
    if task.model == "ca":
        from mchca import run_study  # noqa: PLC0415 - worker side

        run_study(topology, seed=task.seed, options=task.options).write(out_dir, replace=True)
    else:
        from sumo_net import run_sumo_study  # noqa: PLC0415 - worker side

        run_sumo_study(
            topology,
            out_dir,
            seed=task.seed,
            car_following=task.car_following,
            options=task.options,
        )


def execute_run(task: RunTask) -> RunOutcome:
    """Run one task (on a worker) and publish its directory; failures come back as text.

    The run is written into a hidden directory beside its final place, then renamed, so
    ``DIR/runs/`` only ever holds complete runs.
    """
    started = time.perf_counter()
    final = Path(task.run_dir)
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{final.name}.partial-", dir=final.parent))
        try:
            _run_model(task, staging)
            inputs = {"inputs_sha256": task.inputs_hash, "model": task.model, "seed": task.seed}
            write_json(staging / INPUTS_JSON, inputs)
            staging.chmod(RUN_DIR_MODE)
            if final.is_dir() and not final.is_symlink():
                shutil.rmtree(final)
            staging.rename(final)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
    except MchcaError as err:
        return RunOutcome(task, "failed", str(err), time.perf_counter() - started)
    except Exception as err:  # noqa: BLE001 - one run's crash must not stop the others
        last = traceback.format_exception_only(err)[-1].strip()
        return RunOutcome(task, "failed", last, time.perf_counter() - started)
    return RunOutcome(task, "done", "", time.perf_counter() - started)


@contextlib.contextmanager
def dask_client(scheduler: str | None, workers: int | None) -> Iterator[Any]:
    """A Dask client: on ``scheduler`` if given, else on a local cluster of processes.

    The local cluster has ``workers`` single-threaded worker processes (default: one per
    core); it is shut down on leaving.
    """
    from distributed import Client, LocalCluster  # noqa: PLC0415 - only when running

    if workers is not None and workers < 1:
        msg = f"workers: {workers}: must be at least 1"
        raise OptionError(msg)
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=30)
        except (OSError, TimeoutError) as err:
            msg = f"scheduler {scheduler}: cannot connect ({err})"
            raise OptionError(msg) from None
        try:
            yield client
        finally:
            client.close()
        return
    cluster = LocalCluster(
        n_workers=workers or os.cpu_count() or 1,
        threads_per_worker=1,
        processes=True,
        dashboard_address=":0",  # any free port: a fixed one may be taken (no dashboard
        # without bokeh; the scheduler still serves its health pages there)
        silence_logs=logging.CRITICAL,
    )
    try:
        with Client(cluster) as client:
            yield client
    finally:
        cluster.close()


def execute(
    tasks: Sequence[RunTask],
    *,
    scheduler: str | None,
    workers: int | None,
    progress: bool,
    desc: str,
    on_finished: Callable[[RunOutcome], None] | None = None,
) -> list[RunOutcome]:
    """Run every task not complete already, one Dask task each; return every outcome.

    A progress bar on stderr counts finished runs (skipped ones count as finished). A
    failure is printed as it happens (when ``progress``) and the other runs go on.
    ``on_finished`` is called in this process for each run that is complete (skipped ones
    first), as soon as it is: the reading of one run overlaps the running of the others.
    """
    outcomes = [RunOutcome(t, "skipped") for t in tasks if run_is_complete(t)]
    pending = [t for t in tasks if not run_is_complete(t)]
    for outcome in outcomes:
        if on_finished is not None:
            on_finished(outcome)
    bar = tqdm(
        total=len(tasks),
        initial=len(outcomes),
        desc=desc,
        unit="run",
        file=sys.stderr,
        disable=not progress,
        dynamic_ncols=True,
    )
    with bar:
        if not pending:
            return outcomes
        from distributed import as_completed  # noqa: PLC0415 - only when running

        with dask_client(scheduler, workers) as client:
            futures = {
                client.submit(
                    execute_run, task, key=f"mchca-{task.inputs_hash[:16]}", pure=False
                ): task
                for task in pending
            }
            for future in as_completed(futures):
                task = futures[future]
                try:
                    done: RunOutcome = future.result()
                    outcome = RunOutcome(task, done.status, done.error, done.wall_s)
                except Exception as err:  # noqa: BLE001 - a lost worker fails one run only
                    outcome = RunOutcome(task, "failed", f"{type(err).__name__}: {err}")
                outcomes.append(outcome)
                if outcome.status == "failed" and progress:
                    bar.write(f"{task.label}: failed: {outcome.error}", file=sys.stderr)
                elif outcome.status != "failed" and on_finished is not None:
                    on_finished(outcome)
                bar.update(1)
    order = {t.run_dir: i for i, t in enumerate(tasks)}
    return sorted(outcomes, key=lambda o: order[o.task.run_dir])


# -- the study of an ensemble ------------------------------------------------------------


def ensemble_topology(
    model: str, topology_path: Path | None, overrides: Mapping[str, str], variant: str | None
) -> tuple[Topology, dict[str, Any]]:
    """The topology every seed runs, and a note of what was changed.

    ``sumo`` and ``pair`` use the paired study's shorter warm-up (as ``comparison.run_pair``
    does); ``ca`` alone keeps the topology's own (the paper's 10 L by default).
    """
    check_model(model)
    if model != "ca":
        return pair_topology(topology_path, dict(overrides), variant)
    data, source = read_topology_dict(topology_path)
    data = apply_variant(apply_overrides(data, overrides, source), variant)
    where = f"{source} (variant {variant})" if variant else source
    topology = topology_from_dict(data, where)
    return topology, {"variant": variant, "warmup_steps": topology.warmup_steps}


def check_model(model: str) -> None:
    """Refuse an unknown model name."""
    if model not in MODELS:
        msg = f"model {model!r}: choose one of {', '.join(MODELS)}"
        raise OptionError(msg)


def model_runs(model: str) -> tuple[str, ...]:
    """The runs one seed needs: ``("ca",)``, ``("sumo",)`` or both."""
    check_model(model)
    return ("ca", "sumo") if model == "pair" else (model,)


def run_tasks(
    *,
    model: str,
    seeds: Sequence[int],
    topology: Topology,
    runs_dir: Path,
    car_following: str,
    options: Mapping[str, Any],
    label: str = "",
) -> list[RunTask]:
    """One task per seed and model run, with its directory ``runs_dir/<model>-seed<N>``.

    Directories are absolute: a remote worker's working directory is not ours.
    """
    if not seeds:
        msg = "seeds: give at least one seed"
        raise OptionError(msg)
    check_runnable(topology, model)
    data = topology.model_dump(mode="json")
    return [
        RunTask(
            model=name,
            seed=seed,
            topology=data,
            run_dir=str(runs_dir.absolute() / f"{name}-seed{seed:04d}"),
            car_following=car_following,
            options={**options, "seed": seed, "car_following": car_following},
            label=f"{label}{name} seed {seed}",
        )
        for seed in seeds
        for name in model_runs(model)
    ]


def check_runnable(topology: Topology, model: str) -> None:
    """Refuse, before any run starts, a topology a model cannot build (no simulation)."""
    if "ca" in model_runs(model):
        from mchca import ModelParams, RoadLayout  # noqa: PLC0415 - heavy import

        RoadLayout.from_topology(topology)
        ModelParams.from_topology(topology)
    if "sumo" in model_runs(model):
        from sumo_net import road_layout  # noqa: PLC0415 - heavy import

        road_layout(topology)


# -- expectations judged on one run --------------------------------------------------------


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


class Expectation(Protocol):
    """What the ensemble judges: an id, where it comes from, and a verdict on one run."""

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
    entry: TopologyEntry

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
        return verdict == CLAIM_HOLDS


def default_expectations(
    topology_path: Path | None, overrides: Mapping[str, str] | None = None
) -> list[Expectation]:
    """The expectations judged when none are given: the topology file's own.

    Read from the file (with the overrides), not from a variant's road, which carries none.
    """
    entries = load_topology(topology_path, dict(overrides or {})).expectations
    return [TopologyExpectation(i + 1, entry) for i, entry in enumerate(entries)]


def wilson_interval(successes: int, trials: int, z: float = WILSON_Z) -> tuple[float, float]:
    """Wilson score interval of a share (95 % by default); (NaN, NaN) without trials."""
    if trials <= 0:
        return math.nan, math.nan
    share = successes / trials
    denominator = 1.0 + z * z / trials
    centre = (share + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(share * (1 - share) / trials + z * z / (4 * trials * trials))
    half /= denominator
    return max(0.0, centre - half), min(1.0, centre + half)


# -- reading finished runs ---------------------------------------------------------------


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
    expectations: Sequence[Expectation],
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


# -- ensemble tables -------------------------------------------------------------------------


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


def bands_table(runs: Sequence[RunSummary]) -> pd.DataFrame:
    """``bands.csv``: per model, detector and interval, the 5/50/95 % of each quantity."""
    keys = ["model", "detector", "position_m", "t_start_min", "t_end_min"]
    if not runs:
        return pd.DataFrame(columns=[*keys, "seeds"])
    stacked = pd.concat(
        [run.detectors.assign(model=run.model, seed=run.seed) for run in runs], ignore_index=True
    )
    grouped = stacked.groupby(keys, sort=False)
    result = grouped["seed"].nunique().rename("seeds").to_frame()
    for quantity in QUANTITIES:
        for q, name in zip(BAND_QUANTILES, ("p5", "median", "p95"), strict=True):
            result[f"{quantity}_{name}"] = grouped[quantity].quantile(q)
    return result.reset_index()


def quantile_band(values: Sequence[float] | np.ndarray | pd.Series) -> tuple[float, float, float]:
    """5th percentile, median and 95th percentile of the finite ``values`` (NaN if none)."""
    array = np.asarray(values, dtype=float)
    finite = array[np.isfinite(array)]
    if finite.size == 0:
        return math.nan, math.nan, math.nan
    p5, median, p95 = np.quantile(finite, BAND_QUANTILES)
    return float(p5), float(median), float(p95)


def _band(values: Sequence[float]) -> dict[str, float]:
    array = np.asarray(values, dtype=float)
    finite = array[np.isfinite(array)]
    if finite.size == 0:
        return {"n": 0, "median": math.nan, "p5": math.nan, "p95": math.nan}
    p5, median, p95 = quantile_band(finite)
    return {
        "n": int(finite.size),
        "median": float(median),
        "p5": float(p5),
        "p95": float(p95),
        "mean": float(finite.mean()),
        "sd": float(finite.std(ddof=1)) if finite.size > 1 else 0.0,
    }


def expectation_table(
    runs: Sequence[RunSummary], expectations: Sequence[Expectation]
) -> pd.DataFrame:
    """Per expectation and model: runs judged, share holding, its 95 % Wilson interval."""
    rows = []
    models = sorted({r.model for r in runs}, key=MODELS.index)
    for expectation in expectations:
        for model in models:
            verdicts = [r.verdicts[expectation.id] for r in runs if r.model == model]
            judged = [v for v in verdicts if v is not None]
            holds = sum(bool(v) for v in judged)
            low, high = wilson_interval(holds, len(judged))
            rows.append(
                {
                    "expectation": expectation.id,
                    "source": expectation.source,
                    "model": model,
                    "runs": len(verdicts),
                    "judged": len(judged),
                    "holds": holds,
                    "share": holds / len(judged) if judged else math.nan,
                    "ci95_low": low,
                    "ci95_high": high,
                }
            )
    return pd.DataFrame(rows)


def outcomes_table(runs: Sequence[RunSummary]) -> pd.DataFrame:
    """One row per run: model, seed and every run-level figure of :data:`OUTCOMES`."""
    return pd.DataFrame(
        [{"model": r.model, "seed": r.seed, **r.outcomes} for r in runs],
        columns=["model", "seed", *OUTCOMES],
    )


def failures(outcomes: Sequence[RunOutcome]) -> list[dict[str, Any]]:
    """The failed runs as ``summary.json`` lists them: model, seed, label, error."""
    return [
        {"model": o.task.model, "seed": o.task.seed, "label": o.task.label, "error": o.error}
        for o in outcomes
        if o.status == "failed"
    ]


def summary_dict(
    runs: Sequence[RunSummary],
    outcomes: Sequence[RunOutcome],
    expectations: pd.DataFrame,
) -> dict[str, Any]:
    """``summary.json``: counts, failures, onset, front, travel and expectation figures."""
    by_model: dict[str, Any] = {}
    for model in sorted({r.model for r in runs}, key=MODELS.index):
        mine = [r for r in runs if r.model == model]
        onsets: dict[str, Any] = {}
        for detector in mine[0].jams["detector"]:
            values = [
                float(r.jams.loc[r.jams["detector"] == detector, "onset_min"].iloc[0]) for r in mine
            ]
            band = _band(values)
            band["jammed_share"] = sum(math.isfinite(v) for v in values) / len(values)
            onsets[str(detector)] = band
        by_model[model] = {
            "runs": len(mine),
            "seeds": [r.seed for r in mine],
            "onset_min": onsets,
            **{name: _band([r.outcomes[name] for r in mine]) for name in OUTCOMES},
        }
    return {
        "runs_total": len(outcomes),
        "runs_done": sum(o.status == "done" for o in outcomes),
        "runs_skipped": sum(o.status == "skipped" for o in outcomes),
        "runs_failed": sum(o.status == "failed" for o in outcomes),
        "failed": failures(outcomes),
        "models": by_model,
        "expectations": expectations.to_dict(orient="records"),
        "versions": package_versions(),
    }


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
    expectations: Sequence[Expectation],
    criteria: JamCriteria,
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
    expectations: Sequence[Expectation] | None = None,
    criteria: JamCriteria | None = None,
) -> EnsembleResult:
    """Run ``model`` (``ca``, ``sumo`` or ``pair``) once per seed on Dask and summarise.

    Writes ``out_dir/runs/<model>-seed<N>/`` (each as it completes), ``ensemble.csv``,
    ``bands.csv``, ``summary.json`` and ``report.html``. Runs already complete with the
    same inputs are skipped. Failed runs are listed in ``failed`` (and in
    ``summary.json``); the figures come from the runs that finished.
    """
    from comparison.report.ensemble import write_ensemble_report  # noqa: PLC0415 - plots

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
        car_following=car_following if model != "ca" else None,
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
