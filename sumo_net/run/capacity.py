"""Bottleneck capacities and the plain-section fundamental diagram of the SUMO twin.

The same cut-outs and fundamental-diagram roads as the CA (:mod:`mchca.ca.capacity`), run
through :func:`sumo_net.run_sumo_study` in a scratch directory; the discharge is read from
the same ``discharge`` detector.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd

from mchca import (
    Discharge,
    capacity_rows,
    cutout_topology,
    discharge_from_detectors,
    find_bottlenecks,
    fundamental_diagram_points,
)
from sumo_net.net.demand import LITERAL_TWIN, TwinTuning
from sumo_net.run.study import run_sumo_study

if TYPE_CHECKING:
    from collections.abc import Sequence

    from mchca import Bottleneck, Topology


@dataclass(frozen=True)
class SumoMeasurement:
    """A SUMO run on a cut-out: its discharge and its safety counters."""

    discharge: Discharge
    collisions: int
    teleports: int
    wall_s: float


def sumo_run_detectors(
    topology: Topology,
    *,
    tuning: TwinTuning = LITERAL_TWIN,
    seed: int = 1,
    car_following: str = "krauss",
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Run SUMO on ``topology`` in a scratch directory; return its detectors and run.json."""
    with tempfile.TemporaryDirectory(prefix="mchca-capacity-") as scratch:
        out = Path(scratch) / "run"
        run_sumo_study(topology, out, seed=seed, car_following=car_following, tuning=tuning)
        detectors = pd.read_csv(out / "detectors.csv")
        info: dict[str, Any] = json.loads((out / "run.json").read_text("utf-8"))
    return detectors, info


def sumo_discharge(
    cutout: Topology,
    *,
    tuning: TwinTuning = LITERAL_TWIN,
    seed: int = 1,
    car_following: str = "krauss",
) -> SumoMeasurement:
    """SUMO's queue discharge rate on a cut-out (veh/h, batch means) and its safety."""
    detectors, info = sumo_run_detectors(
        cutout, tuning=tuning, seed=seed, car_following=car_following
    )
    return SumoMeasurement(
        discharge=discharge_from_detectors(detectors),
        collisions=int(info["collisions"]),
        teleports=int(info["teleports"]),
        wall_s=float(info["wall_seconds"]),
    )


def sumo_capacities(
    topology: Topology,
    *,
    tuning: TwinTuning = LITERAL_TWIN,
    seed: int = 1,
    car_following: str = "krauss",
    model: str = "sumo",
    bottlenecks: Sequence[Bottleneck] | None = None,
) -> list[dict[str, Any]]:
    """SUMO's discharge rate at ``bottlenecks`` (default: all of ``topology``'s).

    Capacity-table rows, one per bottleneck, with the runs' collisions and teleports.
    """
    if bottlenecks is None:
        bottlenecks = find_bottlenecks(topology)
    measured = [
        sumo_discharge(
            cutout_topology(topology, b), tuning=tuning, seed=seed, car_following=car_following
        )
        for b in bottlenecks
    ]
    rows = capacity_rows(bottlenecks, model, [m.discharge for m in measured])
    for row, m in zip(rows, measured, strict=True):
        row.update(collisions=m.collisions, teleports=m.teleports)
    return rows


def sumo_fundamental_diagram(
    topology: Topology,
    *,
    tuning: TwinTuning = LITERAL_TWIN,
    seed: int = 1,
    car_following: str = "krauss",
) -> list[dict[str, Any]]:
    """SUMO's plain-section fundamental diagram for ``topology``'s mix (as the CA's)."""

    def run(road: Topology) -> pd.DataFrame:
        detectors, _ = sumo_run_detectors(
            road, tuning=tuning, seed=seed, car_following=car_following
        )
        return detectors

    return fundamental_diagram_points(topology, run)
