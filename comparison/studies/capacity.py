"""``mchca capacity``'s measurement: every bottleneck and both fundamental diagrams.

:func:`measure_capacities` measures every bottleneck of a topology in the CA, the literal
SUMO twin and the capacity-matched twin, and both models' plain-section fundamental
diagrams; :func:`comparison.report.capacity.write_capacities` writes them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import pandas as pd

from comparison.report.capacity import CapacityResult
from mchca import ca_capacities, ca_fundamental_diagram, find_bottlenecks

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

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


def measure_capacities(topology: Topology, *, car_following: str = "krauss") -> CapacityResult:
    """Measure every bottleneck and both fundamental diagrams, before and after matching.

    Models: ``ca``, ``sumo`` (the literal twin) and ``sumo_matched`` (the tuning of
    ``--match capacity``, calibrated or from the cache). The matched bottlenecks and the
    fundamental diagrams come from the (cached) match records of both modes; the other
    bottlenecks are measured here.
    """
    from sumo_net import (  # noqa: PLC0415 - SUMO only when measuring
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
