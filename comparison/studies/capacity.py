"""``mchca capacity`` and the report's Capacities section.

:func:`measure_capacities` measures every bottleneck of a topology in the CA, the literal
SUMO twin and the capacity-matched twin, and both models' plain-section fundamental
diagrams; :func:`write_capacities` writes ``capacity.csv``, ``fd.csv`` and ``fd.png``.
:func:`capacities_parts` turns the matching record that a SUMO run keeps in its
``run.json`` into the report's Capacities section (HTML and Markdown).
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd
from matplotlib.figure import Figure

from mchca import (
    ca_capacities,
    ca_fundamental_diagram,
    find_bottlenecks,
    package_versions,
    publish_dir,
    write_json,
)

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    from comparison.judging.analysis import Analysis
    from mchca import Topology

CAPACITY_COLUMNS = (
    "bottleneck",
    "kind",
    "position_m",
    "lanes_before",
    "lanes_after",
    "model",
    "discharge_veh_h",
    "discharge_veh_h_lane",
    "stderr_veh_h",
)
FD_COLUMNS = ("model", "density_veh_km_lane", "flow_veh_h_lane", "speed_km_h")
MATCH_TOLERANCE = 0.05
"""Capacities within 5 % count as matched (the issue's criterion)."""
ONSET_EXPLAINED_MIN = 10.0
"""An onset difference larger than this (min) is worth explaining."""
FD_FIGURE = "capacity_fd.png"


@dataclass(frozen=True)
class CapacityResult:
    """What ``mchca capacity`` measured: the capacity table, the FD points, the match."""

    capacity: pd.DataFrame
    fd: pd.DataFrame
    calibration: dict[str, Any]


def measure_capacities(topology: Topology, *, car_following: str = "krauss") -> CapacityResult:
    """Measure every bottleneck and both fundamental diagrams, before and after matching.

    Models: ``ca``, ``sumo`` (the literal twin) and ``sumo_matched`` (the tuning of
    ``--match capacity``, calibrated or from the cache). The matched bottlenecks and the
    fundamental diagrams come from the (cached) match records of both modes; the other
    bottlenecks are measured here.
    """
    from sumo_net import (  # noqa: PLC0415 - SUMO  # noqa: PLC0415
        CALIBRATION_SEED,
        LITERAL_TWIN,
        capacity_match,
        sumo_capacities,
        sumo_fundamental_diagram,
    )

    matched = capacity_match(topology, "capacity", car_following=car_following)
    literal = capacity_match(topology, "none", car_following=car_following)
    tuned = matched.tuning != LITERAL_TWIN
    if "fd" not in matched.record:  # nothing to match: the records carry no diagrams
        fd_points = {
            "ca": ca_fundamental_diagram(topology, CALIBRATION_SEED),
            "sumo": sumo_fundamental_diagram(
                topology, seed=CALIBRATION_SEED, car_following=car_following
            ),
        }
        matched.record["fd"] = literal.record["fd"] = fd_points
    bottlenecks = find_bottlenecks(topology)
    known = {(e["bottleneck"], e["position_m"]) for e in literal.record["bottlenecks"]}
    rest = [b for b in bottlenecks if (b.name, b.position_m) not in known]
    runs = {
        "ca": ca_capacities(topology, CALIBRATION_SEED, rest),
        "sumo": sumo_capacities(
            topology, seed=CALIBRATION_SEED, car_following=car_following, bottlenecks=rest
        ),
    }
    if tuned:
        runs["sumo_matched"] = sumo_capacities(
            topology,
            tuning=matched.tuning,
            seed=CALIBRATION_SEED,
            car_following=car_following,
            model="sumo_matched",
            bottlenecks=rest,
        )
    recorded = {
        "ca": _recorded_rows(literal.record, "ca", "target"),
        "sumo": _recorded_rows(literal.record, "sumo", "achieved"),
        "sumo_matched": _recorded_rows(matched.record, "sumo_matched", "achieved"),
    }
    rows: list[dict[str, Any]] = []
    for model, measured in runs.items():
        by_place = {(r["bottleneck"], r["position_m"]): r for r in measured + recorded[model]}
        rows += [by_place[(b.name, b.position_m)] for b in bottlenecks]
    fd_rows = [{"model": "ca", **p} for p in matched.record["fd"]["ca"]]
    fd_rows += [{"model": "sumo", **p} for p in literal.record["fd"]["sumo"]]
    if tuned:
        fd_rows += [{"model": "sumo_matched", **p} for p in matched.record["fd"]["sumo"]]
    capacity = pd.DataFrame.from_records(rows, columns=_columns(rows, CAPACITY_COLUMNS))
    fd = pd.DataFrame.from_records(fd_rows, columns=_columns(fd_rows, FD_COLUMNS))
    return CapacityResult(capacity, fd, matched.record)


def _recorded_rows(record: Mapping[str, Any], model: str, which: str) -> list[dict[str, Any]]:
    """Capacity-table rows of the bottlenecks a match record measured (target or achieved)."""
    rows = []
    for entry in record.get("bottlenecks") or []:
        veh_h = float(entry[f"{which}_veh_h"])
        row = {
            "bottleneck": entry["bottleneck"],
            "kind": entry["kind"],
            "position_m": entry["position_m"],
            "lanes_before": entry["lanes_before"],
            "lanes_after": entry["lanes_after"],
            "model": model,
            "discharge_veh_h": veh_h,
            "discharge_veh_h_lane": veh_h / int(entry["lanes_after"]),
            "stderr_veh_h": float(entry[f"{which}_stderr_veh_h"]),
        }
        if which == "achieved":
            row.update(collisions=entry["collisions"], teleports=entry["teleports"])
        rows.append(row)
    return rows


def _columns(rows: Sequence[Mapping[str, Any]], first: Sequence[str]) -> list[str]:
    extra = [k for row in rows for k in row if k not in first]
    return list(first) + list(dict.fromkeys(extra))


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


def _png(fig: Figure) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    return buffer.getvalue()


def write_capacities(result: CapacityResult, out_dir: str | Path, *, replace: bool = False) -> Path:
    """Write ``capacity.csv``, ``fd.csv``, ``fd.png`` and ``capacity.json`` (the match).

    Staged; an existing non-empty ``out_dir`` is refused unless ``replace``.
    """
    target = Path(out_dir)
    with publish_dir(target, replace=replace) as staging:
        result.capacity.to_csv(staging / "capacity.csv", index=False, float_format="%.6g")
        result.fd.to_csv(staging / "fd.csv", index=False, float_format="%.6g")
        (staging / "fd.png").write_bytes(_png(fd_figure(result.fd)))
        write_json(
            staging / "capacity.json",
            {"calibration": result.calibration, "versions": package_versions()},
        )
    return target


# -- the report's section ------------------------------------------------------------------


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
    no run has a record. The report (comparison/report/pair.py) lays it out.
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
            png = _png(fd_figure(frame))
    return CapacitiesParts(
        header=header,
        rows=tuple(tuple(row) for row in _capacity_rows(record)),
        notes=tuple(notes),
        fd_png=png,
        fd_caption="Plain-section fundamental diagram of both models (the topology's mix).",
    )
