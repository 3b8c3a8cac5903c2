"""The capacity report: ``mchca capacity``'s files and the pair report's Capacities section.

:func:`write_capacities` writes what :func:`comparison.measure_capacities` measured
(``capacity.csv``, ``fd.csv``, ``fd.png``, ``capacity.json``). :func:`capacities_parts`
turns the matching record that a SUMO run keeps in its ``run.json`` into the pair report's
Capacities section (:func:`capacities_section`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd
from matplotlib.figure import Figure

from comparison.report.document import Section, Table
from comparison.report.figures import ReportFigure, figure_png
from mchca import package_versions, publish_dir, write_json

if TYPE_CHECKING:
    from collections.abc import Mapping

    from comparison.judging.analysis import Analysis

MATCH_TOLERANCE = 0.05
"""Capacities within 5 % count as matched (the issue's criterion)."""
ONSET_EXPLAINED_MIN = 10.0
"""An onset difference larger than this (min) is worth explaining."""
FD_FIGURE = "capacity_fd.png"
FD_DPI = 110
"""Resolution of the fundamental-diagram figure (dots per inch), in ``fd.png`` and the report."""


@dataclass(frozen=True)
class CapacityResult:
    """What ``mchca capacity`` measured: the capacity table, the FD points, the match."""

    capacity: pd.DataFrame
    fd: pd.DataFrame
    calibration: dict[str, Any]


def fd_figure(fd: pd.DataFrame) -> Figure:
    """Flow-density and speed-density of every model on one figure (per lane, km/h)."""
    fig = Figure(figsize=(10, 3.8), constrained_layout=True)
    ax_q, ax_v = fig.subplots(1, 2)
    markers = {"ca": "o", "sumo": "s", "sumo_matched": "^"}
    for model, group in fd.groupby("model", sort=False):
        rows = group.sort_values("density_veh_km_lane")
        marker = markers.get(str(model), "x")
        ax_q.plot(rows["density_veh_km_lane"], rows["flow_veh_h_lane"], marker=marker, label=model)
        ax_v.plot(rows["density_veh_km_lane"], rows["speed_km_h"], marker=marker, label=model)
    ax_q.set_xlabel("density (veh/km/lane)")
    ax_q.set_ylabel("flow (veh/h/lane)")
    ax_q.set_title("plain section: flow-density")
    ax_v.set_xlabel("density (veh/km/lane)")
    ax_v.set_ylabel("speed (km/h)")
    ax_v.set_title("plain section: speed-density")
    for ax in (ax_q, ax_v):
        ax.grid(alpha=0.3)
        ax.set_xlim(left=0)
        ax.set_ylim(bottom=0)
        ax.legend()
    return fig


def write_capacities(result: CapacityResult, out_dir: str | Path, *, replace: bool = False) -> Path:
    """Write ``capacity.csv``, ``fd.csv``, ``fd.png`` and ``capacity.json`` (the match).

    Staged; an existing non-empty ``out_dir`` is refused unless ``replace``.
    """
    target = Path(out_dir)
    with publish_dir(target, replace=replace) as staging:
        result.capacity.to_csv(staging / "capacity.csv", index=False, float_format="%.6g")
        result.fd.to_csv(staging / "fd.csv", index=False, float_format="%.6g")
        (staging / "fd.png").write_bytes(figure_png(fd_figure(result.fd), dpi=FD_DPI, tight=False))
        write_json(
            staging / "capacity.json",
            {"calibration": result.calibration, "versions": package_versions()},
        )
    return target


@dataclass(frozen=True)
class CapacitiesParts:
    """What the report's Capacities section shows: the discharge table, notes, the FD figure."""

    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    notes: tuple[str, ...]
    fd_png: bytes
    """The two fundamental diagrams overlaid (PNG; empty when nothing was matched)."""
    fd_caption: str


def _calibration(analysis: Analysis) -> dict[str, Any] | None:
    for source in analysis.sources:
        record = (source.run or {}).get("calibration")
        if source.kind == "sumo" and isinstance(record, dict) and "bottlenecks" in record:
            return record
    return None


def _num(value: object, digits: int = 0) -> str:
    if not isinstance(value, int | float) or not math.isfinite(float(value)):
        return "-"
    return f"{float(value):.{digits}f}"


def _capacity_rows(record: Mapping[str, Any]) -> list[list[str]]:
    rows = []
    for b in record["bottlenecks"]:
        lanes = max(int(b["lanes_after"]), 1)
        measured = [
            ("ca", b["target_veh_h"], b["target_stderr_veh_h"], None),
            ("sumo", b["achieved_veh_h"], b["achieved_stderr_veh_h"], b["gap"]),
        ]
        if "literal_veh_h" in b:  # a matched record keeps the literal twin's figure too
            before = ("sumo, unmatched", b["literal_veh_h"], b["literal_stderr_veh_h"])
            measured.insert(1, (*before, b["literal_gap"]))
        for model, value, err, rel in measured:
            gap = "" if rel is None else f"{100 * float(rel):+.1f} %"
            rows.append(
                [
                    str(b["bottleneck"]),
                    str(b["kind"]),
                    _num(b["position_m"]),
                    f"{b['lanes_before']} -> {b['lanes_after']}",
                    model,
                    _num(value),
                    _num(float(value) / lanes),
                    _num(err),
                    gap,
                ]
            )
    return rows


def onset_sentence(analysis: Analysis, record: Mapping[str, Any]) -> str:
    """Say whether the onset difference upstream of the decisive bottleneck is a capacity one.

    The detector just upstream of the bottleneck with the largest capacity gap: its onsets
    in both models, and the gap in discharge.
    """
    entries = list(record.get("bottlenecks") or [])
    names = [s.name for s in analysis.sources]
    if not entries or "ca" not in analysis.jams or len(names) < 2:  # noqa: PLR2004
        return ""
    other = next((n for n in names if n != "ca"), names[1])
    entry = max(entries, key=lambda b: abs(float(b["gap"])) if math.isfinite(b["gap"]) else 0)
    ca_jams, other_jams = analysis.jams["ca"], analysis.jams[other]
    upstream = ca_jams[ca_jams["position_m"] < float(entry["position_m"])]
    if upstream.empty:
        return ""
    row = upstream.sort_values("position_m").iloc[-1]
    detector = str(row["detector"])
    ca_onset = float(row["onset_min"])
    other_onset = float(other_jams.loc[other_jams["detector"] == detector, "onset_min"].iloc[0])
    gap = float(entry["gap"])
    where = f"detector {detector} (just upstream of {entry['bottleneck']})"
    if not math.isfinite(ca_onset) and not math.isfinite(other_onset):
        return f"Neither model jams at {where}; discharge gap there {100 * gap:+.1f} %."
    if math.isfinite(ca_onset) and math.isfinite(other_onset):
        diff = other_onset - ca_onset
        onset = f"{other} jams {abs(diff):.0f} min {'earlier' if diff < 0 else 'later'} than ca"
        if diff == 0:
            onset = f"{other} jams in the same interval as ca"
    else:
        diff = -math.inf if math.isfinite(other_onset) else math.inf
        onset = f"only {other if math.isfinite(other_onset) else 'ca'} jams"
    consistent = (gap < 0 and diff < 0) or (gap > 0 and diff > 0)
    if abs(gap) > MATCH_TOLERANCE and abs(diff) > ONSET_EXPLAINED_MIN and consistent:
        lower = "lower" if gap < 0 else "higher"
        return (
            f"At {where} {onset}: {other}'s discharge there is {abs(100 * gap):.1f} % "
            f"{lower} than the CA's, a capacity difference that explains the onset difference."
        )
    return (
        f"At {where} {onset}; the discharge rates there differ by {100 * gap:+.1f} %, "
        "so the onset difference is not explained by a capacity difference."
    )


def capacities_parts(analysis: Analysis) -> CapacitiesParts | None:
    """The report's Capacities section as data, from the SUMO run's matching record.

    Table of discharge per bottleneck and model (CA = target), the tuning and its cost,
    both fundamental diagrams overlaid, and a sentence on the onset difference. None when
    no run has a record.
    """
    record = _calibration(analysis)
    if record is None:
        return None
    header = (
        "bottleneck",
        "kind",
        "position (m)",
        "lanes",
        "model",
        "discharge (veh/h)",
        "per lane (veh/h/lane)",
        "std. error (veh/h)",
        "vs ca",
    )
    tuning = record.get("tuning", {})
    match = str(record.get("match", "none"))
    notes = [
        (
            f"Matching: {match}. SUMO step {tuning.get('step_length_s', 1.0):g} s, "
            f"tau {tuning.get('tau_s', 1.0):g} s; {record.get('sumo_runs', 0)} SUMO cut-out "
            f"runs, {_num(record.get('wall_s'), 1)} s (cache: {record.get('cache', '-')})."
        ),
        (
            "Discharge: queue discharge rate on a short cut-out around each bottleneck under "
            "saturated demand, standard error by 1-min batch means (docs/sumo.md). The "
            "other bottlenecks (merges, speed limits, the toll): comparison.measure_capacities."
        ),
    ]
    if record.get("note"):
        notes.append(str(record["note"]))
    sentence = onset_sentence(analysis, record)
    if sentence:
        notes.append(sentence)
    fd = record.get("fd")
    png = b""
    if isinstance(fd, dict) and record["bottlenecks"]:
        frame = pd.DataFrame.from_records(
            [{"model": m, **p} for m, points in fd.items() for p in points]
        )
        if not frame.empty:
            png = figure_png(fd_figure(frame), dpi=FD_DPI, tight=False)
    return CapacitiesParts(
        header=header,
        rows=tuple(tuple(row) for row in _capacity_rows(record)),
        notes=tuple(notes),
        fd_png=png,
        fd_caption="Plain-section fundamental diagram of both models (the topology's mix).",
    )


def capacities_section(analysis: Analysis) -> Section | None:
    """The pair report's Capacities section (None when no SUMO run kept a matching record)."""
    parts = capacities_parts(analysis)
    if parts is None:
        return None
    figures = (ReportFigure(FD_FIGURE, parts.fd_caption, parts.fd_png),) if parts.fd_png else ()
    table = Table("Discharge per bottleneck and model", parts.header, parts.rows)
    return Section("Capacities", lines=parts.notes, figures=figures, tables=(table,))
