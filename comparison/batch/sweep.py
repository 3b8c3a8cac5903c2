"""Sweeps: an ensemble at every combination of the values of one or more topology entries.

Any entry the topology overrides accept (``toll.capacity_veh_h``, ``vehicles.slow_share``,
``model.R``, ...) can vary. Every combination runs every seed, each run one Dask task, in
``DIR/runs/<combination>/<model>-seed<N>/``, with the ensemble's staging, resume and
failure handling. ``DIR/sweep.csv`` has one row per combination, seed and model run;
``DIR/report.html`` shows each outcome against each varied parameter.
"""

from __future__ import annotations

import itertools
import json
import math
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from comparison.batch.ensemble import RUNS_DIR, ensemble_topology, execute_and_summarise
from comparison.batch.seeds import check_run_count
from comparison.batch.tables import failures
from comparison.batch.tasks import (
    SCHEDULER_TIMEOUT_S,
    RunOutcome,
    RunTask,
    check_cluster,
    model_runs,
    run_tasks,
)
from comparison.judging.runs import default_expectations
from mchca import (
    REPORT_HTML,
    SUMMARY_JSON,
    JamCriteria,
    OptionError,
    package_versions,
    parse_value,
    staged_files,
    write_json,
)

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

SWEEP_CSV = "sweep.csv"

SWEEP_OUTCOMES = (
    "total_delay_veh_h",
    "longest_queue_km",
    "jam_duration_min",
    "mean_travel_time_min",
)
"""The outcomes of every sweep row (then one onset column per detector)."""

_UNSAFE = re.compile(r"[^A-Za-z0-9_.=+-]")


def _value_key(raw: str) -> str:
    """What a varied value means, as comparable text: ``0.1`` and ``0.10`` are one value."""
    value = parse_value(raw)
    if isinstance(value, int | float) and not isinstance(value, bool):
        return repr(float(value))
    return json.dumps(value, sort_keys=True, default=str)


def parse_vary(text: str) -> tuple[str, list[str]]:
    """``KEY=V1,V2,...`` as (key, values); the values stay text, as overrides take them.

    Two values that read as the same value (``0.1`` and ``0.10``) are refused.
    """
    key, sep, values = text.partition("=")
    items = [v.strip() for v in values.split(",") if v.strip()]
    if not sep or not key.strip() or not items:
        msg = f"vary {text!r}: expected KEY=V1,V2,..., e.g. toll.capacity_veh_h=3000,3500"
        raise OptionError(msg)
    seen: dict[str, str] = {}
    for item in items:
        meaning = _value_key(item)
        if meaning in seen:
            msg = f"vary {text!r}: {seen[meaning]} and {item} are the same value, given twice"
            raise OptionError(msg)
        seen[meaning] = item
    return key.strip(), items


def combinations(vary: Mapping[str, Sequence[str]]) -> list[dict[str, str]]:
    """Every combination of the varied values, the first key varying slowest."""
    if not vary:
        msg = "vary: give at least one KEY=V1,V2,... to sweep"
        raise OptionError(msg)
    keys = list(vary)
    return [dict(zip(keys, values, strict=True)) for values in itertools.product(*vary.values())]


def combination_name(combination: Mapping[str, str]) -> str:
    """The directory name of a combination: ``key=value`` pairs joined by ``__``."""
    return "__".join(_UNSAFE.sub("_", f"{k}={v}") for k, v in combination.items())


def _number(raw: str) -> float | str:
    """A varied value as a number where it is one (for the sweep's axes), else text."""
    value = parse_value(raw)
    if isinstance(value, bool) or not isinstance(value, int | float):
        return str(value)
    return float(value)


@dataclass(frozen=True)
class SweepResult:
    """What a sweep produced, in memory and on disk."""

    table: pd.DataFrame
    """``sweep.csv``: one row per combination, seed and model run."""
    summary: dict[str, Any]
    failed: list[RunOutcome]
    out_dir: Path
    report: Path


