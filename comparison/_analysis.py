"""The whole comparison of several sources: alignment, jams, fronts, metrics and claims.

The first source is the reference; every other source is compared against it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import pandas as pd

from comparison._align import Aligned, Source, align, unique_names
from comparison._claims import SourceView, claims_table
from comparison._jams import FrontFit, JamCriteria, detector_jams, fit_front
from comparison._metrics import PairResult, compare_pair
from mchca._errors import OptionError

if TYPE_CHECKING:
    from collections.abc import Sequence

    from mchca._topology import Topology


@dataclass(frozen=True)
class Analysis:
    """Everything the report shows (``pairs[i]`` compares source i + 1 with source 0)."""

    sources: tuple[Source, ...]
    aligned: Aligned
    criteria: JamCriteria
    jams: dict[str, pd.DataFrame]
    fronts: dict[str, FrontFit]
    pairs: tuple[PairResult, ...]
    claims: pd.DataFrame
    topology: Topology | None
    scenarios: dict[str, str] = field(default_factory=dict)


def scenario_of(source: Source, topology: Topology | None) -> str:
    """Return the scenario of a source: ``default``, ``no_toll`` or ``extra_lane``.

    The variant named in run.json, else ``no_toll`` for a road without a toll booth, else
    ``default``.
    """
    options = (source.run or {}).get("options") or {}
    variant = options.get("variant") if isinstance(options, dict) else None
    if isinstance(variant, str) and variant:
        return variant
    topo = source.topology or topology
    if topo is not None and topo.toll is None:
        return "no_toll"
    return "default"


def analyse(
    sources: Sequence[Source],
    *,
    topology: Topology | None = None,
    criteria: JamCriteria | None = None,
) -> Analysis:
    """Align ``sources``, find jams and fronts, compare each with the first, check claims.

    ``topology`` defaults to the first source's own.
    """
    if not sources:
        msg = "nothing to compare: give at least one source"
        raise OptionError(msg)
    criteria = criteria or JamCriteria()
    named = unique_names(sources)
    topology = topology or next((s.topology for s in named if s.topology is not None), None)
    aligned = align({s.name: s.table for s in named})
    jams = {name: detector_jams(aligned, name, criteria) for name in aligned.sources}
    fronts = {name: fit_front(jams[name], aligned.interval_min) for name in aligned.sources}
    reference = aligned.sources[0]
    pairs = tuple(
        compare_pair(aligned, reference, other, jams, fronts) for other in aligned.sources[1:]
    )
    scenarios = {s.name: scenario_of(s, topology) for s in named}
    views = [
        SourceView(s.name, aligned, jams[s.name], s.topology or topology, scenarios[s.name])
        for s in named
    ]
    return Analysis(
        tuple(named),
        aligned,
        criteria,
        jams,
        fronts,
        pairs,
        claims_table(views),
        topology,
        scenarios,
    )


def comparison_table(analysis: Analysis) -> pd.DataFrame:
    """Per detector and compared pair: onsets of every source, then the pair's metrics.

    With one source there is no pair: the table lists its onsets and dissolutions.
    """
    names = analysis.aligned.sources
    base = pd.DataFrame(
        {
            "detector": list(analysis.aligned.detectors),
            "position_m": analysis.aligned.positions_m,
        }
    )
    for name in names:
        base[f"onset_{name}_min"] = analysis.jams[name]["onset_min"].to_numpy()
        base[f"dissolution_{name}_min"] = analysis.jams[name]["dissolution_min"].to_numpy()
    if not analysis.pairs:
        return base
    frames = []
    for pair in analysis.pairs:
        metrics = pair.per_detector.drop(
            columns=["detector", "position_m", f"onset_{pair.ref}_min", f"onset_{pair.other}_min"]
        )
        frame = pd.concat([base, metrics], axis=1)
        frame.insert(0, "compared", pair.label)
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)


def front_summary(fit: FrontFit) -> dict[str, Any]:
    """Return a front fit as plain numbers (km/h, m, min)."""
    return {
        "detectors": list(fit.detectors),
        "front_speed_km_h": fit.speed_km_h,
        "front_speed_se_km_h": fit.speed_se_km_h,
        "queue_tail_m": fit.queue_tail_m,
        "queue_head_m": fit.queue_head_m,
        "queue_length_m": fit.queue_length_m,
        "queue_tail_reached_min": fit.queue_tail_reached_min,
    }


def summary(analysis: Analysis) -> dict[str, Any]:
    """Return the machine-readable summary (``summary.json``)."""
    sources: dict[str, Any] = {}
    for source in analysis.sources:
        run = source.run or {}
        jams = analysis.jams[source.name]
        sources[source.name] = {
            "kind": source.kind,
            "path": str(source.path) if source.path is not None else None,
            "scenario": analysis.scenarios.get(source.name),
            "seed": run.get("seed"),
            "options": run.get("options"),
            "versions": run.get("versions"),
            "wall_seconds": run.get("wall_seconds"),
            "topology_sha256": run.get("topology_sha256"),
            "detectors_jammed": int(jams["onset_min"].notna().sum()),
            "front": front_summary(analysis.fronts[source.name]),
        }
    claims = analysis.claims.to_dict(orient="records")
    return {
        "jam_criteria": {
            "speed_below_km_h": analysis.criteria.speed_below_km_h,
            "density_above_veh_km_lane": analysis.criteria.density_above_veh_km_lane,
            "min_intervals": analysis.criteria.min_intervals,
        },
        "interval_min": analysis.aligned.interval_min,
        "sources": sources,
        "comparisons": {pair.label: _clean(pair.overall) for pair in analysis.pairs},
        "claims": claims,
    }


def _clean(values: dict[str, Any]) -> dict[str, Any]:
    return {
        k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in values.items()
    }
