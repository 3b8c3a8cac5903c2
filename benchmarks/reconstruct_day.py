"""Adaptive smoothing of a whole day: A5's 31 stations, 24 h at 1 min, onto 100 m x 1 min.

Reads the real data in place (``../shared/observed`` beside the repository) and prints the
wall time of three repeats; the target is at most 5 s.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from comparison.observed.loops import read_stations
from comparison.observed.reconstruct import reconstruct, station_matrices

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "observed" / "A5S_2001_06_11"


def main() -> None:
    table = read_stations(DATA / "stations.csv")
    positions, times, speed, flow = station_matrices(table)
    print(f"A5: {positions.size} stations, {times.size} min, {positions[-1] / 1000:.2f} km")
    for repeat in range(1, 4):
        start = time.perf_counter()
        field = reconstruct(positions, times, speed, flow)
        took = time.perf_counter() - start
        nan_share = float(np.isnan(field.speed_km_h).mean())
        print(
            f"repeat {repeat}: {took:.2f} s for a grid of {field.speed_km_h.shape} [t, x]"
            f" (NaN share {nan_share:.3f})"
        )


if __name__ == "__main__":
    main()
