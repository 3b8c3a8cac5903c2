"""The real detector data the tests read in place from ``../shared/observed``.

Where the data are missing a test that needs them skips, except under ``CI=true``, where it
fails: CI must not pass by skipping the real-road checks.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from comparison.analysis.regions import CongestedRegion, find_regions
from comparison.observed.loops import read_stations
from comparison.observed.reconstruct import Reconstruction, reconstruct, station_matrices

if TYPE_CHECKING:
    import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OBSERVED = ROOT.parent / "shared" / "observed"
A9 = "A9South_1998_10_29"
A5 = "A5S_2001_06_11"
KM_OFFSET = {A9: 495.04, A5: 465.15}
"""km post of each set's first station (position 0 m)."""


def observed_set(name: str) -> Path:
    """The folder of one real set; fail under CI=true, skip elsewhere, when it is missing."""
    folder = OBSERVED / name
    if not (folder / "stations.csv").is_file():
        message = f"real detector data missing: {folder}"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(message)
        pytest.skip(message)
    return folder


@dataclass(frozen=True)
class RealSet:
    """One real set read, reconstructed, and its congested regions."""

    name: str
    folder: Path
    names: list[str]
    positions_m: np.ndarray
    times_min: np.ndarray
    speed: np.ndarray
    flow: np.ndarray
    field: Reconstruction
    regions: list[CongestedRegion]

    def km(self, position_m: float) -> float:
        return KM_OFFSET[self.name] + position_m / 1000.0


_CACHE: dict[str, RealSet] = {}


def real_set(name: str) -> RealSet:
    """The set ``name``, read from its raw files once per session."""
    folder = observed_set(name)
    if name not in _CACHE:
        table = read_stations(folder / "stations.csv")
        positions, times, speed, flow = station_matrices(table)
        field = reconstruct(positions, times, speed, flow)
        regions = find_regions(
            field.speed_km_h,
            field.positions_m,
            field.times_min,
            density_veh_km_lane=field.density_veh_km,
        )
        names = table.drop_duplicates("detector")["detector"].tolist()
        _CACHE[name] = RealSet(name, folder, names, positions, times, speed, flow, field, regions)
    return _CACHE[name]