def run_sweep(
    *,
    vary: Mapping[str, Sequence[str]],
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
    criteria: JamCriteria | None = None,
    scheduler_timeout_s: float = SCHEDULER_TIMEOUT_S,
) -> SweepResult:
    """Run ``model`` for every seed at every combination of ``vary``; tabulate outcomes.

    ``vary`` maps topology keys (as overrides name them) to their values as text. Every
    combination is validated before any run starts, as are the run count (at most
    :data:`~comparison.batch.seeds.MAX_RUNS`), the worker count and the scheduler address;
    two combinations that make the same topology are refused.
    """
    from comparison.report.ensemble import write_sweep_report  # noqa: PLC0415 - plots

    check_cluster(scheduler, workers, scheduler_timeout_s)
    check_run_count(
        math.prod(len(values) for values in vary.values()) * len(seeds) * len(model_runs(model)),
        f"vary: {len(seeds)} seeds of {model} at every combination",
    )
    criteria = criteria or JamCriteria()
    fixed = dict(overrides or {})
    clash = sorted(set(fixed) & set(vary))
    if clash:
        msg = f"vary: {', '.join(clash)} is both varied and set to one value"
        raise OptionError(msg)
    target = Path(out_dir)
    tasks: list[RunTask] = []
    params: dict[str, dict[str, str]] = {}
    made: dict[str, str] = {}
    for combination in combinations(vary):
        name = combination_name(combination)
        topology, _ = ensemble_topology(model, topology_path, {**fixed, **combination}, variant)
        same = made.setdefault(topology.sha256(), name)
        if same != name:
            msg = f"vary: {same} and {name} make the same topology; give each value once"
            raise OptionError(msg)
        options = {
            "topology": str(topology_path or "<default>"),
            "set": {**fixed, **combination},
            "variant": variant,
        }
        found = run_tasks(
            model=model,
            seeds=seeds,
            topology=topology,
            runs_dir=target / RUNS_DIR / name,
            car_following=car_following,
            options=options,
            label=f"{name}: ",
        )
        for task in found:
            params[task.run_dir] = combination
        tasks.extend(found)
    started = time.perf_counter()
    outcomes, runs = execute_and_summarise(
        tasks,
        scheduler=scheduler,
        workers=workers,
        progress=progress,
        desc="mchca sweep",
        expectations=default_expectations(topology_path, overrides),
        criteria=criteria,
        scheduler_timeout_s=scheduler_timeout_s,
    )
    rows = []
    finished = [o for o in outcomes if o.status != "failed"]
    for outcome, run in zip(finished, runs, strict=True):
        row: dict[str, Any] = {k: _number(v) for k, v in params[outcome.task.run_dir].items()}
        row.update(model=run.model, seed=run.seed)
        row.update({name: run.outcomes[name] for name in SWEEP_OUTCOMES})
        for detector, onset in zip(run.jams["detector"], run.jams["onset_min"], strict=True):
            row[f"onset_min_{detector}"] = float(onset)
        rows.append(row)
    table = pd.DataFrame(rows)
    failed = [o for o in outcomes if o.status == "failed"]
    summary: dict[str, Any] = {
        "model": model,
        "vary": {k: list(v) for k, v in vary.items()},
        "set": fixed,
        "variant": variant,
        "seeds": list(seeds),
        "runs_total": len(outcomes),
        "runs_done": sum(o.status == "done" for o in outcomes),
        "runs_skipped": sum(o.status == "skipped" for o in outcomes),
        "runs_failed": len(failed),
        "failed": failures(outcomes),
        "medians": _medians(table, list(vary)),
        "jam_criteria": criteria.describe(),
        "versions": package_versions(),
        "wall_seconds": time.perf_counter() - started,
    }
    with staged_files(target) as staging:
        table.to_csv(staging / SWEEP_CSV, index=False, float_format="%.6g")
        write_json(staging / SUMMARY_JSON, summary)
        write_sweep_report(
            staging / REPORT_HTML,
            table=table,
            parameters=list(vary),
            outcomes=SWEEP_OUTCOMES,
            summary=summary,
        )
    return SweepResult(table, summary, failed, target, target / REPORT_HTML)


def _medians(table: pd.DataFrame, parameters: Sequence[str]) -> list[dict[str, Any]]:
    """Per combination and model: the median of every outcome over the seeds."""
    if table.empty:
        return []
    rows = []
    for keys, group in table.groupby([*parameters, "model"], sort=True):
        values = keys if isinstance(keys, tuple) else (keys,)
        row: dict[str, Any] = dict(zip([*parameters, "model"], values, strict=True))
        row["runs"] = len(group)
        for name in SWEEP_OUTCOMES:
            finite = group[name].to_numpy(dtype=float)
            finite = finite[np.isfinite(finite)]
            row[name] = float(np.median(finite)) if finite.size else math.nan
        rows.append(row)
    return rows
